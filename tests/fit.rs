//! `msk fit`: data simulated from each bundled model with noise
//! is fitted and the true values lie within the reported intervals; the
//! seven-parameter elbow fit on six trials converges from the thesis's three
//! seeds; data input (msk CSV, Vicon Nexus export with release sync and
//! averaging) and malformed data.

mod common;

use common::Noise;
use msk::compile::{Options, compile};
use msk::data::{self, Table, vicon};
use msk::diag::Source;
use msk::eval::Evaluator;
use msk::fit::{FitOptions, Problem, Seeds, TrialSpec};
use msk::session::Session;
use msk::sim::{Inputs, Method, Stepper, grid};
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn model_text(name: &str) -> String {
    std::fs::read_to_string(root().join("models").join(name)).expect("model")
}

/// Simulates `outputs` of a model text on a grid, with noise added.
#[allow(clippy::too_many_arguments)]
pub fn simulate(
    text: &str,
    subject: Option<&str>,
    experiment: Option<&str>,
    sets: &[&str],
    t_end: f64,
    dt: f64,
    outputs: &[&str],
    names: &[&str],
    sigma: f64,
    seed: u64,
) -> Table {
    let c = compile(
        &Source::new("truth.msk", text),
        &Options {
            subject: subject.map(String::from),
            experiment: experiment.map(String::from),
            sets: sets
                .iter()
                .map(|s| msk::syntax::parse_assignment(s).expect("a NAME=VALUE test argument"))
                .collect(),
        },
    )
    .unwrap_or_else(|e| panic!("{}", e.render()));
    let ev = Evaluator::new(c.model);
    let m = Method::Dopri5 {
        rtol: 1e-10,
        atol: 1e-12,
    };
    let mut st = Stepper::new(&ev, None, 0.0, None, Inputs::Model, m).expect("start");
    st.advance_to(t_end).expect("simulate");
    let times = grid(0.0, t_end, dt);
    let outs: Vec<String> = outputs.iter().map(|s| s.to_string()).collect();
    let rows = st.solution().sample(&times, &outs).expect("sample");
    let mut noise = Noise::new(seed);
    let columns = (0..outs.len())
        .map(|c| rows.iter().map(|r| r[c] + sigma * noise.gauss()).collect())
        .collect();
    Table {
        source: format!("simulated {}", experiment.unwrap_or("")),
        times,
        names: names.iter().map(|s| s.to_string()).collect(),
        columns,
        ..Table::default()
    }
}

pub fn spec(label: &str, table: Table, experiment: Option<&str>, sets: &[&str]) -> TrialSpec {
    TrialSpec {
        label: label.into(),
        table,
        units: vec![],
        experiment: experiment.map(String::from),
        sets: sets
            .iter()
            .map(|s| msk::syntax::parse_assignment(s).expect("a NAME=VALUE test argument"))
            .collect(),
    }
}

fn check_within(res: &msk::fit::FitResult, name: &str, truth: f64, rel: f64) {
    let p = res
        .param(name)
        .unwrap_or_else(|| panic!("no parameter {name}"));
    assert!(
        p.ci95[0] <= truth && truth <= p.ci95[1],
        "{name}: truth {truth} outside the 95 % interval [{}, {}] (value {})",
        p.ci95[0],
        p.ci95[1],
        p.value
    );
    assert!(
        (p.value - truth).abs() <= rel * truth.abs(),
        "{name}: {} is more than {rel} from {truth}",
        p.value
    );
}

#[test]
fn pendulum_damping_recovered_within_interval() {
    let text = model_text("pendulum.msk");
    let t = simulate(
        &text,
        None,
        Some("release"),
        &["c=0.002"],
        10.0,
        0.005,
        &["theta"],
        &["theta"],
        1e-3,
        1,
    );
    let src = Session::from_text("models/pendulum.msk", text).unwrap();
    let opts = FitOptions::default();
    let pb = Problem::new(&src, &[spec("release", t, Some("release"), &[])], &opts).unwrap();
    let r = pb.fit(&opts).unwrap();
    check_within(&r, "c", 0.002, 0.05);
    assert!(r.rmse < 1.1e-3 && r.rmse > 0.9e-3, "rmse {}", r.rmse);
    let j = r.to_json();
    assert!(j["parameters"]["c"]["ci95"][0].is_number());
    assert!(j["mae"].as_f64().unwrap() < 1e-3);
}

#[test]
fn columns_of_different_units_are_weighted_by_their_noise() {
    // theta to 1e-3 rad, theta_dot to 0.1 rad/s: pooled unweighted, the
    // noisy velocity would swamp the angle and widen the interval of c.
    let text = model_text("pendulum.msk");
    let sim = |out: &str, sigma: f64, seed: u64| {
        simulate(
            &text,
            None,
            Some("release"),
            &["c=0.002"],
            10.0,
            0.005,
            &[out],
            &[out],
            sigma,
            seed,
        )
    };
    let (a, b) = (sim("theta", 1e-3, 1), sim("theta_dot", 0.1, 2));
    let mut both = a.clone();
    both.names.push("theta_dot".into());
    both.columns.push(b.columns[0].clone());
    let src = Session::from_text("models/pendulum.msk", text.clone()).unwrap();
    let opts = FitOptions::default();
    let fit = |t: Table| {
        let pb = Problem::new(&src, &[spec("release", t, Some("release"), &[])], &opts).unwrap();
        pb.fit(&opts).unwrap()
    };
    let alone = fit(a);
    let r = fit(both);
    check_within(&r, "c", 0.002, 0.05);
    let width = |r: &msk::fit::FitResult| {
        let ci = r.param("c").unwrap().ci95;
        ci[1] - ci[0]
    };
    // The velocity adds little information; it must not cost precision.
    assert!(
        width(&r) < 1.3 * width(&alone),
        "{} vs {}",
        width(&r),
        width(&alone)
    );
    // Per column, each in its own unit; the velocity's weight ~ 1e-2.
    let j = r.to_json();
    let cols = j["columns"].as_array().unwrap();
    assert_eq!(cols.len(), 2);
    assert_eq!(cols[0]["name"], "theta");
    assert_eq!(cols[1]["unit"], "s^-1 rad");
    let (r0, r1) = (
        cols[0]["rmse"].as_f64().unwrap(),
        cols[1]["rmse"].as_f64().unwrap(),
    );
    assert!((r0 - 1e-3).abs() < 0.1e-3, "{r0}");
    assert!((r1 - 0.1).abs() < 0.01, "{r1}");
    let w = cols[1]["weight"].as_f64().unwrap();
    assert!((w - 1e-2).abs() < 3e-3, "{w}");
    assert!(j["trials"][0]["columns"][1]["mae"].is_number());
    assert!(r.text().contains("theta_dot"), "{}", r.text());
    // A single column is unchanged: weight 1, its RMSE the overall one.
    assert_eq!(alone.columns.len(), 1);
    assert_eq!(alone.columns[0].weight, 1.0);
    assert!((alone.columns[0].rmse - alone.rmse).abs() < 1e-15);
}

#[test]
fn double_pendulum_dampings_recovered() {
    let text = model_text("double_pendulum.msk");
    let sets = ["theta_a=0.5rad", "theta_b=0.2rad"];
    let mut truth = sets.to_vec();
    truth.extend(["c_a=0.003", "c_b=0.001"]);
    let t = simulate(
        &text,
        None,
        Some("thesis"),
        &truth,
        10.0,
        0.005,
        &["theta_a", "theta_b"],
        &["theta_a", "theta_b"],
        1e-3,
        2,
    );
    let src = Session::from_text("models/double_pendulum.msk", text).unwrap();
    let opts = FitOptions {
        sets: sets
            .iter()
            .map(|s| msk::syntax::parse_assignment(s).expect("a NAME=VALUE test argument"))
            .collect(),
        ..FitOptions::default()
    };
    let pb = Problem::new(&src, &[spec("a", t, Some("thesis"), &[])], &opts).unwrap();
    let r = pb.fit(&opts).unwrap();
    check_within(&r, "c_a", 0.003, 0.1);
    check_within(&r, "c_b", 0.001, 0.2);
}

#[test]
fn hill_muscle_spring_and_damper_recovered() {
    let text = model_text("hill_modified.msk");
    let t = simulate(
        &text,
        None,
        Some("step"),
        &[],
        2.0,
        0.005,
        &["x"],
        &["x"],
        2e-5,
        3,
    );
    let src = Session::from_text("models/hill_modified.msk", text).unwrap();
    let opts = FitOptions::default();
    let pb = Problem::new(&src, &[spec("step", t, Some("step"), &[])], &opts).unwrap();
    let r = pb.fit(&opts).unwrap();
    check_within(&r, "k_p", 200.0, 0.02);
    check_within(&r, "b", 20.0, 0.05);
}

#[test]
fn classical_hill_three_elements_recovered_from_the_length() {
    // Third order: the series spring's internal state is never measured;
    // the length alone pins down all three elements (msk ident agrees).
    let text = model_text("hill_classical.msk");
    let t = simulate(
        &text,
        None,
        Some("step"),
        &[],
        2.0,
        0.005,
        &["x"],
        &["x"],
        2e-5,
        4,
    );
    let src = Session::from_text("models/hill_classical.msk", text).unwrap();
    let opts = FitOptions::default();
    let pb = Problem::new(&src, &[spec("step", t, Some("step"), &[])], &opts).unwrap();
    let r = pb.fit(&opts).unwrap();
    check_within(&r, "k_p", 200.0, 0.02);
    check_within(&r, "k_s", 2000.0, 0.1);
    check_within(&r, "b", 20.0, 0.1);
}

const ELBOW_TRIALS: [&str; 6] = [
    "exp2", "exp2_1kg", "exp2_2kg", "exp3", "exp3_1kg", "exp3_2kg",
];
const ELBOW_PARAMS: [&str; 7] = ["b_arm", "k_m1", "b_m1", "k_m2", "b_m2", "k_lim", "b_lim"];
/// Subject P2's values (thesis Table 5.3), the truth of the simulated data.
const P2: [f64; 7] = [0.285, 218.0, 0.188, 148.0, 0.192, 0.0436, 0.306];

#[test]
fn elbow_seven_parameters_six_trials_converge_from_the_thesis_seeds() {
    let text = model_text("elbow.msk");
    let sigma = 2e-3;
    let specs: Vec<TrialSpec> = ELBOW_TRIALS
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let t = simulate(
                &text,
                Some("P2"),
                Some(e),
                &[],
                2.0,
                0.005,
                &["theta"],
                &["theta"],
                sigma,
                10 + i as u64,
            );
            spec(e, t, Some(e), &[])
        })
        .collect();
    let src = Session::from_text("models/elbow.msk", text).unwrap();
    // The thesis's seeds (5.4-5.5): earlier fitted values (here subject
    // P1's Table 5.3 values stand in for the preliminary results), the
    // "physiologically realistic" values, and all zeros.
    let seeds = vec![
        vec![0.221, 207.0, 0.0395, 126.0, 1.99, 0.0361, 6.00e-3],
        vec![0.5, 90.0, 0.3, 90.0, 0.5, 0.2, 0.5],
        vec![0.0; 7],
    ];
    let opts = FitOptions {
        seeds: Seeds::List(seeds.clone()),
        ..FitOptions::default()
    };
    let pb = Problem::new(&src, &specs, &opts).unwrap();
    assert_eq!(
        pb.vars.iter().map(|v| v.name.as_str()).collect::<Vec<_>>(),
        ELBOW_PARAMS
    );
    let r = pb.fit(&opts).unwrap();
    assert_eq!(r.starts.len(), 3);
    let best = r.starts[0].objective;
    for s in &r.starts {
        assert!(
            (s.objective - best).abs() <= 0.01 * best,
            "seed {:?} ended at {} (best {best})",
            s.x0,
            s.objective
        );
    }
    assert!(r.rmse < 1.05 * sigma, "rmse {}", r.rmse);
    for (name, truth) in ELBOW_PARAMS.iter().zip(P2) {
        let p = r.param(name).unwrap();
        if p.identifiable {
            assert!(
                p.ci95[0] <= truth && truth <= p.ci95[1],
                "{name}: {truth} outside [{}, {}]",
                p.ci95[0],
                p.ci95[1]
            );
        }
    }
    // The stiffnesses and the arm damping are pinned down by six trials.
    for name in ["b_arm", "k_m1", "k_m2"] {
        assert!(
            r.param(name).unwrap().identifiable,
            "{name} not identifiable: {}",
            r.text()
        );
    }
}

#[test]
fn mae_objective_with_nelder_mead_and_thesis_seeds() {
    let text = model_text("pendulum.msk");
    let t = simulate(
        &text,
        None,
        Some("release"),
        &["c=0.002"],
        4.0,
        0.005,
        &["theta"],
        &["theta"],
        1e-3,
        4,
    );
    let src = Session::from_text("models/pendulum.msk", text).unwrap();
    let opts = FitOptions {
        objective: msk::fit::Objective::Mae,
        optimizer: msk::fit::Optimizer::NelderMead,
        seeds: Seeds::Thesis,
        ..FitOptions::default()
    };
    let mut pb = Problem::new(&src, &[spec("release", t, Some("release"), &[])], &opts).unwrap();
    // Nelder-Mead updates the progress indicator as LM does.
    let bar = common::Recorded::default();
    pb.progress = Some(bar.progress());
    let r = pb.fit(&opts).unwrap();
    let c = r.param("c").unwrap().value;
    assert!((c - 0.002).abs() < 0.1 * 0.002, "c {c}");
    assert_eq!(r.starts.len(), 3);
    assert!(r.cycles >= 1);
    assert!(bar.position() > 100, "{}", bar.position());
    assert!(bar.message().contains("cost"), "{}", bar.message());
}

fn msk(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_msk"))
        .args(args)
        .current_dir(root())
        .output()
        .expect("run msk");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn write_csv(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.display().to_string()
}

fn pendulum_csv(header: &str, unit_scale: f64) -> String {
    let t = simulate(
        &model_text("pendulum.msk"),
        None,
        Some("release"),
        &["c=0.002"],
        3.0,
        0.01,
        &["theta"],
        &["theta"],
        0.0,
        5,
    );
    let mut s = format!("{header}\n");
    for (k, tt) in t.times.iter().enumerate() {
        s.push_str(&format!("{tt},{}\n", t.columns[0][k] / unit_scale));
    }
    s
}

#[test]
fn fit_cli_json_contract_and_plot() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_csv(
        dir.path(),
        "p.csv",
        &pendulum_csv("time [s],theta [deg]", 1f64.to_radians()),
    );
    let plot = dir.path().join("fit.svg");
    let (code, out2, err2) = msk(&[
        "fit",
        "models/pendulum.msk",
        "--data",
        &format!("{csv}@release"),
        "--json",
        "--plot",
        &plot.display().to_string(),
    ]);
    assert_eq!(code, 0, "{err2}");
    let j: serde_json::Value = serde_json::from_str(&out2).expect("one JSON object");
    let c = j["parameters"]["c"]["value"].as_f64().unwrap();
    assert!((c - 0.002).abs() < 1e-5, "{c}");
    let ci = &j["parameters"]["c"]["ci95"];
    // Noise-free data: the interval is narrow, around the estimate.
    assert!(ci[0].as_f64().unwrap() <= c && ci[1].as_f64().unwrap() >= c);
    assert!(ci[1].as_f64().unwrap() - ci[0].as_f64().unwrap() < 1e-4);
    assert!(j["rmse"].as_f64().unwrap() < 1e-5 && j["mae"].is_number());
    let svg = std::fs::read_to_string(&plot).unwrap();
    assert!(svg.contains("<svg") && svg.contains("measured"));
}

#[test]
fn error_surface_over_two_parameters() {
    // Thesis Fig 5.12: the MAE over k_m1 and k_m2 of the elbow.
    let text = model_text("elbow.msk");
    let specs: Vec<TrialSpec> = ["exp2", "exp3"]
        .iter()
        .map(|e| {
            spec(
                e,
                simulate(
                    &text,
                    Some("P2"),
                    Some(e),
                    &[],
                    2.0,
                    0.01,
                    &["theta"],
                    &["theta"],
                    0.0,
                    1,
                ),
                Some(e),
                &[],
            )
        })
        .collect();
    let src = Session::from_text("models/elbow.msk", text).unwrap();
    let opts = FitOptions {
        objective: msk::fit::Objective::Mae,
        ..FitOptions::default()
    };
    let pb = Problem::new(&src, &specs, &opts).unwrap();
    let x: Vec<f64> = P2.to_vec();
    let s = pb.surface(&x, 1, 3, (0.0, 436.0), (0.0, 296.0), 9);
    // The truth (218, 148) is the centre cell, where the MAE vanishes.
    assert!(s.z[4][4] < 1e-6, "{}", s.z[4][4]);
    let min_elsewhere =
        s.z.iter()
            .enumerate()
            .flat_map(|(r, row)| {
                row.iter()
                    .enumerate()
                    .filter(move |(c, _)| !(r == 4 && *c == 4))
                    .map(|(_, v)| *v)
            })
            .fold(f64::INFINITY, f64::min);
    assert!(min_elsewhere > s.z[4][4]);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("surface.svg");
    msk::report::plot::write_heatmap(
        &p,
        "MAE",
        "k_m1",
        "k_m2",
        &s.xs,
        &s.ys,
        &s.z,
        Some((218.0, 148.0)),
    )
    .unwrap();
    assert!(std::fs::read_to_string(&p).unwrap().contains("<rect"));
}

#[test]
fn malformed_data_is_refused_naming_row_or_column() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = pendulum_csv("time,theta", 1.0);
    let mut lines: Vec<String> = good.lines().map(String::from).collect();
    // Missing column: a column the model does not have.
    let missing = write_csv(d, "missing.csv", &good.replace("time,theta", "time,phi"));
    // Non-monotonic time at file row 11.
    let mut nm = lines.clone();
    nm.swap(10, 11);
    let nonmono = write_csv(d, "nonmono.csv", &(nm.join("\n") + "\n"));
    // A NaN run of 6 frames at rows 21-26.
    for l in lines.iter_mut().take(26).skip(20) {
        let t = l.split(',').next().unwrap().to_string();
        *l = format!("{t},NaN");
    }
    let nan = write_csv(d, "nan.csv", &(lines.join("\n") + "\n"));
    // Wrong unit: theta in kg.
    let unit = write_csv(
        d,
        "unit.csv",
        &good.replace("time,theta", "time,theta [kg]"),
    );
    // A row with a field missing.
    let short = write_csv(d, "short.csv", &good.replacen("\n0.05,", "\n0.05\n#", 1));
    let cases: [(&str, &[&str]); 5] = [
        (&missing, &["column `phi`", "missing"]),
        (&nonmono, &["row 12", "non-monotonic"]),
        (&nan, &["column `theta`", "rows 21-26", "NaN"]),
        (
            &unit,
            &["column `theta`", "wrong unit", "an angle (rad)", "not `kg`"],
        ),
        (&short, &["row 7", "fields"]),
    ];
    for (file, wants) in cases {
        let (code, out, err) = msk(&[
            "fit",
            "models/pendulum.msk",
            "--data",
            &format!("{file}@release"),
        ]);
        assert_eq!(code, 1, "{file}: {out}");
        for w in wants {
            assert!(err.contains(w), "{file}: `{w}` not in: {err}");
        }
    }
}

#[test]
fn data_without_experiment_is_refused_when_the_model_has_several() {
    for cmd in ["fit", "diagnose"] {
        let (code, out, err) = msk(&[
            cmd,
            "models/elbow.msk",
            "--data",
            "models/data/elbow_P2_exp3.csv",
        ]);
        assert_eq!(code, 1, "{cmd}: {out}");
        assert!(err.contains("names no experiment"), "{cmd}: {err}");
        for e in ["exp1", "exp2", "exp3_2kg"] {
            assert!(err.contains(e), "{cmd}: `{e}` not listed: {err}");
        }
    }
    // --experiment binds it; a model with one experiment needs no name.
    let (code, _, err) = msk(&[
        "fit",
        "models/elbow.msk",
        "--data",
        "models/data/elbow_P2_exp3.csv",
        "--experiment",
        "exp3",
        "--estimate",
        "b_arm",
    ]);
    assert_eq!(code, 0, "{err}");
    let dir = tempfile::tempdir().unwrap();
    let csv = write_csv(dir.path(), "p.csv", &pendulum_csv("time,theta", 1.0));
    let (code, _, err) = msk(&["fit", "models/pendulum.msk", "--data", &csv]);
    assert_eq!(code, 0, "{err}");
}

#[test]
fn bad_plot_extension_and_repeated_names_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let csv = write_csv(dir.path(), "p.csv", &pendulum_csv("time,theta", 1.0));
    let png = dir.path().join("fit.png");
    let cases: [(&[&str], &str); 3] = [
        (&["--plot", png.to_str().unwrap()], "name the file `.svg`"),
        (&["--estimate", "c,c"], "`c` is named twice"),
        (
            &["--estimate", "c,I_pivot", "--surface", "c,c"],
            "`c` is named twice",
        ),
    ];
    for (extra, want) in cases {
        let mut args = vec!["fit", "models/pendulum.msk", "--data", &csv];
        args.extend_from_slice(extra);
        let (code, out, err) = msk(&args);
        assert_eq!(code, 1, "{extra:?}: {out}");
        assert!(err.contains(want), "{extra:?}: {err}");
    }
    assert!(!png.exists());
}

#[test]
fn rows_are_file_lines_with_comments_between() {
    // Line 1 header, 2 and 4 comments, 6 a blank line: a sample keeps its line.
    let text = "time,theta\n# a\n0,0\n# b\n1,1\n\n0.5,0\n";
    let e = data::parse_csv("a.csv", text).unwrap_err();
    assert!(e.message().contains("row 7"), "{}", e.message());
    let text = "time,theta\n0,0\n# a\n1,\n# b\n2,NaN\n3,3\n";
    let (t, _) = data::parse_csv("a.csv", text).unwrap();
    assert!(t.notes[0].contains("rows 4-6"), "{:?}", t.notes);
    let text = "time,theta\n0,0\n# a\n1,\n2,\n3,\n# b\n4,\n5,1\n";
    let e = data::parse_csv("a.csv", text).unwrap_err();
    assert!(e.message().contains("rows 4-8"), "{}", e.message());
}

/// Markers of an arm at upper-arm tilt `alpha` and elbow angle `theta`.
fn arm_markers(alpha: f64, theta: f64, noise: &mut Noise) -> [[f64; 3]; 7] {
    let elb = [0.0, 0.0, 1.0];
    let s = [-alpha.sin(), 0.0, alpha.cos()];
    let f = [-(alpha + theta).sin(), 0.0, (alpha + theta).cos()];
    let at = |o: [f64; 3], d: [f64; 3], l: f64| [o[0] + l * d[0], o[1] + l * d[1], o[2] + l * d[2]];
    let sho = at(elb, s, 0.3);
    let wri = at(elb, f, 0.26);
    let mut m = [
        [sho[0], sho[1], sho[2] + 0.03],
        [sho[0] + 0.02, sho[1] - 0.04, sho[2] - 0.015],
        [sho[0] - 0.02, sho[1] + 0.04, sho[2] - 0.015],
        [elb[0], elb[1] + 0.035, elb[2]],
        [elb[0], elb[1] - 0.035, elb[2]],
        [wri[0], wri[1] + 0.025, wri[2]],
        [wri[0], wri[1] - 0.025, wri[2]],
    ];
    for p in &mut m {
        for v in p.iter_mut() {
            *v += 1e-4 * noise.gauss();
        }
    }
    m
}

#[test]
fn vicon_export_synchronised_averaged_and_fitted() {
    let text = model_text("elbow.msk");
    let truth = simulate(
        &text,
        Some("P2"),
        Some("exp3"),
        &[],
        2.5,
        0.005,
        &["theta"],
        &["theta"],
        0.0,
        0,
    );
    let alpha = 45f64.to_radians();
    let dir = tempfile::tempdir().unwrap();
    let mut tables = Vec::new();
    for (i, delay_frames) in [37usize, 120, 251].iter().enumerate() {
        let mut noise = Noise::new(100 + i as u64);
        let mut frames = Vec::new();
        for _ in 0..*delay_frames {
            frames.push(arm_markers(alpha, truth.columns[0][0], &mut noise));
        }
        for th in &truth.columns[0] {
            frames.push(arm_markers(alpha, *th, &mut noise));
        }
        let p = dir.path().join(format!("trial{i}.csv"));
        std::fs::write(&p, vicon::write(200.0, &frames)).unwrap();
        let (t, _) = data::load(
            &p,
            &data::LoadOptions {
                angle_name: None,
                packet: None,
                sync: true,
            },
        )
        .unwrap();
        assert!(
            t.notes.iter().any(|n| n.contains("synchronised")),
            "{:?}",
            t.notes
        );
        tables.push(t);
    }
    let avg = data::average(&tables).unwrap();
    // The release is found within two frames: the averaged record follows
    // the simulation to the marker noise, at the best shift of 0-2 frames.
    let rms_at = |shift: f64| {
        let n = 300;
        let s: f64 = (0..n)
            .map(|k| {
                let sim = data::interp(&truth.times, &truth.columns[0], avg.times[k] + shift);
                (avg.columns[0][k] - sim).powi(2)
            })
            .sum();
        (s / n as f64).sqrt()
    };
    let best = [0.0, 0.005, 0.01]
        .iter()
        .map(|&s| rms_at(s))
        .fold(f64::INFINITY, f64::min);
    assert!(best < 2e-3, "rms {best}");
    // Fitting b_arm to the averaged record recovers it.
    let src = Session::from_text("models/elbow.msk", text).unwrap();
    let opts = FitOptions {
        estimate: Some(vec!["b_arm".into()]),
        subject: Some("P2".into()),
        ..FitOptions::default()
    };
    let pb = Problem::new(&src, &[spec("exp3", avg, Some("exp3"), &[])], &opts).unwrap();
    let r = pb.fit(&opts).unwrap();
    let b = r.param("b_arm").unwrap().value;
    assert!((b - 0.285).abs() < 0.3 * 0.285, "b_arm {b}: {}", r.text());
}

#[test]
fn a_fitted_start_that_contradicts_the_first_samples_is_warned_about() {
    // The pendulum with its release angle estimated: at the true start no
    // warning; a start 0.05 rad (50 noise SDs of a sample) off the first
    // samples is named.
    let text = model_text("pendulum.msk")
        .replace(
            "coordinate theta start 0.75 rad",
            "coordinate theta start th0",
        )
        .replace(
            "experiment release { theta = 0.75 rad  duration 10 s }",
            "estimate th0 : rad in [-1, 1] guess 0.7\nexperiment release { duration 10 s }",
        );
    assert!(text.contains("start th0"), "{text}");
    let t = simulate(
        &text,
        None,
        Some("release"),
        &["th0=0.75"],
        2.0,
        0.005,
        &["theta"],
        &["theta"],
        1e-3,
        3,
    );
    let src = Session::from_text("start.msk", text).unwrap();
    let opts = FitOptions::default();
    let pb = Problem::new(&src, &[spec("release", t, Some("release"), &[])], &opts).unwrap();
    let at = |th0: f64| -> Vec<String> {
        let x: Vec<f64> = pb
            .vars
            .iter()
            .map(|v| if v.name == "th0" { th0 } else { v.guess })
            .collect();
        let r = pb.residuals(&x).unwrap();
        pb.start_warnings(&x, &r)
    };
    assert!(at(0.75).is_empty(), "{:?}", at(0.75));
    let w = at(0.80);
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("th0") && w[0].contains("contradicts the first") && w[0].contains("level"),
        "{w:?}"
    );
}
