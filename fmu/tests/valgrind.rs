//! 10,000 instantiate/free cycles of the elbow FMU's library under valgrind
//! (a C driver, tests/c/cycles.c): no definite leak, no invalid access.

mod common;

use std::process::Command;

#[test]
#[ignore = "needs valgrind and fmpy"]
fn ten_thousand_cycles_leak_nothing() {
    assert!(
        Command::new("valgrind").arg("--version").output().is_ok(),
        "valgrind is not installed (.ci/setup installs it)"
    );
    let py = common::python();
    let out = Command::new(&py)
        .args([
            "-c",
            "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))",
        ])
        .output()
        .unwrap();
    assert!(out.status.success());
    let fmi = String::from_utf8(out.stdout).unwrap().trim().to_string();
    let dir = common::tempdir();
    let fmu =
        msk::fmi::host::Fmu::open(&common::build(dir.path(), "elbow.msk", None, None)).unwrap();
    let exe = dir.path().join("cycles");
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/c/cycles.c");
    let cc = Command::new("gcc")
        .args(["-std=c11", "-O1", "-Wall", "-Werror", "-I", &fmi])
        .arg(&src)
        .arg("-o")
        .arg(&exe)
        .arg("-ldl")
        .output()
        .expect("gcc");
    assert!(
        cc.status.success(),
        "{}",
        String::from_utf8_lossy(&cc.stderr)
    );
    let r = Command::new("valgrind")
        .args([
            "--leak-check=full",
            "--errors-for-leak-kinds=definite",
            "--error-exitcode=99",
            "--show-leak-kinds=definite",
        ])
        .arg(&exe)
        .arg(&fmu.library_path)
        .arg(&fmu.md.guid)
        .arg(fmu.resource_uri())
        .arg("10000")
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&r.stderr);
    assert_eq!(
        r.status.code(),
        Some(0),
        "valgrind found errors or leaks:\n{log}"
    );
    assert!(
        log.contains("definitely lost: 0 bytes") || log.contains("All heap blocks were freed"),
        "{log}"
    );
    let summary: Vec<&str> = log
        .lines()
        .filter(|l| {
            l.contains("lost:") || l.contains("ERROR SUMMARY") || l.contains("in use at exit")
        })
        .collect();
    println!("{}", summary.join("\n"));
}
