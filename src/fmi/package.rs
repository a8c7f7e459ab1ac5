//! The `.fmu` archive: modelDescription.xml, the prebuilt runtime library
//! as `binaries/linux64/<modelIdentifier>.so`, the compiled model in
//! `resources/` and a generated `documentation/index.html`.

use super::vars::{self, Causality, Vars};
use super::{RESOURCE_FILE, Resource, Settings, xml};
use crate::diag::{Error, Result};
use crate::eval::Evaluator;
use crate::ir::Model;
use crate::sim::Method;
use quick_xml::escape::escape;
use std::borrow::Cow;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

/// File name of the runtime cdylib as cargo writes it.
pub const RUNTIME_FILE: &str = "libmsk_fmu.so";

/// What `build` wrote.
#[derive(Debug, Clone)]
pub struct Built {
    pub guid: String,
    pub model_identifier: String,
    pub n_variables: usize,
    pub warnings: Vec<String>,
    /// Size of the written archive in bytes.
    pub bytes: u64,
}

/// A runtime handed over by the program the library is linked into (the
/// Python extension carries the runtime it was built with; python/build.rs).
static PROVIDED: std::sync::OnceLock<&'static [u8]> = std::sync::OnceLock::new();

/// Makes `bytes` the runtime `load_runtime` returns (unless
/// `$MSK_FMU_RUNTIME` names another); the first call wins.
pub fn provide_runtime(bytes: &'static [u8]) {
    let _ = PROVIDED.set(bytes);
}

/// The runtime library embedded at build time (see build.rs), if any.
#[cfg(msk_embedded_runtime)]
const EMBEDDED: Option<&[u8]> = Some(include_bytes!(concat!(env!("OUT_DIR"), "/libmsk_fmu.so")));
#[cfg(not(msk_embedded_runtime))]
const EMBEDDED: Option<&[u8]> = None;

/// How to get an `msk` whose `build` needs nothing else.
const HOW_TO_EMBED: &str = "install msk with the runtime embedded (`cargo install --path . --profile dist --features embed-fmu-runtime` in the source repository, or `pip install` of the wheel), or point MSK_FMU_RUNTIME at a libmsk_fmu.so";

/// Where a prebuilt runtime library file is: `$MSK_FMU_RUNTIME`, else next
/// to the running executable (target/<profile>/msk, or one level up for
/// test executables in target/<profile>/deps).
pub fn find_runtime() -> Result<PathBuf> {
    if let Some(p) = std::env::var_os("MSK_FMU_RUNTIME") {
        let p = PathBuf::from(p);
        if p.is_file() {
            return Ok(p);
        }
        return Err(Error::msg(format!(
            "MSK_FMU_RUNTIME={} is not a file",
            p.display()
        )));
    }
    let candidates = beside_executable();
    candidates
        .iter()
        .find(|c| c.is_file())
        .cloned()
        .ok_or_else(|| {
            Error::msg(format!(
                "the FMU runtime library ({RUNTIME_FILE}) was not found (looked in {})",
                candidates
                    .iter()
                    .map(|c| c.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
            .with_help(HOW_TO_EMBED)
        })
}

fn beside_executable() -> Vec<PathBuf> {
    let mut candidates = Vec::new();
    if let Ok(exe) = std::env::current_exe()
        && let Some(dir) = exe.parent()
    {
        candidates.push(dir.join(RUNTIME_FILE));
        candidates.push(dir.join("deps").join(RUNTIME_FILE));
        if let Some(up) = dir.parent() {
            candidates.push(up.join(RUNTIME_FILE));
        }
    }
    candidates
}

/// The runtime library's bytes: `$MSK_FMU_RUNTIME`, else the one provided
/// by the embedding program, else the one embedded in this build, else a file next to the executable, else (an executable
/// in a source checkout's `target/<profile>/`, as `cargo run` makes) one
/// built there with cargo. Not for use inside `cargo test` (cargo's lock).
pub fn load_runtime() -> Result<Cow<'static, [u8]>> {
    let read = |p: &Path| {
        std::fs::read(p).map(Cow::Owned).map_err(|e| {
            Error::msg(format!(
                "{}: cannot read the runtime library: {e}",
                p.display()
            ))
        })
    };
    if std::env::var_os("MSK_FMU_RUNTIME").is_some() {
        return read(&find_runtime()?);
    }
    if let Some(bytes) = PROVIDED.get().copied().or(EMBEDDED) {
        return Ok(Cow::Borrowed(bytes));
    }
    match find_runtime() {
        Ok(p) => read(&p),
        Err(e) => match build_in_checkout()? {
            Some(p) => read(&p),
            None => Err(e),
        },
    }
}

/// Builds the runtime with cargo when the running executable is
/// `<root>/target/<profile>/msk` of a source checkout (found from the
/// executable's location, not from where it was built); None elsewhere.
fn build_in_checkout() -> Result<Option<PathBuf>> {
    let Ok(exe) = std::env::current_exe() else {
        return Ok(None);
    };
    let Some(profile_dir) = exe.parent() else {
        return Ok(None);
    };
    let profile = profile_dir
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("");
    let target_dir = profile_dir.parent();
    let root = target_dir.and_then(Path::parent);
    let (Some(target_dir), Some(root)) = (target_dir, root) else {
        return Ok(None);
    };
    let manifest = root.join("Cargo.toml");
    if !["debug", "release"].contains(&profile) || !root.join("fmu/Cargo.toml").is_file() {
        return Ok(None);
    }
    eprintln!("building the FMU runtime (cargo build -p msk-fmu --{profile}) ...");
    let mut cmd =
        std::process::Command::new(std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into()));
    cmd.args(["build", "--quiet", "-p", "msk-fmu", "--manifest-path"])
        .arg(&manifest)
        .env("CARGO_TARGET_DIR", target_dir);
    if profile == "release" {
        cmd.arg("--release");
    }
    let ok = cmd.status().map(|s| s.success()).unwrap_or(false);
    if !ok {
        return Err(Error::msg(
            "building the FMU runtime failed; run `cargo build --release --workspace`",
        ));
    }
    find_runtime().map(Some)
}

/// The compiled model and everything derived from it that goes in the archive.
pub struct Prepared {
    pub resource: Resource,
    pub vars: Vars,
    pub xml: String,
    pub html: String,
}

pub fn prepare(model: &Model) -> Result<Prepared> {
    model.validate().map_err(Error::msg)?;
    let settings = Settings::for_model(model);
    let resource = Resource::new(model.clone(), settings.clone());
    let ev = Evaluator::new(model.clone());
    let start = vars::default_start(
        &ev,
        Method::Dopri5 {
            rtol: settings.rtol,
            atol: settings.atol,
        },
    )
    .map_err(Error::msg)?;
    let vars = vars::variables(model, &start);
    let xml = xml::model_description(&resource, &vars);
    let html = documentation(&resource, &vars);
    Ok(Prepared {
        resource,
        vars,
        xml,
        html,
    })
}

/// Writes the `.fmu` for a compiled model, with the runtime library at `runtime`.
pub fn build(model: &Model, runtime: &Path, out: &Path) -> Result<Built> {
    let lib = std::fs::read(runtime).map_err(|e| {
        Error::msg(format!(
            "{}: cannot read the runtime library: {e}",
            runtime.display()
        ))
    })?;
    build_with(model, &lib, out)
}

/// Writes the `.fmu` for a compiled model with the runtime library `lib`.
pub fn build_with(model: &Model, lib: &[u8], out: &Path) -> Result<Built> {
    let p = prepare(model)?;
    let json = serde_json::to_vec(&p.resource).map_err(|e| Error::msg(format!("JSON: {e}")))?;
    let id = &p.resource.model_identifier;
    let file = crate::outfile::Pending::create(out)?;
    let mut zip = zip::ZipWriter::new(file);
    let deflate = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated);
    let exec = deflate.unix_permissions(0o755);
    let zerr = |e: zip::result::ZipError| Error::msg(format!("{}: {e}", out.display()));
    let ierr = |e: std::io::Error| Error::msg(format!("{}: {e}", out.display()));
    let entries: Vec<(String, &[u8], zip::write::SimpleFileOptions)> = vec![
        ("modelDescription.xml".into(), p.xml.as_bytes(), deflate),
        (format!("binaries/linux64/{id}.so"), lib, exec),
        (format!("resources/{RESOURCE_FILE}"), &json, deflate),
        (
            "documentation/index.html".into(),
            p.html.as_bytes(),
            deflate,
        ),
    ];
    for (name, bytes, opts) in entries {
        zip.start_file(name, opts).map_err(zerr)?;
        zip.write_all(bytes).map_err(ierr)?;
    }
    zip.finish().map_err(zerr)?.commit()?;
    let bytes = std::fs::metadata(out).map_err(ierr)?.len();
    Ok(Built {
        guid: p.resource.guid.clone(),
        model_identifier: id.clone(),
        n_variables: p.vars.vars.len(),
        warnings: p.vars.warnings,
        bytes,
    })
}

/// documentation/index.html: variables with units, and the equations.
pub fn documentation(res: &Resource, v: &Vars) -> String {
    let m = &res.model;
    let mut h = String::new();
    let title = if m.title.is_empty() {
        m.name.clone()
    } else {
        m.title.clone()
    };
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head><meta charset=\"utf-8\"><title>{t}</title>\n<style>body{{font-family:sans-serif;max-width:60em;margin:2em auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:2px 6px;text-align:left}}pre{{background:#f6f6f6;padding:1em;overflow-x:auto}}</style></head>\n<body>\n<h1>{t}</h1>\n",
        t = escape(&title)
    );
    let _ = writeln!(
        h,
        "<p>FMI 2.0 Co-Simulation FMU generated by msk {} from model <code>{}</code>{}{}. GUID <code>{}</code>.</p>",
        crate::VERSION,
        escape(&m.name),
        m.subject
            .as_ref()
            .map(|s| format!(", subject <code>{}</code>", escape(s)))
            .unwrap_or_default(),
        m.experiment
            .as_ref()
            .map(|s| format!(", experiment <code>{}</code>", escape(s)))
            .unwrap_or_default(),
        escape(&res.guid)
    );
    let _ = writeln!(
        h,
        "<p>Integration: Dopri5 with event location at every switch, rtol {} and atol {} (a master's tolerance replaces rtol, with atol = rtol/100); an input the host sets is held over each communication step; an input it has never set follows the experiment's signal. Default experiment: 0 to {} s, step {} s.</p>",
        res.settings.rtol, res.settings.atol, res.settings.stop_time, res.settings.step_size
    );
    h.push_str("<h2>Variables</h2>\n<table>\n<tr><th>vr</th><th>name</th><th>causality</th><th>variability</th><th>unit</th><th>start</th><th>min</th><th>max</th><th>description</th></tr>\n");
    let num = |x: Option<f64>| x.map(xml::real).unwrap_or_default();
    for (k, var) in v.vars.iter().enumerate() {
        let _ = writeln!(
            h,
            "<tr><td>{k}</td><td><code>{}</code></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            escape(&var.name),
            var.causality.as_str(),
            var.variability.as_str(),
            escape(
                xml::unit_name(var.dim)
                    .unwrap_or_else(|| "1".into())
                    .as_str()
            ),
            num(var.start),
            num(var.min),
            num(var.max),
            escape(&var.description)
        );
    }
    h.push_str("</table>\n");
    let n_in = v
        .vars
        .iter()
        .filter(|x| x.causality == Causality::Input)
        .count();
    let _ = writeln!(
        h,
        "<p>{} variables, {} inputs. Values are in SI units; angles in rad (display unit deg).</p>",
        v.vars.len(),
        n_in
    );
    let _ = writeln!(
        h,
        "<h2>Equations</h2>\n<pre>{}</pre>",
        escape(crate::ir::print::model_text(m).as_str())
    );
    if !v.warnings.is_empty() {
        h.push_str("<h2>Notes</h2>\n<ul>\n");
        for w in &v.warnings {
            let _ = writeln!(h, "<li>{}</li>", escape(w));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("</body>\n</html>\n");
    h
}

/// A file size for messages: `812 kB`, `1.4 MB` (decimal units).
pub fn human_size(bytes: u64) -> String {
    let b = bytes as f64;
    if b < 1e3 {
        format!("{bytes} B")
    } else if b < 1e6 {
        format!("{:.0} kB", b / 1e3)
    } else {
        format!("{:.1} MB", b / 1e6)
    }
}
