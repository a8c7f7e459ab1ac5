//! The C3D path of the data loader: files written with `c3dio`'s writer
//! (marker positions of a known elbow trajectory, in mm) read back through
//! `msk::data::load`.

use c3dio::{C3d, DataFormat, MarkerPoint};
use msk::data::{self, vicon};
use std::path::{Path, PathBuf};

const RATE: f64 = 100.0;
const FRAMES: usize = 200;

fn truth(f: usize) -> f64 {
    let t = f as f64 / RATE;
    1.2 + 0.3 * (2.0 * std::f64::consts::PI * t).sin()
}

/// The thesis marker set (metres) for elbow angle `theta`, upper arm at
/// `alpha` from the vertical (as `arm_markers` in tests/fit.rs, no noise).
fn arm(alpha: f64, theta: f64) -> [[f64; 3]; 7] {
    let elb = [0.0, 0.0, 1.0];
    let s = [-alpha.sin(), 0.0, alpha.cos()];
    let f = [-(alpha + theta).sin(), 0.0, (alpha + theta).cos()];
    let at = |o: [f64; 3], d: [f64; 3], l: f64| [o[0] + l * d[0], o[1] + l * d[1], o[2] + l * d[2]];
    let sho = at(elb, s, 0.3);
    let wri = at(elb, f, 0.26);
    [
        [sho[0], sho[1], sho[2] + 0.03],
        [sho[0] + 0.02, sho[1] - 0.04, sho[2] - 0.015],
        [sho[0] - 0.02, sho[1] + 0.04, sho[2] - 0.015],
        [elb[0], elb[1] + 0.035, elb[2]],
        [elb[0], elb[1] - 0.035, elb[2]],
        [wri[0], wri[1] + 0.025, wri[2]],
        [wri[0], wri[1] - 0.025, wri[2]],
    ]
}

/// Writes the trajectory as a C3D (mm); `invalid` lists (frame from 0,
/// marker) points written with residual -1 (the C3D invalid mark).
fn write_c3d(path: &Path, format: DataFormat, scale: f32, invalid: &[(usize, usize)]) {
    let mut c3d = C3d::new();
    // c3dio's writer indexes these groups by name (it panics without them).
    for g in [
        "POINT",
        "ANALOG",
        "FORCE_PLATFORM",
        "EVENT",
        "EVENT_CONTEXT",
        "MANUFACTURER",
        "SEG",
    ] {
        c3d.parameters.insert_group(g, String::new());
    }
    for f in 0..FRAMES {
        let row: Vec<MarkerPoint> = arm(0.7, truth(f))
            .iter()
            .enumerate()
            .map(|(k, p)| {
                let mut mp = MarkerPoint::new(
                    (p[0] * 1e3) as f32,
                    (p[1] * 1e3) as f32,
                    (p[2] * 1e3) as f32,
                );
                mp.residual = if invalid.contains(&(f, k)) { -1.0 } else { 0.5 };
                mp.cameras = [true, true, true, false, false, false, false];
                mp
            })
            .collect();
        c3d.points.push_row(row);
    }
    c3d.points.labels = vicon::MARKERS.iter().map(|s| s.to_string()).collect();
    c3d.points.descriptions = vec![String::new(); 7];
    c3d.points.units = ['m', 'm', ' ', ' '];
    c3d.points.frame_rate = RATE as f32;
    // The magnitude: c3dio's writer negates it in the header for floats.
    c3d.points.scale_factor = scale;
    c3d.points.first_frame = 1;
    c3d.points.last_frame = FRAMES as u16;
    c3d.points.format = format;
    c3d.write_path(path.to_path_buf())
        .expect("c3dio writes the file");
    // The writer's own reader sees what was written (guards the set-up).
    let back = C3d::load_path(path.to_path_buf()).expect("c3dio reads it back");
    assert_eq!(back.points.points.rows(), FRAMES);
    assert_eq!(back.points.labels.len(), 7);
}

fn load(path: &Path) -> msk::diag::Result<data::Table> {
    data::load(
        path,
        &data::LoadOptions {
            angle_name: None,
            packet: None,
            sync: false,
        },
    )
    .map(|(t, _)| t)
}

fn file(dir: &tempfile::TempDir, name: &str) -> PathBuf {
    dir.path().join(name)
}

fn check_trajectory(format: DataFormat, scale: f32, tol: f64) {
    let dir = tempfile::tempdir().unwrap();
    let p = file(&dir, "arm.c3d");
    write_c3d(&p, format, scale, &[]);
    let t = load(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.names, vec!["theta".to_string()]);
    assert_eq!(t.len(), FRAMES);
    let mut worst: f64 = 0.0;
    for f in 0..FRAMES {
        assert!((t.times[f] - f as f64 / RATE).abs() < 1e-12, "time {f}");
        let err = (t.columns[0][f] - truth(f)).abs();
        assert!(
            err < tol,
            "frame {}: {} vs {} (err {err:.2e})",
            f + 1,
            t.columns[0][f],
            truth(f)
        );
        worst = worst.max(err);
    }
    assert!(
        !t.notes.iter().any(|n| n.contains("filled")),
        "{:?}",
        t.notes
    );
    eprintln!("worst angle error {worst:.2e}");
}

#[test]
fn c3d_float_trajectory_recovers_the_elbow_angle() {
    check_trajectory(DataFormat::Float, 0.1, 1e-4);
}

#[test]
fn c3d_integer_trajectory_recovers_the_elbow_angle_to_its_quantum() {
    // 0.05 mm steps on a 260 mm forearm: well under 1e-3 rad.
    check_trajectory(DataFormat::Integer, 0.05, 1e-3);
}

#[test]
fn c3d_invalid_marker_short_gap_filled_long_gap_refused() {
    let dir = tempfile::tempdir().unwrap();
    // WriA (marker 5) invalid at frame 23 (from 1): one frame, filled.
    let p = file(&dir, "short.c3d");
    write_c3d(&p, DataFormat::Float, 0.1, &[(22, 5)]);
    let t = load(&p).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(t.len(), FRAMES);
    assert!(
        t.notes
            .iter()
            .any(|n| n.contains("theta") && n.contains("filled") && n.contains("row 23")),
        "{:?}",
        t.notes
    );
    let th = &t.columns[0];
    assert!(
        (th[22] - 0.5 * (th[21] + th[23])).abs() < 1e-12,
        "linear fill"
    );
    assert!((th[22] - truth(22)).abs() < 1e-3);
    for f in (0..FRAMES).filter(|&f| f != 22) {
        assert!((th[f] - truth(f)).abs() < 1e-4, "frame {}", f + 1);
    }

    // Frames 40-44 (from 1): longer than MAX_FILL, refused naming them.
    const { assert!(data::MAX_FILL < 5) };
    let p = file(&dir, "long.c3d");
    let bad: Vec<(usize, usize)> = (39..44).map(|f| (f, 3)).collect();
    write_c3d(&p, DataFormat::Float, 0.1, &bad);
    let e = load(&p).expect_err("a 5-frame gap is refused").to_string();
    assert!(e.contains("rows 40-44"), "{e}");
    assert!(e.contains("theta"), "{e}");

    // Invalid on the first frame: cannot be interpolated.
    let p = file(&dir, "start.c3d");
    write_c3d(&p, DataFormat::Integer, 0.05, &[(0, 0)]);
    let e = load(&p)
        .expect_err("a gap at the start is refused")
        .to_string();
    assert!(e.contains("row 1"), "{e}");
}

#[test]
fn non_c3d_file_with_c3d_extension_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut header_only = vec![0u8; 512];
    header_only[0] = 2;
    header_only[1] = 0x50;
    // A plausible header and processor byte, then garbage claiming a huge
    // point grid and a parameter section running past the end.
    let mut garbage = vec![0xA5u8; 4096];
    garbage[0] = 2;
    garbage[1] = 0x50;
    garbage[512 + 3] = 0x54;
    let mut parameters_garbage = garbage.clone();
    for (k, b) in [
        (2, 7u8),
        (3, 0),
        (6, 1),
        (7, 0),
        (8, 10),
        (9, 0),
        (16, 4),
        (17, 0),
    ] {
        parameters_garbage[k] = b;
    }
    let cases: Vec<(&str, Vec<u8>)> = vec![
        ("empty.c3d", Vec::new()),
        (
            "text.c3d",
            b"Trajectories\n100\n,,ShoTop\nFrame,Sub Frame,X,Y,Z\n".to_vec(),
        ),
        ("header.c3d", header_only),
        ("garbage.c3d", garbage),
        ("params.c3d", parameters_garbage),
    ];
    for (name, bytes) in cases {
        let p = file(&dir, name);
        std::fs::write(&p, &bytes).unwrap();
        let e = load(&p).expect_err(name).to_string();
        assert!(e.contains(name), "{e}");
        assert!(e.contains("C3D"), "{e}");
    }
}

#[test]
fn truncated_c3d_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    for (format, scale) in [(DataFormat::Float, 1.0), (DataFormat::Integer, 0.1)] {
        let p = file(&dir, "whole.c3d");
        write_c3d(&p, format, scale, &[]);
        let bytes = std::fs::read(&p).unwrap();
        let half = file(&dir, "half.c3d");
        std::fs::write(&half, &bytes[..bytes.len() / 2]).unwrap();
        let e = load(&half).expect_err("half a file").to_string();
        assert!(e.contains("truncated") && e.contains("200 frames"), "{e}");
        // One frame short is refused too; the whole file is read.
        assert_eq!(load(&p).unwrap().len(), FRAMES);
    }
}

/// Mutations of C3D files written by c3dio: bytes anywhere, 16-bit words
/// of the header and parameter section set to extremes, truncations and
/// duplicated ranges. Each must load or fail with a C3D error, never
/// panic; those that made c3dio panic inside are then run through `msk`
/// itself, whose stderr must hold its error and no panic text.
#[test]
fn mutated_c3d_files_never_panic_and_print_no_panic_text() {
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngSeed, TestRunner};
    let dir = tempfile::tempdir().unwrap();
    let mut originals = Vec::new();
    for (k, (format, scale)) in [(DataFormat::Float, 1.0), (DataFormat::Integer, 0.1)]
        .into_iter()
        .enumerate()
    {
        let p = file(&dir, &format!("orig{k}.c3d"));
        write_c3d(&p, format, scale, &[(3, 2)]);
        originals.push(std::fs::read(&p).unwrap());
    }
    let env = |n: &str, d: u64| {
        std::env::var(n)
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(d)
    };
    let cfg = Config {
        cases: env("MSK_FUZZ_CASES", 10000) as u32,
        rng_seed: RngSeed::Fixed(env("MSK_FUZZ_SEED", 0x6333_6421)),
        failure_persistence: None,
        ..Config::default()
    };
    let limit = std::time::Duration::from_secs(env("MSK_FUZZ_SECONDS", 20));
    let start = std::time::Instant::now();
    let idx = any::<prop::sample::Index>;
    let edit = prop_oneof![
        // (kind, where, value): 0 a byte, 1 a header/parameter word, 2 truncate, 3 duplicate.
        (Just(0u8), idx(), any::<u16>()),
        (
            Just(1u8),
            idx(),
            prop::sample::select(vec![0u16, 1, 2, 0x7fff, 0x8000, 0xffff, 512, 255])
        ),
        (Just(2u8), idx(), any::<u16>()),
        (Just(3u8), idx(), any::<u16>()),
    ];
    let strategy = (0..originals.len(), prop::collection::vec(edit, 1..5));
    let caught = std::cell::RefCell::new(Vec::<Vec<u8>>::new());
    let tally = std::cell::Cell::new([0usize; 2]);
    let result = TestRunner::new(cfg).run(&strategy, |(f, edits)| {
        if start.elapsed() > limit {
            return Ok(());
        }
        let mut b = originals[f].clone();
        for (kind, at, v) in &edits {
            let len = b.len().max(1);
            match kind {
                0 if !b.is_empty() => {
                    let k = at.index(len);
                    b[k] = *v as u8;
                }
                1 if b.len() >= 2 => {
                    // The header and the parameter section: the first 3 blocks.
                    let k = at.index(len.min(1536) / 2) * 2;
                    b[k..k + 2].copy_from_slice(&v.to_le_bytes());
                }
                2 => b.truncate(at.index(len + 1)),
                3 if !b.is_empty() => {
                    let k = at.index(len);
                    let end = (k + usize::from(*v % 600)).min(b.len());
                    let piece = b[k..end].to_vec();
                    b.splice(k..k, piece);
                }
                _ => {}
            }
        }
        let t0 = std::time::Instant::now();
        let r = data::c3d::read_bytes("mutant.c3d", &b);
        prop_assert!(t0.elapsed() < std::time::Duration::from_secs(2));
        let mut n = tally.get();
        match r {
            Ok(t) => {
                prop_assert_eq!(t.columns[0].len(), t.times.len());
                n[0] += 1;
            }
            Err(e) => {
                let e = e.to_string();
                prop_assert!(e.contains("mutant.c3d"), "{}", e);
                if e.contains("malformed:") && caught.borrow().len() < 8 {
                    caught.borrow_mut().push(b.clone());
                }
                n[1] += 1;
            }
        }
        tally.set(n);
        Ok(())
    });
    let n = tally.get();
    let caught = caught.into_inner();
    eprintln!(
        "C3D mutations: {} cases in {:.1} s: {} read, {} refused ({} kept that c3dio panicked on)",
        n[0] + n[1],
        start.elapsed().as_secs_f64(),
        n[0],
        n[1],
        caught.len()
    );
    if let Err(e) = result {
        panic!("{e}");
    }
    assert!(
        n[0] + n[1] < 200 || !caught.is_empty(),
        "no mutant reached a panic inside c3dio: the quiet path is untested"
    );
    for (k, bytes) in caught.iter().enumerate() {
        let p = file(&dir, &format!("panics{k}.c3d"));
        std::fs::write(&p, bytes).unwrap();
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_msk"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(["fit", "models/elbow.msk", "--subject", "P2", "--data"])
            .arg(format!("{}@exp2", p.display()))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{err}");
        assert!(err.contains("not a readable C3D file"), "{err}");
        assert!(
            !err.contains("panicked") && !err.contains("backtrace"),
            "{err}"
        );
    }
}
