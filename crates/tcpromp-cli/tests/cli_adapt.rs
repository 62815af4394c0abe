//! `tcpromp adapt`: files, result fields, plan reuse, exit codes 0 / 1 / 2.

use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
}

fn scenes() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes")
}

/// `tcpromp adapt --scene SCENE --out OUT --plan PLAN`.
fn adapt_with_plan(scene: &Path, out: &Path, plan: &Path) -> std::process::Output {
    bin()
        .arg("adapt")
        .arg("--scene")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .arg("--plan")
        .arg(plan)
        .output()
        .unwrap()
}

#[test]
fn single_obstacle_writes_a_checked_trajectory_and_a_reusable_plan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let run = |extra: &[&str], out: &Path| {
        bin()
            .args(["adapt", "--grid", "3", "--seed", "4", "--scene"])
            .arg(scenes().join("single_obstacle.toml"))
            .arg("--out")
            .arg(out)
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&[], &out);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{stderr}");
    assert!(stderr.contains("offline: 1 segment(s)"), "{stderr}");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("trajectory.csv") && stdout.contains("result.json"));
    let traj = std::fs::read_to_string(out.join("trajectory.csv")).unwrap();
    assert!(
        traj.starts_with("t,q1,q2,q3,q4,q5,q6,q7"),
        "{}",
        &traj[..40]
    );
    let tool = std::fs::read_to_string(out.join("tool.csv")).unwrap();
    assert!(tool.starts_with("t,x,y,z,qw,qx,qy,qz\n"));
    assert_eq!(tool.lines().count(), traj.lines().count());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    assert_eq!(r["success"], true);
    assert!(r["min_clearance_m"].as_f64().unwrap() >= 0.0);
    for k in ["offline_s", "online_s", "check_s"] {
        assert!(r["timing"][k].as_f64().is_some(), "{k}");
    }
    assert!(r["threshold_false_accepts"].as_u64().is_some());
    let seg = &r["segments"][0];
    for k in [
        "mode",
        "feature_steps",
        "threshold",
        "success_number",
        "resamples",
    ] {
        assert!(!seg[k].is_null(), "{k}");
    }
    assert!(seg["excluded_modes"].is_array());
    // The plan written and read back: online only, the same execution.
    let again = dir.path().join("again");
    let plan = out.join("plan.json");
    let o2 = run(&["--plan", plan.to_str().unwrap()], &again);
    assert_eq!(
        o2.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o2.stderr)
    );
    assert!(String::from_utf8_lossy(&o2.stderr).contains("reusing"));
    assert_eq!(
        std::fs::read_to_string(again.join("trajectory.csv")).unwrap(),
        traj
    );
    let r2: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(again.join("result.json")).unwrap()).unwrap();
    assert_eq!(r2["plan_reused"], true);
    // The plan of another scene is bad input.
    let o3 = adapt_with_plan(
        &scenes().join("infinitely_high.toml"),
        &dir.path().join("other"),
        &plan,
    );
    assert_eq!(o3.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o3.stderr).contains("made for scene"));
    // A band beyond the hardware limits (found by the loader fuzzing) is refused at load, before
    // any progress line, naming the plan file and the field.
    let mut p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&plan).unwrap()).unwrap();
    let mode = p["segments"][0]["modes"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .find(|m| m["excluded"].is_null())
        .expect("a usable mode");
    mode["bounds"][3][1][1] = serde_json::json!(100.0);
    let bad = dir.path().join("bad_plan.json");
    std::fs::write(&bad, serde_json::to_string(&p).unwrap()).unwrap();
    let o4 = run(&["--plan", bad.to_str().unwrap()], &dir.path().join("bad"));
    let stderr = String::from_utf8_lossy(&o4.stderr);
    assert_eq!(o4.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("bad_plan.json") && stderr.contains("joint limits"),
        "{stderr}"
    );
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
}

#[test]
fn a_start_inside_an_obstacle_exits_1_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(scenes().join("single_obstacle.toml"))
        .unwrap()
        .replace(
            "position = [0.25, 0.0, 0.10]",
            "position = [0.40, 0.0, 0.10]",
        );
    let scene = dir.path().join("inside.toml");
    std::fs::write(&scene, text).unwrap();
    let out = dir.path().join("out");
    let o = bin()
        .arg("adapt")
        .arg("--scene")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("inside obstacle 0"), "{stderr}");
    assert!(!out.join("trajectory.csv").exists());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("result.json")).unwrap()).unwrap();
    assert_eq!(r["success"], false);
    assert!(r["reason"].as_str().unwrap().contains("inside"));
}

#[test]
fn a_malformed_plan_exits_2_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.json");
    for text in [
        "{\"format\": \"tcpromp-adapt-plan\", \"version\": 1",
        "{\"format\": \"tcpromp-adapt-plan\", \"version\": 99}",
        "[1, 2, 3]",
    ] {
        std::fs::write(&plan, text).unwrap();
        let o = adapt_with_plan(
            &scenes().join("single_obstacle.toml"),
            &dir.path().join("out"),
            &plan,
        );
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{text}: {stderr}");
        assert!(stderr.contains("plan.json"), "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    }
}

#[test]
fn the_readme_tour_generalize_ik_path_check_example_is_clear() {
    // The README's tour, as written there (paths relative to the repository root).
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let dir = tempfile::tempdir().unwrap();
    let (tool, joints) = (dir.path().join("tool.csv"), dir.path().join("joints.csv"));
    let ok = |args: &[&std::ffi::OsStr]| {
        let o = bin().current_dir(&root).args(args).output().unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
    };
    let s = |v: &str| std::ffi::OsString::from(v);
    ok(&[
        &s("generalize"),
        &s("--demo"),
        &s("data/demos/right.csv"),
        &s("--start"),
        &s("0.25,0,0.10"),
        &s("--end"),
        &s("0.55,0,0.10"),
        &s("--via"),
        &s("15,0.40,-0.16,0.10"),
        &s("--variant"),
        &s("exact"),
        &s("--out"),
        tool.as_os_str(),
    ]);
    ok(&[
        &s("ik-path"),
        &s("--poses"),
        tool.as_os_str(),
        &s("--out"),
        joints.as_os_str(),
    ]);
    ok(&[
        &s("check"),
        &s("--scene"),
        &s("scenes/single_obstacle.toml"),
        &s("--trajectory"),
        joints.as_os_str(),
    ]);
}
