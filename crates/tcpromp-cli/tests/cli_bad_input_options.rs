//! Rules every subcommand shares: missing arguments, output folders, quaternions, positions, spellings.
//! Every case ends with exit code 2 (1 for "no solution"), exactly one line on stderr naming
//! what and where, no panic, and no output file left behind (`bad_input/mod.rs`).

mod bad_input;

use bad_input::*;
use std::path::PathBuf;

#[test]
fn experiment_rejects_unknown_names_and_unusable_output_folders() {
    let i = Inputs::new();
    let dir: PathBuf = i.dir.path().join("exp");
    case(
        &["experiment", "table9", "--out", dir.to_str().unwrap()],
        2,
        &["table9"],
        Some(dir.to_str().unwrap()),
    );
    case(
        &[
            "experiment",
            "table2",
            "--quick",
            "--out",
            &i.p("empty.csv"),
        ],
        2,
        &["empty.csv"],
        None,
    );
}

/// An existing folder that nobody may create files in (sysfs refuses even root).
#[cfg(target_os = "linux")]
#[test]
fn an_unwritable_output_folder_is_one_error_line() {
    let joints = joints_csv();
    let out = "/sys/tcpromp-cli-test.json";
    case(
        &["encode", "--trajectories", &joints, "--out", out],
        2,
        &[out],
        Some(out),
    );
    case(
        &[
            "demo",
            "--mode",
            "above",
            "--out",
            "/sys/tcpromp-cli-test.csv",
        ],
        2,
        &["/sys/tcpromp-cli-test.csv"],
        Some("/sys/tcpromp-cli-test.csv"),
    );
}

#[test]
fn missing_arguments_are_named() {
    for (args, needle) in [
        (&["fk"][..], "--q <Q1,...,QN>"),
        (&["check", "--scene", "x.toml"], "--trajectory <TRAJECTORY>"),
        (&["optimize", "--out", "x.json"], "--problem <FILE.json>"),
        (&["experiment"], "<NAME>"),
        (&["sample", "--out", "x"], "--promp <PROMP>"),
    ] {
        case(args, 2, &["not provided", needle], None);
    }
    case(
        &["encode", "--n-basis", "x"],
        2,
        &["'x'", "--n-basis"],
        None,
    );
}

#[test]
fn quaternions_within_1e_3_of_unit_norm_are_normalised_everywhere() {
    // ik --pose: four-decimal √½ (norm 0.99999) is accepted and solved.
    let out = run(&[
        "ik",
        "--pose",
        "0.3,0,0.3,0.7071,0.7071,0,0",
        "--restarts",
        "5",
    ]);
    assert_ne!(out.status.code(), Some(2), "{out:?}");
    assert!(!String::from_utf8_lossy(&out.stderr).contains("quaternion"));
    // 1e-3 off is the edge of the rule; 2e-3 is refused, in ik and in generalize alike.
    case(
        &["ik", "--pose", "0.3,0,0.3,1.002,0,0,0"],
        2,
        &["--pose", "norm", "unit quaternion"],
        None,
    );
    let dir = tempfile::tempdir().unwrap();
    let out_csv = path(dir.path(), "g.csv");
    let demo = format!("{}/../../data/demos/above.csv", env!("CARGO_MANIFEST_DIR"));
    let base = generalize(&demo, &out_csv);
    let ok = run(&[&base[..], &["--start-orientation", "0,0.7071,0.7071,0"]].concat());
    assert!(ok.status.success(), "{ok:?}");
    std::fs::remove_file(&out_csv).unwrap();
    case(
        &[&base[..], &["--start-orientation", "0,1.002,0,0"]].concat(),
        2,
        &["--start-orientation", "norm 1.002"],
        Some(&out_csv),
    );
}

#[test]
fn positions_beyond_100_m_are_refused_before_the_work() {
    let dir = tempfile::tempdir().unwrap();
    let out_csv = path(dir.path(), "g.csv");
    let far = demo_with_row_x(dir.path(), "1e308");
    // The demonstration row with x = 1e308 is line 7 (header, then rows 0..5).
    case(
        &generalize(&far, &out_csv),
        2,
        &["demo_x1e308.csv:7", "x = 1e308 m is beyond"],
        Some(&out_csv),
    );
    let demo = demo_with_row_x(dir.path(), "0.35");
    for (option, value, needle) in [
        ("--start", "1e308,0,0.1", "--start"),
        ("--end", "0.5,-250,0.1", "y = -250"),
    ] {
        let mut args = generalize(&demo, &out_csv);
        let k = args.iter().position(|a| *a == option).unwrap();
        args[k + 1] = value;
        case(&args, 2, &[option, needle], Some(&out_csv));
    }
    case(
        &[
            &generalize(&demo, &out_csv)[..],
            &["--via", "10,0.4,0,1000"],
        ]
        .concat(),
        2,
        &["--via #1", "z = 1000"],
        Some(&out_csv),
    );
    case(
        &["ik", "--pose", "0,0,1e300,0,1,0,0"],
        2,
        &["--pose", "z = 1e300 m is beyond"],
        None,
    );
    let joints = path(dir.path(), "big_joints.csv");
    std::fs::write(&joints, "t,q1,q2\n0,0.1,0\n0.1,1e308,0\n0.2,0.3,0\n").unwrap();
    let promp = path(dir.path(), "p.json");
    case(
        &["encode", "--trajectories", &joints, "--out", &promp],
        2,
        &["big_joints.csv:3", "q1", "1e308 is beyond"],
        Some(&promp),
    );
    let scene = path(dir.path(), "far.toml");
    std::fs::write(&scene, "[start]\nposition = [0.3, 1e6, 0.1]\n").unwrap();
    case(
        &["scene", &scene],
        2,
        &["far.toml", "y = 1e6 m is beyond"],
        None,
    );
}

#[test]
fn an_existing_file_or_unwritable_folder_as_out_is_refused_before_the_work() {
    let i = Inputs::new();
    let file = i.p("empty.csv");
    case(
        &["experiment", "table3", "--quick", "--out", &file],
        2,
        &["--out", "empty.csv", "a file of that name exists"],
        None,
    );
    let (promp3, missing) = (i.p("promp3.json"), path(i.dir.path(), "no/such/folder"));
    let sample = ["sample", "--promp", &promp3, "--mean", "--out"];
    cases(
        &sample,
        &[
            (&[&file], &["--out", "a file of that name exists"], None),
            (&[&missing], &["does not exist"], Some(&missing)),
        ],
    );
    #[cfg(target_os = "linux")]
    cases(
        &sample,
        &[(
            &["/sys/tcpromp-samples"],
            &["/sys/tcpromp-samples", "cannot write"],
            Some("/sys/tcpromp-samples"),
        )],
    );
}

#[test]
fn one_spelling_of_the_moment_set_across_commands() {
    let i = Inputs::new();
    let promp = i.p("promp7.json");
    let enc = run(&["encode", "--trajectories", &joints_csv(), "--out", &promp]);
    assert!(enc.status.success(), "{enc:?}");
    let scene = scene();
    let constraints = [
        "constraints",
        "--promp",
        &promp,
        "--scene",
        &scene,
        "--moment-set",
    ];
    // `sigma-points` is optimize's spelling; constraints takes it (and its older `sigma`).
    for spelling in ["sigma-points", "sigma"] {
        let out = run(&[&constraints[..], &[spelling, "--monte-carlo", "0"]].concat());
        assert!(out.status.success(), "{spelling}: {out:?}");
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("moment set sigma-points"),
            "{out:?}"
        );
    }
    case(
        &[&constraints[..], &["sigmas"]].concat(),
        2,
        &["use corners or sigma-points"],
        None,
    );
    let help = run(&["experiment", "--help"]);
    assert!(String::from_utf8_lossy(&help.stdout).contains("paper"));
}
