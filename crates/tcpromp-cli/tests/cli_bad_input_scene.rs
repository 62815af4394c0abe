//! Bad input to `scene`, `check` and `constraints`: scenes, trajectories, options.
//! Every case ends with exit code 2 (1 for "no solution"), exactly one line on stderr naming
//! what and where, no panic, and no output file left behind (`bad_input/mod.rs`).

mod bad_input;

use bad_input::*;

#[test]
fn scene_check_and_constraints_reject_bad_scenes_trajectories_and_options() {
    let i = Inputs::new();
    for (input, needle) in [
        ("missing.toml", "missing.toml"),
        ("folder", "folder"),
        ("empty.toml", "empty"),
        ("bad.toml", "bad.toml:1"),
        ("bad.json", "bad.json:1"),
        ("radius_nan.toml", "obstacles[0].radius"),
    ] {
        case(&["scene", &i.p(input)], 2, &[needle], None);
        case(
            &[
                "check",
                "--scene",
                &i.p(input),
                "--trajectory",
                &joints_csv(),
            ],
            2,
            &[needle],
            None,
        );
    }
    let scene = scene();
    for (input, needle) in [
        ("missing.csv", "missing.csv"),
        ("folder", "folder"),
        ("empty.csv", "empty.csv:1"),
        ("bad.csv", "bad.csv:1"),
        ("j3.csv", "3 joints"),
        ("jnan.csv", "jnan.csv:2"),
    ] {
        case(
            &["check", "--scene", &scene, "--trajectory", &i.p(input)],
            2,
            &[needle],
            None,
        );
    }
    let joints = joints_csv();
    for (option, value, needle) in [
        ("--margin", "-1", "margin"),
        ("--margin", "nan", "margin"),
        ("--tolerance", "inf", "tolerance"),
        ("--sub-steps", "0", "sub-steps"),
    ] {
        case(
            &[
                "check",
                "--scene",
                &scene,
                "--trajectory",
                &joints,
                option,
                value,
            ],
            2,
            &[needle],
            None,
        );
    }
    let promp3 = i.p("promp3.json");
    for (input, needle) in [
        ("missing.json", "missing.json"),
        ("folder", "folder"),
        ("empty.json", "empty.json:1"),
        ("bad.json", "bad.json:1"),
        ("promp3.json", "3 joints"),
    ] {
        case(
            &["constraints", "--promp", &i.p(input), "--scene", &scene],
            2,
            &[needle],
            None,
        );
    }
    for (option, value, needle) in [
        ("--alpha", "2", "--alpha"),
        ("--alpha", "nan", "--alpha"),
        ("--margin", "-1", "--margin"),
        ("--moment-set", "foo", "--moment-set"),
    ] {
        case(
            &[
                "constraints",
                "--promp",
                &promp3,
                "--scene",
                &scene,
                option,
                value,
            ],
            2,
            &[needle],
            None,
        );
    }
}

#[test]
fn check_of_a_trajectory_beyond_the_joint_limits_is_not_clear_with_one_line() {
    let i = Inputs::new();
    let beyond = i.p("beyond.csv");
    std::fs::write(
        &beyond,
        "t,q1,q2,q3,q4,q5,q6,q7\n0,0,9,0,0,0,0,0\n0.1,0,0,0,0,0,0,0\n",
    )
    .unwrap();
    case(
        &["check", "--scene", &scene(), "--trajectory", &beyond],
        1,
        &["not clear", "beyond.csv"],
        None,
    );
    let out = run(&["check", "--scene", &scene(), "--trajectory", &beyond]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("joint joint2 at 9.0000 outside"), "{text}");
}
