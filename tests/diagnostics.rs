//! Bad input gets a clear error with its location: each test
//! compiles a small `.msk` text with one mistake and checks the first
//! error's message and its exact `file:line:column`. Errors about
//! command-line arguments (no place in the file) must name the argument.

use msk::compile::{Options, compile};
use msk::diag::{Error, Source};

/// A valid pendulum; each test breaks one line of it.
const PENDULUM: &str = "\
model t
gravity 9.81 m/s^2 down
param m = 0.136 kg
param l_com = 0.125 m
estimate c : N m s/rad in [0, 0.01] guess 1e-4
segment ground fixed
segment bar {
  mass m
  com l_com
  inertia 2.955e-3 kg m^2 about joint
}
joint pivot hinge ground -> bar {
  coordinate theta start 0.75 rad
  range -90 deg .. 90 deg
  damping c
}
output theta, theta_dot
experiment release { theta = 0.5 rad  duration 2 s }
";

/// A valid elbow with a muscle wrapping the joint; the origin is 250 mm up
/// the upper arm, the wrapping circle 20 mm, the insertion 50 mm down the
/// forearm.
const ELBOW: &str = "\
model w
gravity 9.81 m/s^2 down
segment upper fixed angle 180 deg
segment fore {
  mass 1 kg
  com 0.15 m
  inertia 0.05 kg m^2 about joint
}
joint elbow hinge upper -> fore {
  coordinate theta start 90 deg
  range 30 deg .. 170 deg
}
muscle tri modified_hill {
  path upper at 250 mm -> wrap elbow radius 20 mm cw -> fore at 50 mm
  rest 200 mm
  spring 100 N/m
  damper 1 N s/m
}
";

fn opts(subject: Option<&str>, experiment: Option<&str>, sets: &[&str]) -> Options {
    Options {
        subject: subject.map(String::from),
        experiment: experiment.map(String::from),
        sets: sets
            .iter()
            .map(|s| msk::syntax::parse_assignment(s).expect("a NAME=VALUE test argument"))
            .collect(),
    }
}

/// Compiles `text` and returns its error; fails if it compiles.
fn error_with(text: &str, o: &Options) -> Error {
    match compile(&Source::new("t.msk", text), o) {
        Ok(_) => panic!("compiled, but an error was expected:\n{text}"),
        Err(e) => e,
    }
}

fn error(text: &str) -> Error {
    error_with(text, &Options::default())
}

/// `PENDULUM` (or another base) with one piece of text replaced.
fn edit(base: &str, from: &str, to: &str) -> String {
    assert!(base.contains(from), "`{from}` is not in the base model");
    base.replacen(from, to, 1)
}

/// Asserts the first error's message contains `message` and its location
/// is exactly `location`.
#[track_caller]
fn expect(e: &Error, message: &str, location: &str) {
    let rendered = e.render();
    assert!(
        e.message().contains(message),
        "message `{}` lacks `{message}`:\n{rendered}",
        e.message()
    );
    assert_eq!(
        e.location().as_deref(),
        Some(location),
        "wrong location:\n{rendered}"
    );
    // The terminal rendering names the same place.
    assert!(
        rendered.contains(location),
        "rendering lacks {location}:\n{rendered}"
    );
}

/// The help text of the first error.
fn help(e: &Error) -> String {
    e.diagnostics
        .iter()
        .find(|d| d.is_error())
        .and_then(|d| d.help.clone())
        .unwrap_or_default()
}

#[test]
fn bases_compile() {
    for base in [PENDULUM, ELBOW] {
        if let Err(e) = compile(&Source::new("t.msk", base), &Options::default()) {
            panic!("{}", e.render());
        }
    }
}

#[test]
fn syntax_error_points_at_the_unexpected_token() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = = 0.125 m",
    ));
    expect(
        &e,
        "syntax error: expected a value, found `=`",
        "t.msk:4:15",
    );
}

#[test]
fn syntax_error_at_an_unclosed_block() {
    let e = error(&edit(PENDULUM, "  damping c\n}", "  damping c\n"));
    expect(&e, "syntax error", "t.msk:17:1");
}

#[test]
fn unknown_name_suggests_the_closest() {
    let e = error(&edit(PENDULUM, "  com l_com", "  com l_cmo"));
    expect(&e, "unknown name `l_cmo`", "t.msk:9:7");
    assert_eq!(help(&e), "did you mean `l_com`?");
}

#[test]
fn duplicate_name_points_at_the_second_declaration() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param m = 0.125 m",
    ));
    expect(
        &e,
        "duplicate name `m`: already declared as a parameter at line 3",
        "t.msk:4:7",
    );
}

#[test]
fn unit_mismatch_of_a_subject_value() {
    let text = format!(
        "{PENDULUM}estimate k_m1 : N/m in [0, 1000] guess 90\nsubject P1 {{ k_m1 = 3 kg }}\n"
    );
    let e = error(&text);
    expect(
        &e,
        "unit mismatch: `k_m1` is declared in `N/m` but its value in subject `P1` is `kg`",
        "t.msk:20:21",
    );
}

#[test]
fn rotating_segment_without_inertia() {
    let e = error(&edit(
        PENDULUM,
        "  inertia 2.955e-3 kg m^2 about joint\n",
        "",
    ));
    expect(&e, "segment `bar` has no inertia", "t.msk:7:9");
}

#[test]
fn negative_mass() {
    let e = error(&edit(PENDULUM, "param m = 0.136 kg", "param m = -0.136 kg"));
    expect(
        &e,
        "the mass of `bar` must be positive, found -0.136 kg",
        "t.msk:8:8",
    );
}

#[test]
fn wrap_with_its_origin_inside_the_arc() {
    let e = error(&edit(ELBOW, "radius 20 mm", "radius 300 mm"));
    expect(
        &e,
        "the path of `tri` starts inside the wrapping circle around `elbow`",
        "t.msk:14:27",
    );
    assert!(
        help(&e).contains("radius smaller than the origin's distance"),
        "{}",
        help(&e)
    );
}

#[test]
fn insertion_exactly_on_the_wrapping_circle_is_refused() {
    let e = error(&edit(ELBOW, "radius 20 mm", "radius 50 mm"));
    expect(
        &e,
        "the insertion of `tri` lies on or inside the wrapping circle around `elbow`",
        "t.msk:14:57",
    );
    // The caret covers the insertion point and nothing after it.
    let span = e.diagnostics[0].span.expect("a span");
    assert_eq!(
        &e.source.as_ref().unwrap().text[span.start..span.end],
        "fore at 50 mm"
    );
    // However the distance rounds: other units, the joint away from the
    // origin of the upper arm, the insertion given across the forearm.
    for (from, to) in [
        (
            "radius 20 mm cw -> fore at 50 mm",
            "radius 0.05 m cw -> fore at 0.05 m",
        ),
        (
            "radius 20 mm cw -> fore at 50 mm",
            "radius 30 mm cw -> fore at (0 m, -30 mm)",
        ),
        (
            "radius 20 mm cw -> fore at 50 mm",
            "radius 0.1 m cw -> fore at (0.06 m, -0.08 m)",
        ),
        // 12^2 + 35^2 = 37^2, but the distance rounds to just above 37 mm.
        (
            "radius 20 mm cw -> fore at 50 mm",
            "radius 37 mm cw -> fore at (12 mm, -35 mm)",
        ),
        (
            "radius 20 mm cw -> fore at 50 mm",
            "radius 0.145 m cw -> fore at (0.1 m, -0.105 m)",
        ),
        (
            "upper -> fore {",
            "upper -> fore at 37 mm {\n  offset 0.3 rad",
        ),
    ] {
        let mut text = edit(ELBOW, from, to);
        if from.starts_with("upper") {
            text = edit(
                &text,
                "radius 20 mm cw -> fore at 50 mm",
                "radius 50 mm cw -> fore at 50 mm",
            );
        }
        let e = error(&text);
        assert!(
            e.message()
                .contains("lies on or inside the wrapping circle"),
            "{to}: {}",
            e.render()
        );
    }
}

#[test]
fn insertion_inside_the_wrapping_circle() {
    let e = error(&edit(ELBOW, "fore at 50 mm", "fore at 10 mm"));
    expect(
        &e,
        "the insertion of `tri` lies on or inside the wrapping circle around `elbow`",
        "t.msk:14:57",
    );
}

#[test]
fn start_outside_the_joint_range() {
    let e = error(&edit(PENDULUM, "start 0.75 rad", "start 100 deg"));
    expect(
        &e,
        "the start of `theta` (100.0000 deg) lies outside its range [-90.0000, 90.0000] deg",
        "t.msk:13:26",
    );
}

#[test]
fn experiment_start_outside_the_joint_range() {
    let e = error_with(
        &edit(PENDULUM, "theta = 0.5 rad", "theta = 2 rad"),
        &opts(None, Some("release"), &[]),
    );
    expect(
        &e,
        "the start of `theta` (114.5916 deg) lies outside its range",
        "t.msk:18:22",
    );
}

#[test]
fn set_start_outside_the_joint_range_names_the_argument() {
    let e = error_with(PENDULUM, &opts(None, None, &["theta=120deg"]));
    assert!(
        e.message().starts_with(
            "--set theta=120deg: the start of `theta` (120.0000 deg) lies outside its range"
        ),
        "{}",
        e.message()
    );
    assert_eq!(e.location(), None);
}

#[test]
fn unknown_subject_names_the_argument() {
    let text = format!("{PENDULUM}subject P1 {{ m = 1 kg }}\n");
    let e = error_with(&text, &opts(Some("P9"), None, &[]));
    assert!(
        e.message()
            .starts_with("--subject P9: t.msk has no subject `P9` (it defines: P1)"),
        "{}",
        e.message()
    );
    assert_eq!(e.location(), None);
}

#[test]
fn unknown_experiment_names_the_argument() {
    let e = error_with(PENDULUM, &opts(None, Some("relase"), &[]));
    assert!(
        e.message().starts_with(
            "--experiment relase: t.msk has no experiment `relase` (it defines: release)"
        ),
        "{}",
        e.message()
    );
    assert_eq!(e.location(), None);
}

/// The command line parses `--set` once (tests/cli.rs checks that its
/// error names the argument); the parse says what is wrong.
#[test]
fn set_value_that_is_not_a_number() {
    let e = msk::syntax::parse_assignment("theta=abc").unwrap_err();
    assert!(e.starts_with("`abc` is not a number"), "{e}");
    let e = msk::syntax::parse_assignment("theta").unwrap_err();
    assert!(e.starts_with("expected NAME=VALUE"), "{e}");
}

#[test]
fn set_value_in_the_wrong_unit() {
    let e = error_with(PENDULUM, &opts(None, None, &["theta=3kg"]));
    assert!(
        e.message().starts_with(
            "--set theta=3kg: unit mismatch: `theta` is an angle (rad), the value is `kg`"
        ),
        "{}",
        e.message()
    );
    let e = error_with(PENDULUM, &opts(None, None, &["m=3 m"]));
    assert!(
        e.message()
            .starts_with("--set m=3 m: unit mismatch: `m` is in `kg`, the value is in `m`"),
        "{}",
        e.message()
    );
    assert_eq!(e.location(), None);
    // The unit of `c` is declared; `m`'s comes from its value.
    let e = error_with(PENDULUM, &opts(None, None, &["c=1 N/m"]));
    assert!(
        e.message()
            .starts_with("--set c=1 N/m: unit mismatch: `c` is in `N m s/rad`"),
        "{}",
        e.message()
    );
}

#[test]
fn set_with_a_bare_number_takes_si_units() {
    let c = compile(
        &Source::new("t.msk", PENDULUM),
        &opts(None, None, &["m=0.1", "theta=0.25"]),
    )
    .expect("compiles");
    let m = c.model.params.iter().find(|p| p.name == "m").unwrap();
    assert_eq!(m.value, 0.1);
    assert_eq!(m.unit.dim, msk::units::Dim::MASS);
}

#[test]
fn set_of_an_unknown_name() {
    let e = error_with(PENDULUM, &opts(None, None, &["nosuch=1"]));
    assert!(
        e.message().starts_with(
            "--set nosuch=1: `nosuch` is not a parameter, start state or input of t.msk"
        ),
        "{}",
        e.message()
    );
    let e = error_with(PENDULUM, &opts(None, None, &["thetta=1rad"]));
    assert!(
        e.message().contains("(did you mean `theta`?)"),
        "{}",
        e.message()
    );
}

#[test]
fn unknown_function() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = sqtr(0.01) * 1 m",
    ));
    expect(&e, "unknown function `sqtr`", "t.msk:4:15");
    assert_eq!(help(&e), "did you mean `sqrt`?");
}

#[test]
fn wrong_argument_count() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = atan2(1) * 1 m",
    ));
    expect(&e, "`atan2` takes 2 arguments, found 1", "t.msk:4:15");
}

#[test]
fn adding_incompatible_units() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = 0.1 m + 25 g",
    ));
    expect(&e, "unit mismatch: cannot add `m` and `kg`", "t.msk:4:15");
}

#[test]
fn sine_of_a_length() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = sin(0.1 m) * 1 m",
    ));
    expect(
        &e,
        "`sin` needs a plain number or an angle, found `m`",
        "t.msk:4:19",
    );
}

#[test]
fn unknown_segment_in_a_joint() {
    let e = error(&edit(PENDULUM, "ground -> bar", "groud -> bar"));
    expect(&e, "unknown segment `groud`", "t.msk:12:19");
    assert_eq!(help(&e), "did you mean `ground`?");
}

#[test]
fn two_joints_moving_one_segment() {
    let text = format!("{PENDULUM}joint second hinge ground -> bar {{ coordinate phi }}\n");
    let e = error(&text);
    expect(
        &e,
        "`bar` is already moved by joint `pivot`; each segment hangs from one joint",
        "t.msk:19:30",
    );
}

#[test]
fn joint_without_a_coordinate() {
    let e = error(&edit(PENDULUM, "  coordinate theta start 0.75 rad\n", ""));
    expect(&e, "joint `pivot` has no coordinate", "t.msk:12:7");
}

#[test]
fn parameter_that_depends_on_itself() {
    let text = edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = 2 * l_half\nparam l_half = l_com / 2",
    );
    let e = error(&text);
    expect(&e, "the value of `l_com` depends on itself", "t.msk:4:7");
}

#[test]
fn empty_estimate_bounds() {
    let e = error(&edit(
        PENDULUM,
        "in [0, 0.01] guess 1e-4",
        "in [0.01, 0] guess 1e-4",
    ));
    expect(
        &e,
        "the bounds of `c` are empty: lower >= upper",
        "t.msk:5:10",
    );
}

#[test]
fn no_gravity() {
    let e = error(&edit(PENDULUM, "gravity 9.81 m/s^2 down\n", ""));
    expect(&e, "the model declares no gravity", "t.msk:1:7");
    assert!(help(&e).contains("gravity 9.81 m/s^2 down"), "{}", help(&e));
}

#[test]
fn unknown_output() {
    let e = error(&edit(
        PENDULUM,
        "output theta, theta_dot",
        "output theta, thetadot",
    ));
    expect(&e, "unknown output `thetadot`", "t.msk:17:15");
    assert_eq!(help(&e), "did you mean `theta_dot`?");
}

#[test]
fn number_too_large() {
    let e = error(&edit(PENDULUM, "param m = 0.136 kg", "param m = 1e999 kg"));
    expect(&e, "`1e999` is too large for a number", "t.msk:3:11");
}

#[test]
fn unit_exponent_too_large() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = 0.125 m^99999999999",
    ));
    expect(&e, "unit exponent too large", "t.msk:4:21");
}

#[test]
fn deeply_nested_expression() {
    let deep = format!(
        "param l_com = {}0.125 m{}",
        "(".repeat(300),
        ")".repeat(300)
    );
    let e = error(&edit(PENDULUM, "param l_com = 0.125 m", &deep));
    // At the parenthesis that goes one level too deep.
    expect(
        &e,
        "expression nested too deeply: more than 256 levels",
        "t.msk:4:271",
    );
}

#[test]
fn long_chain_of_lets() {
    let mut text = format!("{PENDULUM}let x0 = 1 m\n");
    for i in 0..600 {
        text.push_str(&format!("let x{} = x{i} + 1 m\n", i + 1));
    }
    text.push_str("param far = x600\n");
    let e = error(&text);
    assert!(e.message().starts_with("expression nested too deeply: more than 300 levels through operators, `let`s and parameters"), "{}", e.message());
    assert!(
        e.location().is_some_and(|l| l.starts_with("t.msk:")),
        "{:?}",
        e.location()
    );
}

#[test]
fn let_defined_in_terms_of_itself() {
    let text = format!("{PENDULUM}let a = b + 1 m\nlet b = a * 2\nparam z = a\n");
    let e = error(&text);
    expect(&e, "`a` is defined in terms of itself", "t.msk:19:1");
}

#[test]
fn dimension_exponent_overflow() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = 0.125 m^100 m^100",
    ));
    expect(&e, "unit exponent too large", "t.msk:4:27");
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = (1 m^100) * (1 m^100)",
    ));
    expect(&e, "dimension exponent too large", "t.msk:4:16");
}

#[test]
fn value_too_large_in_si_units() {
    let e = error(&edit(
        PENDULUM,
        "param l_com = 0.125 m",
        "param l_com = 1e300 km^3",
    ));
    expect(
        &e,
        "`1e300 km^3` is too large for a number in SI units",
        "t.msk:4:15",
    );
}

/// `ELBOW` with flexion declared to lower theta and one role for `tri`.
fn elbow_with_role(role: &str) -> String {
    let flexion = edit(
        ELBOW,
        "range 30 deg .. 170 deg",
        "range 30 deg .. 170 deg\n  flexion decreases",
    );
    edit(
        &flexion,
        "damper 1 N s/m",
        &format!("damper 1 N s/m\n  {role}"),
    )
}

#[test]
fn a_muscle_role_that_holds_over_the_range_compiles() {
    // `tri` wraps the back of the elbow: it drives theta up, and flexion
    // lowers theta, so it extends the elbow everywhere in 30..170 deg.
    let text = elbow_with_role("extends elbow");
    if let Err(e) = compile(&Source::new("t.msk", text.as_str()), &Options::default()) {
        panic!("{}", e.render());
    }
}

#[test]
fn a_muscle_declared_to_flex_that_extends_is_refused_with_the_angle() {
    let e = error(&elbow_with_role("flexes elbow"));
    expect(
        &e,
        "muscle `tri` is declared to flex `elbow`, but its moment arm about `theta` is +",
        "t.msk:19:3",
    );
    assert!(e.message().contains("(it extends there)"), "{}", e.render());
    assert!(e.message().contains("theta = 30.0 deg"), "{}", e.render());
    assert!(help(&e).contains("other side of the joint centre"));
}

#[test]
fn a_muscle_role_needs_the_joint_to_say_which_way_flexion_goes() {
    let text = edit(ELBOW, "damper 1 N s/m", "damper 1 N s/m\n  extends elbow");
    let e = error(&text);
    expect(
        &e,
        "the joint does not say which way flexion goes",
        "t.msk:18:3",
    );
    assert!(help(&e).contains("flexion decreases"), "{}", help(&e));
}

#[test]
fn a_muscle_role_at_a_joint_the_model_lacks_is_refused() {
    let e = error(&elbow_with_role("extends knee"));
    expect(
        &e,
        "declared to extend `knee`, which is no joint",
        "t.msk:19:11",
    );
}

#[test]
fn flexion_declared_twice_is_refused() {
    let text = edit(
        ELBOW,
        "range 30 deg .. 170 deg",
        "range 30 deg .. 170 deg\n  flexion decreases\n  flexion increases",
    );
    expect(
        &error(&text),
        "says twice which way flexion goes",
        "t.msk:13:3",
    );
}
