//! `tcpromp scene` and `tcpromp check` from the outside: output formats and exit codes.

use std::path::PathBuf;
use std::process::Command;

fn tcpromp(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_tcpromp"))
        .args(args)
        .output()
        .expect("runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

fn scene(name: &str) -> String {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(name)
        .display()
        .to_string()
}

/// `tcpromp check` of the joint trajectory `traj` in the shipped single-obstacle scene.
fn check(traj: &std::path::Path, extra: &[&str]) -> (i32, String, String) {
    let scene = scene("single_obstacle.toml");
    let args = [
        "check",
        "--scene",
        &scene,
        "--trajectory",
        traj.to_str().unwrap(),
    ];
    tcpromp(&[&args[..], extra].concat())
}

#[test]
fn scene_json_gives_the_bottle_in_the_base_frame() {
    let (code, out, err) = tcpromp(&["scene", "--json", &scene("single_obstacle.toml")]);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let o = &v["obstacles"][0];
    assert_eq!(o["type"], "cylinder");
    assert!(
        (o["radius"].as_f64().unwrap() - 0.03623).abs() < 1e-12,
        "{o}"
    );
    assert!((o["x"].as_f64().unwrap() - 0.40).abs() < 1e-12, "{o}");
    // The table-frame band 0.1 < Y < 0.7 is -0.3 < y < 0.3 in the base frame.
    let walls = v["walls"].as_array().unwrap();
    assert_eq!(walls.len(), 4);
    assert!(walls.iter().any(|w| w["normal"][1].as_f64() == Some(-1.0)
        && (w["offset"].as_f64().unwrap() - 0.3).abs() < 1e-12));
}

#[test]
fn bad_scene_is_exit_2_with_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad.toml");
    std::fs::write(
        &p,
        "[[obstacles]]\ntype = \"cylinder\"\nx = 0.1\ny = 0.0\nradius = nan\n",
    )
    .unwrap();
    let (code, out, err) = tcpromp(&["scene", p.to_str().unwrap()]);
    assert_eq!(code, 2, "{out}{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("radius"), "{err}");
    let (code, _, err) = tcpromp(&["scene", "/nonexistent/scene.toml"]);
    assert_eq!(code, 2);
    assert!(err.contains("/nonexistent/scene.toml"), "{err}");
}

#[test]
fn check_reports_violations_with_exit_1_and_bad_input_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let traj = dir.path().join("t.csv");
    // The home configuration is nowhere near the scene's start and end.
    std::fs::write(&traj, "t,q1,q2,q3,q4,q5,q6,q7\n0,0,-0.247,0,0.909,0,1.15644,0\n1,0.3,-0.247,0,0.909,0,1.15644,0\n")
        .unwrap();
    let (code, out, err) = check(&traj, &["--json"]);
    assert_eq!(code, 1, "{out}{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["clear"], false);
    assert!(
        v["violations"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s.as_str().unwrap().contains("start"))
    );

    for (text, needle) in [
        ("t,q1,q2\n0,0,1\n1,0,1\n", "robot has 7"),
        (
            "t,q1,q2,q3,q4,q5,q6,q7\n0,0,0,0,0,0,0,x\n1,0,0,0,0,0,0,0\n",
            "t.csv:2",
        ),
        (
            "t,q1,q2,q3,q4,q5,q6,q7\n0,0,0,0,0,0,0,0\n0,0,0,0,0,0,0,0\n",
            "increase",
        ),
    ] {
        std::fs::write(&traj, text).unwrap();
        let (code, out, err) = check(&traj, &[]);
        assert_eq!(code, 2, "{text}: {out}{err}");
        assert!(err.contains(needle), "{text}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
}

#[test]
fn shipped_example_is_reproduced_and_clear() {
    let dir = tempfile::tempdir().unwrap();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tool = dir.path().join("tool.csv");
    let joints = dir.path().join("joints.csv");
    let demo = root.join("data/demos/above.csv");
    let (code, _, err) = tcpromp(&[
        "generalize",
        "--demo",
        demo.to_str().unwrap(),
        "--start",
        "0.25,0,0.10",
        "--end",
        "0.55,0,0.10",
        "--out",
        tool.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, _, err) = tcpromp(&[
        "ik-path",
        "--poses",
        tool.to_str().unwrap(),
        "--out",
        joints.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let shipped = tcpromp::trajectory::JointTrajectory::load(
        &root.join("scenes/single_obstacle_above_joints.csv"),
        Some(7),
    )
    .unwrap();
    let made = tcpromp::trajectory::JointTrajectory::load(&joints, Some(7)).unwrap();
    assert_eq!(shipped.n_steps(), made.n_steps());
    let worst = (&shipped.q - &made.q).abs().max();
    assert!(
        worst < 1e-9,
        "shipped joints differ from a fresh run by {worst} rad"
    );
    let (code, out, err) = check(&joints, &[]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("CLEAR") && !out.contains("NOT CLEAR"), "{out}");
}

#[test]
fn ik_path_writes_nothing_when_a_step_is_unreachable() {
    let dir = tempfile::tempdir().unwrap();
    let tool = dir.path().join("tool.csv");
    let mut text = String::from("t,x,y,z,qw,qx,qy,qz\n");
    for i in 0..12 {
        // The last steps are 2 m away: out of reach.
        let x = if i < 10 { 0.3 } else { 2.0 };
        text.push_str(&format!("{},{x},0,0.2,0,1,0,0\n", i as f64 * 0.1));
    }
    std::fs::write(&tool, text).unwrap();
    let joints = dir.path().join("joints.csv");
    let (code, out, err) = tcpromp(&[
        "ik-path",
        "--poses",
        tool.to_str().unwrap(),
        "--out",
        joints.to_str().unwrap(),
        "--restarts",
        "2",
    ]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains("did not converge"), "{err}");
    assert!(!joints.exists(), "a partial trajectory was written");
}
