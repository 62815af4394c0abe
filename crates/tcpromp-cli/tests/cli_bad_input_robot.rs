//! Bad input to `fk`, `ik` and `ik-path`: joints, poses, robot files, outputs.
//! Every case ends with exit code 2 (1 for "no solution"), exactly one line on stderr naming
//! what and where, no panic, and no output file left behind (`bad_input/mod.rs`).

mod bad_input;

use bad_input::*;

#[test]
fn fk_and_ik_reject_bad_joints_poses_and_robot_files() {
    let i = Inputs::new();
    let home = "0,0,0,0,0,0,0";
    let (missing, folder) = (i.p("missing.urdf"), i.p("folder"));
    let (empty, bad) = (i.p("empty.urdf"), i.p("bad.urdf"));
    cases(
        &["fk", "--q"],
        &[
            (&["0,0,0"], &["--q", "expected 7"], None),
            (&["0,0,0,0,0,0,NaN"], &["--q", "value 7"], None),
            (&["0,9,0,0,0,0,0"], &["--q", "joint2"], None),
            (&[home, "--robot", &missing], &["missing.urdf"], None),
            (&[home, "--robot", &folder], &["folder"], None),
            (&[home, "--robot", &empty], &["empty.urdf"], None),
            (&[home, "--robot", &bad], &["bad.urdf:1"], None),
            (&[home, "--bogus"], &["--bogus"], None),
        ],
    );
    let pose = "0.4,0,0.2,0,1,0,0";
    cases(
        &["ik", "--pose"],
        &[
            (&["0.4,0,0.2,1,1,0,0"], &["--pose", "unit quaternion"], None),
            (&["0.4,0,0.2,NaN,0,0,0"], &["--pose", "value 4"], None),
            (&["0.4,0,0.2"], &["--pose", "expected 7"], None),
            (
                &[pose, "--initial", "0,9,0,0,0,0,0"],
                &["--initial", "joint2"],
                None,
            ),
            (
                &[pose, "--initial", "0,0"],
                &["--initial", "expected 7"],
                None,
            ),
        ],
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
    for (input, needle) in BAD_TOOL_FILES {
        cases(
            &["ik-path", "--poses", &i.p(input)],
            &[(&["--out", &out], &[needle], Some(&out))],
        );
    }
    let (tool, missing, folder) = (tool_csv(), i.p("no/joints.csv"), i.p("folder"));
    cases(
        &["ik-path", "--poses", &tool, "--out"],
        &[
            (
                &[&out, "--initial", "0,0"],
                &["--initial", "expected 7"],
                Some(&out),
            ),
            (
                &[&out, "--initial", "0,9,0,0,0,0,0"],
                &["--initial", "joint2"],
                Some(&out),
            ),
            (&[&missing], &["--out", "does not exist"], Some(&missing)),
            (&[&folder], &["--out", "is a folder"], None),
        ],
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
