//! Bad input to `fk`, `ik` and `ik-path`: joints, poses, robot files, outputs.
//! Every case ends with exit code 2 (1 for "no solution"), exactly one line on stderr naming
//! what and where, no panic, and no output file left behind (`bad_input/mod.rs`).

mod bad_input;

use bad_input::*;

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
