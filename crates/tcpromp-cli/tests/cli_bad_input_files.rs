//! Bad input to `demo`, `generalize`, `encode` and `sample`: demonstration and trajectory files, sizes, requests.
//! Every case ends with exit code 2 (1 for "no solution"), exactly one line on stderr naming
//! what and where, no panic, and no output file left behind (`bad_input/mod.rs`).

mod bad_input;

use bad_input::*;
use std::path::Path;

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
    let (folder, no_cam) = (i.p("folder"), i.p("no/cam.json"));
    cases(
        &["demo", "--mode", "above", "--out"],
        &[
            (&[&missing], &["--out", "does not exist"], Some(&missing)),
            (&[&folder], &["is a folder"], None),
            (&[&out, "--start", "0,0"], &["--start"], Some(&out)),
            (&[&out, "--start", "0,0,nan"], &["--start"], Some(&out)),
            (
                &[&out, "--noise-scale", "-1"],
                &["--noise-scale"],
                Some(&out),
            ),
            (&[&missing, "--camera-frame", &cam], &["--out"], Some(&cam)),
            (
                &[&out, "--camera-frame", &no_cam],
                &["--camera-frame"],
                Some(&out),
            ),
            (
                &[
                    &out,
                    "--start",
                    "0.4,0,0.1",
                    "--end",
                    "0.4,0,0.1",
                    "--camera-frame",
                    &cam,
                ],
                &["coincide"],
                Some(&cam),
            ),
        ],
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
    for (input, needle) in BAD_TOOL_FILES {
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
    for (extra, needle) in [
        (["--via", "10,0.4,0"], "--via"),
        (["--via", "1.5,0.4,0,0.3"], "--via"),
        (["--steps", "1"], "steps"),
        (["--steps", "1000000000"], "steps"),
        (["--variant", "foo"], "variant"),
        (["--start-orientation", "1,1,0,0"], "--start-orientation"),
    ] {
        generalize(&tool, &extra, 2, &[needle], None);
    }
    for file in ["missing.json", "empty.json", "cam3.json", "cam_scaled.json"] {
        generalize(&tool, &["--camera-to-base", &i.p(file)], 2, &[file], None);
    }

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

#[test]
fn encode_refuses_sizes_beyond_the_data_and_memory_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = path(dir.path(), "p.json");
    let joints = joints_csv();
    let started = std::time::Instant::now();
    cases(
        &["encode", "--trajectories", &joints, "--out", &out],
        &[
            (
                &["--n-basis", "1000"],
                &["--n-basis 1000", "1 to 60"],
                Some(&out),
            ),
            (
                &["--n-steps", "500", "--n-basis", "1000"],
                &["7 joints × 1000", "above the 2000"],
                Some(&out),
            ),
            (&["--n-steps", "1"], &["--n-steps 1"], Some(&out)),
        ],
    );
    // Refused before any fitting: far below the minutes the fit of 7000 weights took.
    assert!(started.elapsed().as_secs() < 60, "{:?}", started.elapsed());
}

#[test]
fn sample_rejects_bad_requests_without_writing_anything() {
    let i = Inputs::new();
    let out = path(i.dir.path(), "samples");
    let (promp3, bad) = (i.p("promp3.json"), i.p("bad.json"));
    cases(
        &["sample", "--out", &out, "--promp"],
        &[
            (&[&promp3], &["--mean", "--n"], Some(&out)),
            // promp3 has 3 joints, the built-in robot 7.
            (
                &[&promp3, "--mean"],
                &["promp3.json", "3 joints", "has 7"],
                Some(&out),
            ),
            (&[&bad, "--mean"], &["bad.json"], Some(&out)),
            (&[&promp3, "--n", "20000"], &["--n 20000"], Some(&out)),
        ],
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
