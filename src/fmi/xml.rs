//! modelDescription.xml (FMI 2.0 Co-Simulation) from the variable list.
//!
//! Written as text with quick-xml's escaping: the document is flat and its
//! attribute order is fixed by the schema, which a writer API would not
//! make clearer.

use super::vars::{self, Vars};
use super::{Resource, Settings};
use crate::units::Dim;
use quick_xml::escape::escape;
use std::collections::BTreeMap;
use std::fmt::Write;

/// The FMI unit name of a dimension (`N.m`, `rad/s`, `kg.m2`).
pub fn unit_name(dim: Dim) -> Option<String> {
    if dim == Dim::NONE {
        return None;
    }
    if let Some(n) = crate::units::named_unit(dim) {
        return Some(n.replace(' ', "."));
    }
    let mut num = Vec::new();
    let mut den = Vec::new();
    for (name, e) in [("kg", dim.kg), ("m", dim.m), ("rad", dim.rad), ("s", dim.s)] {
        let part = |e: i8| {
            if e.abs() == 1 {
                name.to_string()
            } else {
                format!("{name}{}", e.abs())
            }
        };
        if e > 0 {
            num.push(part(e));
        } else if e < 0 {
            den.push(part(e));
        }
    }
    let num = if num.is_empty() {
        "1".to_string()
    } else {
        num.join(".")
    };
    Some(if den.is_empty() {
        num
    } else {
        format!("{num}/{}", den.join("."))
    })
}

/// A real number as XML text that reads back to the same f64.
pub fn real(v: f64) -> String {
    let s = format!("{v:?}");
    s.replace("inf", "INF")
}

fn attr(out: &mut String, name: &str, value: &str) {
    let _ = write!(out, " {name}=\"{}\"", escape(value));
}

/// The whole modelDescription.xml.
pub fn model_description(res: &Resource, v: &Vars) -> String {
    let mut o = String::new();
    header(&mut o, res);
    unit_definitions(&mut o, v);
    log_categories(&mut o);
    default_experiment(&mut o, &res.settings);
    model_variables(&mut o, v);
    model_structure(&mut o, &res.model, v);
    o.push_str("</fmiModelDescription>\n");
    o
}

/// The root element's attributes and the CoSimulation capabilities.
fn header(o: &mut String, res: &Resource) {
    let m = &res.model;
    o.push_str("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription");
    attr(o, "fmiVersion", "2.0");
    attr(o, "modelName", &m.name);
    attr(o, "guid", &res.guid);
    let mut desc = if m.title.is_empty() {
        m.name.clone()
    } else {
        m.title.clone()
    };
    if let Some(sub) = &m.subject {
        let _ = write!(desc, "; subject {sub}");
    }
    if let Some(e) = &m.experiment {
        let _ = write!(desc, "; experiment {e}");
    }
    attr(o, "description", &desc);
    attr(o, "generationTool", &format!("msk {}", crate::VERSION));
    attr(o, "variableNamingConvention", "flat");
    attr(o, "numberOfEventIndicators", "0");
    o.push_str(">\n  <CoSimulation");
    attr(o, "modelIdentifier", &res.model_identifier);
    for (k, val) in [
        ("needsExecutionTool", "false"),
        ("canHandleVariableCommunicationStepSize", "true"),
        ("canInterpolateInputs", "false"),
        ("maxOutputDerivativeOrder", "0"),
        ("canRunAsynchronuously", "false"),
        ("canBeInstantiatedOnlyOncePerProcess", "false"),
        ("canNotUseMemoryManagementFunctions", "true"),
        ("canGetAndSetFMUstate", "true"),
        ("canSerializeFMUstate", "true"),
        ("providesDirectionalDerivative", "true"),
    ] {
        attr(o, k, val);
    }
    o.push_str("/>\n");
}

/// Units: every dimension used, with base-unit exponents and display units.
fn unit_definitions(o: &mut String, v: &Vars) {
    type Displays = Vec<(&'static str, f64)>;
    let mut units: BTreeMap<String, (Dim, Displays)> = BTreeMap::new();
    for var in &v.vars {
        if let Some(name) = unit_name(var.dim) {
            let e = units.entry(name).or_insert((var.dim, Vec::new()));
            if let Some(d) = var.display
                && !e.1.iter().any(|(n, _)| *n == d.0)
            {
                e.1.push(d);
            }
        }
    }
    if units.is_empty() {
        return;
    }
    o.push_str("  <UnitDefinitions>\n");
    for (name, (dim, displays)) in &units {
        o.push_str("    <Unit");
        attr(o, "name", name);
        o.push_str(">\n      <BaseUnit");
        for (k, e) in [("kg", dim.kg), ("m", dim.m), ("s", dim.s), ("rad", dim.rad)] {
            if e != 0 {
                attr(o, k, &e.to_string());
            }
        }
        o.push_str("/>\n");
        for (dn, f) in displays {
            o.push_str("      <DisplayUnit");
            attr(o, "name", dn);
            attr(o, "factor", &real(*f));
            o.push_str("/>\n");
        }
        o.push_str("    </Unit>\n");
    }
    o.push_str("  </UnitDefinitions>\n");
}

fn log_categories(o: &mut String) {
    o.push_str("  <LogCategories>\n");
    for (name, d) in super::LOG_CATEGORIES {
        o.push_str("    <Category");
        attr(o, "name", name);
        attr(o, "description", d);
        o.push_str("/>\n");
    }
    o.push_str("  </LogCategories>\n");
}

fn default_experiment(o: &mut String, s: &Settings) {
    o.push_str("  <DefaultExperiment");
    attr(o, "startTime", "0.0");
    attr(o, "stopTime", &real(s.stop_time));
    attr(o, "tolerance", &real(s.rtol));
    attr(o, "stepSize", &real(s.step_size));
    o.push_str("/>\n");
}

/// One ScalarVariable per variable; the value reference is its index.
fn model_variables(o: &mut String, v: &Vars) {
    o.push_str("  <ModelVariables>\n");
    for (k, var) in v.vars.iter().enumerate() {
        let _ = writeln!(o, "    <!-- index {} -->", k + 1);
        o.push_str("    <ScalarVariable");
        attr(o, "name", &var.name);
        attr(o, "valueReference", &k.to_string());
        if !var.description.is_empty() {
            attr(o, "description", &var.description);
        }
        attr(o, "causality", var.causality.as_str());
        attr(o, "variability", var.variability.as_str());
        if let Some(i) = var.initial {
            attr(o, "initial", i);
        }
        o.push_str(">\n      <Real");
        if let Some(u) = unit_name(var.dim) {
            attr(o, "unit", &u);
        }
        if let Some((d, _)) = var.display {
            attr(o, "displayUnit", d);
        }
        for (name, value) in [("min", var.min), ("max", var.max), ("start", var.start)] {
            if let Some(x) = value {
                attr(o, name, &real(x));
            }
        }
        if let Some(d) = var.derivative_of {
            attr(o, "derivative", &(d + 1).to_string());
        }
        o.push_str("/>\n    </ScalarVariable>\n");
    }
    o.push_str("  </ModelVariables>\n");
}

/// Outputs, derivatives and initial unknowns with their 1-based
/// dependencies.
fn model_structure(o: &mut String, m: &crate::ir::Model, v: &Vars) {
    let st = vars::structure(m, v);
    o.push_str("  <ModelStructure>\n");
    for (tag, list) in [
        ("Outputs", &st.outputs),
        ("Derivatives", &st.derivatives),
        ("InitialUnknowns", &st.initial),
    ] {
        if list.is_empty() {
            continue;
        }
        let _ = writeln!(o, "    <{tag}>");
        for (k, d) in list {
            let deps: Vec<String> = d.iter().map(|i| (i + 1).to_string()).collect();
            let _ = writeln!(
                o,
                "      <Unknown index=\"{}\" dependencies=\"{}\"/>",
                k + 1,
                deps.join(" ")
            );
        }
        let _ = writeln!(o, "    </{tag}>");
    }
    o.push_str("  </ModelStructure>\n");
}
