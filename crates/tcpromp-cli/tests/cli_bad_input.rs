//! Bad input to every subcommand: missing files, folders instead of files, empty and malformed
//! files, NaN/∞, wrong joint counts, unreachable poses, out-of-limit joints, output paths that
//! cannot be written. Every case must end with exit code 2 (1 for "no solution"), exactly one
//! line on stderr naming what and where, no panic, and no output file left behind.

use std::path::{Path, PathBuf};
use std::process::Command;

const SCENES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes");

fn scene() -> String {
    format!("{SCENES}/single_obstacle.toml")
}

fn tool_csv() -> String {
    format!("{SCENES}/single_obstacle_above_tool.csv")
}

fn joints_csv() -> String {
    format!("{SCENES}/single_obstacle_above_joints.csv")
}

/// A temporary folder holding the bad input files every case draws on.
struct Inputs {
    dir: tempfile::TempDir,
}

impl Inputs {
    fn new() -> Self {
        let dir = tempfile::tempdir().unwrap();
        let files: &[(&str, &str)] = &[
            ("empty.csv", ""),
            ("empty.toml", ""),
            ("empty.json", ""),
            ("bad.csv", "t,x,y\n0,1\nfoo\n"),
            ("bad.toml", "this is [not toml\n"),
            ("bad.json", "{\"a\": "),
            (
                "nan_tool.csv",
                "t,x,y,z,qw,qx,qy,qz\n0,NaN,0,0.1,1,0,0,0\n0.1,0.3,0,0.1,1,0,0,0\n",
            ),
            (
                "inf_tool.csv",
                "t,x,y,z,qw,qx,qy,qz\n0,inf,0,0.1,1,0,0,0\n0.1,0.3,0,0.1,1,0,0,0\n",
            ),
            ("j3.csv", "t,q1,q2,q3\n0,0,0,0\n0.1,0,0,0\n"),
            (
                "jnan.csv",
                "t,q1,q2,q3,q4,q5,q6,q7\n0,0,0,0,0,0,0,NaN\n0.1,0,0,0,0,0,0,0\n",
            ),
            (
                "radius_nan.toml",
                "[[obstacles]]\ntype = \"sphere\"\ncenter = [0.3, 0.0, 0.3]\nradius = nan\n",
            ),
            ("empty.urdf", ""),
            ("bad.urdf", "<robot"),
            ("cam3.json", "[[1,0,0],[0,1,0]]"),
            (
                "cam_scaled.json",
                "[[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]",
            ),
        ];
        for (name, text) in files {
            std::fs::write(dir.path().join(name), text).unwrap();
        }
        std::fs::create_dir(dir.path().join("folder")).unwrap();
        // Ten tool samples 5 m away: well formed, out of the arm's reach.
        let mut far = String::from("t,x,y,z,qw,qx,qy,qz\n");
        for i in 0..10 {
            far.push_str(&format!("{},{},0,0.1,0,1,0,0\n", f64::from(i) * 0.1, 5.0));
        }
        std::fs::write(dir.path().join("far_tool.csv"), far).unwrap();
        // A small ProMP with 3 joints (the scene's robot has 7).
        let promp3 = dir.path().join("promp3.json");
        let out = run(&[
            "encode",
            "--trajectories",
            &path(dir.path(), "j3.csv"),
            "--n-basis",
            "3",
            "--n-steps",
            "5",
            "--out",
            promp3.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{out:?}");
        Inputs { dir }
    }

    fn p(&self, name: &str) -> String {
        path(self.dir.path(), name)
    }
}

fn path(dir: &Path, name: &str) -> String {
    dir.join(name).to_str().unwrap().to_string()
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
        .args(args)
        .output()
        .expect("the tcpromp binary runs")
}

/// Runs one case: the exit code, one stderr line containing every needle, no panic, and
/// `output` (if any) does not exist afterwards.
fn case(args: &[&str], code: i32, needles: &[&str], output: Option<&str>) {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
    for n in needles {
        assert!(err.contains(n), "{args:?}: stderr lacks {n:?}: {err}");
    }
    if let Some(o) = output {
        assert!(!Path::new(o).exists(), "{args:?} left {o}");
    }
}

#[test]
fn fk_and_ik_reject_bad_joints_poses_and_robot_files() {
    let i = Inputs::new();
    let home = "0,0,0,0,0,0,0";
    case(&["fk", "--q", "0,0,0"], 2, &["--q", "expected 7"], None);
    case(
        &["fk", "--q", "0,0,0,0,0,0,NaN"],
        2,
        &["--q", "value 7"],
        None,
    );
    case(&["fk", "--q", "0,9,0,0,0,0,0"], 2, &["--q", "joint2"], None);
    case(
        &["fk", "--q", home, "--robot", &i.p("missing.urdf")],
        2,
        &["missing.urdf"],
        None,
    );
    case(
        &["fk", "--q", home, "--robot", &i.p("folder")],
        2,
        &["folder"],
        None,
    );
    case(
        &["fk", "--q", home, "--robot", &i.p("empty.urdf")],
        2,
        &["empty.urdf"],
        None,
    );
    case(
        &["fk", "--q", home, "--robot", &i.p("bad.urdf")],
        2,
        &["bad.urdf:1"],
        None,
    );
    case(&["fk", "--q", home, "--bogus"], 2, &["--bogus"], None);
    let pose = "0.4,0,0.2,0,1,0,0";
    case(
        &["ik", "--pose", "0.4,0,0.2,1,1,0,0"],
        2,
        &["--pose", "unit quaternion"],
        None,
    );
    case(
        &["ik", "--pose", "0.4,0,0.2,NaN,0,0,0"],
        2,
        &["--pose", "value 4"],
        None,
    );
    case(
        &["ik", "--pose", "0.4,0,0.2"],
        2,
        &["--pose", "expected 7"],
        None,
    );
    case(
        &["ik", "--pose", pose, "--initial", "0,9,0,0,0,0,0"],
        2,
        &["--initial", "joint2"],
        None,
    );
    case(
        &["ik", "--pose", pose, "--initial", "0,0"],
        2,
        &["--initial", "expected 7"],
        None,
    );
    case(
        &["ik", "--pose", "5,0,0,0,1,0,0", "--restarts", "1"],
        1,
        &["no solution"],
        None,
    );
}

#[test]
fn ik_path_rejects_bad_pose_files_and_outputs() {
    let i = Inputs::new();
    let out = i.p("joints.csv");
    for (input, needle) in [
        ("missing.csv", "missing.csv"),
        ("folder", "folder"),
        ("empty.csv", "empty.csv"),
        ("bad.csv", "bad.csv:1"),
        ("nan_tool.csv", "nan_tool.csv:2"),
        ("inf_tool.csv", "inf_tool.csv:2"),
        ("j3.csv", "j3.csv:1"),
    ] {
        case(
            &["ik-path", "--poses", &i.p(input), "--out", &out],
            2,
            &[needle],
            Some(&out),
        );
    }
    let tool = tool_csv();
    case(
        &[
            "ik-path",
            "--poses",
            &tool,
            "--out",
            &out,
            "--initial",
            "0,0",
        ],
        2,
        &["--initial", "expected 7"],
        Some(&out),
    );
    case(
        &[
            "ik-path",
            "--poses",
            &tool,
            "--out",
            &out,
            "--initial",
            "0,9,0,0,0,0,0",
        ],
        2,
        &["--initial", "joint2"],
        Some(&out),
    );
    let missing = i.p("no/joints.csv");
    case(
        &["ik-path", "--poses", &tool, "--out", &missing],
        2,
        &["--out", "does not exist"],
        Some(&missing),
    );
    case(
        &["ik-path", "--poses", &tool, "--out", &i.p("folder")],
        2,
        &["--out", "is a folder"],
        None,
    );
    case(
        &[
            "ik-path",
            "--poses",
            &i.p("far_tool.csv"),
            "--out",
            &out,
            "--restarts",
            "0",
        ],
        1,
        &["nothing written"],
        Some(&out),
    );
}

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
fn demo_generalize_and_encode_reject_bad_input_without_writing_anything() {
    let i = Inputs::new();
    let out = i.p("out.csv");
    let cam = i.p("cam.json");
    let missing = i.p("no/out.csv");
    case(
        &["demo", "--mode", "sideways", "--out", &out],
        2,
        &["mode"],
        Some(&out),
    );
    case(
        &["demo", "--mode", "above", "--out", &missing],
        2,
        &["--out", "does not exist"],
        Some(&missing),
    );
    case(
        &["demo", "--mode", "above", "--out", &i.p("folder")],
        2,
        &["is a folder"],
        None,
    );
    case(
        &["demo", "--mode", "above", "--out", &out, "--start", "0,0"],
        2,
        &["--start"],
        Some(&out),
    );
    case(
        &[
            "demo", "--mode", "above", "--out", &out, "--start", "0,0,nan",
        ],
        2,
        &["--start"],
        Some(&out),
    );
    case(
        &[
            "demo",
            "--mode",
            "above",
            "--out",
            &out,
            "--noise-scale",
            "-1",
        ],
        2,
        &["--noise-scale"],
        Some(&out),
    );
    case(
        &[
            "demo",
            "--mode",
            "above",
            "--out",
            &missing,
            "--camera-frame",
            &cam,
        ],
        2,
        &["--out"],
        Some(&cam),
    );
    case(
        &[
            "demo",
            "--mode",
            "above",
            "--out",
            &out,
            "--camera-frame",
            &i.p("no/cam.json"),
        ],
        2,
        &["--camera-frame"],
        Some(&out),
    );
    case(
        &[
            "demo",
            "--mode",
            "above",
            "--out",
            &out,
            "--start",
            "0.4,0,0.1",
            "--end",
            "0.4,0,0.1",
            "--camera-frame",
            &cam,
        ],
        2,
        &["coincide"],
        Some(&cam),
    );
    assert!(!Path::new(&out).exists());

    let task = ["--start", "0.25,0,0.1", "--end", "0.55,0,0.1"];
    let generalize =
        |demo: &str, extra: &[&str], code: i32, needles: &[&str], output: Option<&str>| {
            let mut args = vec!["generalize", "--demo", demo];
            args.extend_from_slice(&task);
            args.extend_from_slice(extra);
            if !extra.contains(&"--out") {
                args.extend_from_slice(&["--out", &out]);
            }
            case(&args, code, needles, output.or(Some(&out)));
        };
    for (input, needle) in [
        ("missing.csv", "missing.csv"),
        ("folder", "folder"),
        ("empty.csv", "empty.csv"),
        ("bad.csv", "bad.csv:1"),
        ("nan_tool.csv", "nan_tool.csv:2"),
        ("j3.csv", "j3.csv:1"),
    ] {
        generalize(&i.p(input), &[], 2, &[needle], None);
    }
    let tool = tool_csv();
    generalize(
        &tool,
        &["--out", &missing],
        2,
        &["does not exist"],
        Some(&missing),
    );
    generalize(&tool, &["--via", "10,0.4,0"], 2, &["--via"], None);
    generalize(&tool, &["--via", "1.5,0.4,0,0.3"], 2, &["--via"], None);
    generalize(&tool, &["--steps", "1"], 2, &["steps"], None);
    generalize(&tool, &["--steps", "1000000000"], 2, &["steps"], None);
    generalize(&tool, &["--variant", "foo"], 2, &["variant"], None);
    generalize(
        &tool,
        &["--start-orientation", "1,1,0,0"],
        2,
        &["--start-orientation"],
        None,
    );
    generalize(
        &tool,
        &["--camera-to-base", &i.p("missing.json")],
        2,
        &["missing.json"],
        None,
    );
    generalize(
        &tool,
        &["--camera-to-base", &i.p("empty.json")],
        2,
        &["empty.json"],
        None,
    );
    generalize(
        &tool,
        &["--camera-to-base", &i.p("cam3.json")],
        2,
        &["cam3.json"],
        None,
    );
    generalize(
        &tool,
        &["--camera-to-base", &i.p("cam_scaled.json")],
        2,
        &["cam_scaled.json"],
        None,
    );

    let promp = i.p("promp.json");
    let encode = |inputs: &[&str], extra: &[&str], needles: &[&str]| {
        let mut args = vec!["encode", "--trajectories"];
        args.extend_from_slice(inputs);
        args.extend_from_slice(&["--out", &promp]);
        args.extend_from_slice(extra);
        case(&args, 2, needles, Some(&promp));
    };
    for (input, needle) in [
        ("missing.csv", "missing.csv"),
        ("folder", "folder"),
        ("empty.csv", "empty.csv"),
        // One header rule for joint trajectories: `t,x,y` is rejected at its header line.
        ("bad.csv", "bad.csv:1"),
        ("jnan.csv", "jnan.csv:2"),
    ] {
        encode(&[&i.p(input)], &[], &[needle]);
    }
    let joints = joints_csv();
    encode(&[&joints, &i.p("j3.csv")], &[], &["j3.csv", "differ"]);
    encode(&[&joints], &["--n-basis", "0"], &["--n-basis 0"]);
    encode(&[&joints], &["--n-basis", "100000"], &["--n-basis 100000"]);
    encode(
        &[&joints],
        &["--n-steps", "1000000000"],
        &["--n-steps 1000000000"],
    );
    encode(&[&joints], &["--ridge", "-1"], &["ridge"]);
    encode(
        &[&joints],
        &["--cov-regularization", "inf"],
        &["cov_regularization"],
    );
    let missing_json = i.p("no/promp.json");
    case(
        &["encode", "--trajectories", &joints, "--out", &missing_json],
        2,
        &["does not exist"],
        Some(&missing_json),
    );
}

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

#[test]
fn encode_rejects_a_tool_pose_csv_naming_the_file_line_and_expected_header() {
    let i = Inputs::new();
    let promp = i.p("promp.json");
    let tool = tool_csv();
    // The shipped tool trajectory has 8 columns like a 7-joint trajectory, but its header is
    // t,x,y,z,qw,qx,qy,qz: encode must not learn a ProMP from it.
    case(
        &["encode", "--trajectories", &tool, "--out", &promp],
        2,
        &[
            "single_obstacle_above_tool.csv:1",
            "tool-pose CSV",
            "expected a joint trajectory with header t,q1,...,qN",
        ],
        Some(&promp),
    );
    // Also when it comes after a good joint trajectory, and from inside a folder.
    let joints = joints_csv();
    case(
        &["encode", "--trajectories", &joints, &tool, "--out", &promp],
        2,
        &["single_obstacle_above_tool.csv:1", "tool-pose CSV"],
        Some(&promp),
    );
    let folder = i.p("mixed");
    std::fs::create_dir(&folder).unwrap();
    std::fs::copy(&joints, Path::new(&folder).join("a_joints.csv")).unwrap();
    std::fs::copy(&tool, Path::new(&folder).join("b_tool.csv")).unwrap();
    case(
        &["encode", "--trajectories", &folder, "--out", &promp],
        2,
        &["b_tool.csv:1", "tool-pose CSV"],
        Some(&promp),
    );
}

/// A shipped-like demonstration with one row moved to x = 1e308 (or `x` given).
fn demo_with_row_x(dir: &Path, x: &str) -> String {
    let mut text = String::from("t,x,y,z,qw,qx,qy,qz\n");
    for i in 0..12 {
        let row_x = if i == 5 {
            x.to_string()
        } else {
            format!("{}", 0.3 + 0.01 * f64::from(i))
        };
        text.push_str(&format!("{},{row_x},0,0.1,0,1,0,0\n", f64::from(i) * 0.1));
    }
    let p = dir.join(format!("demo_x{x}.csv"));
    std::fs::write(&p, text).unwrap();
    p.to_str().unwrap().to_string()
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
    let base = [
        "generalize",
        "--demo",
        &demo,
        "--start",
        "0.25,0,0.1",
        "--end",
        "0.55,0,0.1",
        "--out",
        &out_csv,
    ];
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
        &[
            "generalize",
            "--demo",
            &far,
            "--start",
            "0.25,0,0.1",
            "--end",
            "0.55,0,0.1",
            "--out",
            &out_csv,
        ],
        2,
        &["demo_x1e308.csv:7", "x = 1e308 m is beyond"],
        Some(&out_csv),
    );
    let demo = demo_with_row_x(dir.path(), "0.35");
    for (option, value, needle) in [
        ("--start", "1e308,0,0.1", "--start"),
        ("--end", "0.5,-250,0.1", "y = -250"),
    ] {
        let mut args = vec![
            "generalize",
            "--demo",
            &demo,
            "--start",
            "0.25,0,0.1",
            "--end",
            "0.55,0,0.1",
            "--out",
            &out_csv,
        ];
        let k = args.iter().position(|a| *a == option).unwrap();
        args[k + 1] = value;
        case(&args, 2, &[option, needle], Some(&out_csv));
    }
    case(
        &[
            "generalize",
            "--demo",
            &demo,
            "--start",
            "0.25,0,0.1",
            "--end",
            "0.55,0,0.1",
            "--via",
            "10,0.4,0,1000",
            "--out",
            &out_csv,
        ],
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
fn encode_refuses_sizes_beyond_the_data_and_memory_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = path(dir.path(), "p.json");
    let joints = joints_csv();
    let started = std::time::Instant::now();
    case(
        &[
            "encode",
            "--trajectories",
            &joints,
            "--n-basis",
            "1000",
            "--out",
            &out,
        ],
        2,
        &["--n-basis 1000", "1 to 60"],
        Some(&out),
    );
    case(
        &[
            "encode",
            "--trajectories",
            &joints,
            "--n-steps",
            "500",
            "--n-basis",
            "1000",
            "--out",
            &out,
        ],
        2,
        &["7 joints × 1000", "above the 2000"],
        Some(&out),
    );
    case(
        &[
            "encode",
            "--trajectories",
            &joints,
            "--n-steps",
            "1",
            "--out",
            &out,
        ],
        2,
        &["--n-steps 1"],
        Some(&out),
    );
    // Refused before any fitting: far below the minutes the fit of 7000 weights took.
    assert!(started.elapsed().as_secs() < 60, "{:?}", started.elapsed());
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
    case(
        &[
            "sample",
            "--promp",
            &i.p("promp3.json"),
            "--mean",
            "--out",
            &file,
        ],
        2,
        &["--out", "a file of that name exists"],
        None,
    );
    #[cfg(target_os = "linux")]
    case(
        &[
            "sample",
            "--promp",
            &i.p("promp3.json"),
            "--mean",
            "--out",
            "/sys/tcpromp-samples",
        ],
        2,
        &["/sys/tcpromp-samples", "cannot write"],
        Some("/sys/tcpromp-samples"),
    );
    let missing = path(i.dir.path(), "no/such/folder");
    case(
        &[
            "sample",
            "--promp",
            &i.p("promp3.json"),
            "--mean",
            "--out",
            &missing,
        ],
        2,
        &["does not exist"],
        Some(&missing),
    );
}

#[test]
fn sample_rejects_bad_requests_without_writing_anything() {
    let i = Inputs::new();
    let out = path(i.dir.path(), "samples");
    let promp3 = i.p("promp3.json");
    case(
        &["sample", "--promp", &promp3, "--out", &out],
        2,
        &["--mean", "--n"],
        Some(&out),
    );
    // promp3 has 3 joints, the built-in robot 7.
    case(
        &["sample", "--promp", &promp3, "--mean", "--out", &out],
        2,
        &["promp3.json", "3 joints", "has 7"],
        Some(&out),
    );
    case(
        &[
            "sample",
            "--promp",
            &i.p("bad.json"),
            "--mean",
            "--out",
            &out,
        ],
        2,
        &["bad.json"],
        Some(&out),
    );
    case(
        &["sample", "--promp", &promp3, "--n", "20000", "--out", &out],
        2,
        &["--n 20000"],
        Some(&out),
    );
    for (option, value) in [("--duration", "-1"), ("--max-acceleration", "0")] {
        case(
            &[
                "sample", "--promp", &promp3, "--mean", "--out", &out, option, value,
            ],
            2,
            &[option],
            Some(&out),
        );
    }
}

#[test]
fn one_spelling_of_the_moment_set_across_commands() {
    let i = Inputs::new();
    let promp = i.p("promp7.json");
    let enc = run(&["encode", "--trajectories", &joints_csv(), "--out", &promp]);
    assert!(enc.status.success(), "{enc:?}");
    // `sigma-points` is optimize's spelling; constraints takes it (and its older `sigma`).
    for spelling in ["sigma-points", "sigma"] {
        let out = run(&[
            "constraints",
            "--promp",
            &promp,
            "--scene",
            &scene(),
            "--moment-set",
            spelling,
            "--monte-carlo",
            "0",
        ]);
        assert!(out.status.success(), "{spelling}: {out:?}");
        assert!(
            String::from_utf8_lossy(&out.stdout).contains("moment set sigma-points"),
            "{out:?}"
        );
    }
    case(
        &[
            "constraints",
            "--promp",
            &promp,
            "--scene",
            &scene(),
            "--moment-set",
            "sigmas",
        ],
        2,
        &["use corners or sigma-points"],
        None,
    );
    let help = run(&["experiment", "--help"]);
    assert!(String::from_utf8_lossy(&help.stdout).contains("paper"));
}
