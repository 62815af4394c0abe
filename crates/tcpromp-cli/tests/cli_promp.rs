//! `tcpromp encode` and `tcpromp constraints` from the command line.

use std::path::Path;
use std::process::Command;

fn tcpromp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
}

/// Writes `n` smooth 7-joint trajectories with different durations and sample counts.
/// `tcpromp encode --trajectories INPUT --out OUT ARGS`.
fn encode(input: &Path, out: &Path, args: &[&str]) -> std::process::Output {
    tcpromp()
        .args(["encode", "--trajectories"])
        .arg(input)
        .arg("--out")
        .arg(out)
        .args(args)
        .output()
        .unwrap()
}

fn write_demos(dir: &Path, n: usize) {
    for i in 0..n {
        let rows = 40 + 7 * i;
        let duration = 2.0 + 0.3 * i as f64;
        let mut text = String::from("t,q1,q2,q3,q4,q5,q6,q7\n");
        for r in 0..rows {
            let s = r as f64 / (rows - 1) as f64;
            let t = duration * s;
            let q: Vec<String> = (0..7)
                .map(|d| {
                    let v = 0.3 * (d as f64 + 1.0) * s
                        + 0.05 * (i as f64 - 1.0) * (3.0 * s).sin()
                        + if d == 3 { 1.0 } else { 0.0 };
                    format!("{v:.9}")
                })
                .collect();
            text.push_str(&format!("{t:.6},{}\n", q.join(",")));
        }
        std::fs::write(dir.join(format!("demo{i}.csv")), text).unwrap();
    }
}

#[test]
fn encode_reads_a_directory_and_writes_a_loadable_promp() {
    let dir = tempfile::tempdir().unwrap();
    let demos = dir.path().join("demos");
    std::fs::create_dir(&demos).unwrap();
    write_demos(&demos, 4);
    let out = dir.path().join("promp.json");
    let o = encode(&demos, &out, &["--n-basis", "20"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("encoded 4 trajectories"), "{stdout}");
    let p = tcpromp::promp::ProMp::load(&out).unwrap();
    assert_eq!(
        (p.n_dofs(), p.n_basis(), p.n_steps(), p.n_demos()),
        (7, 20, 30, 4)
    );
}

#[test]
fn encode_rejects_bad_input_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "t,q1\n0,1\n0.5,x\n").unwrap();
    let o = encode(&bad, &dir.path().join("p.json"), &[]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.csv:3") && err.contains("not a number"),
        "{err}"
    );
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let o = encode(&empty, &dir.path().join("p.json"), &[]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no .csv"));
}

/// Encodes demos and writes a scene with a sphere next to the tool's mean position at step 15
/// and a wall just beyond the mean tool height there, so that some steps must be feature steps.
fn promp_and_scene(dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let demos = dir.join("demos");
    std::fs::create_dir_all(&demos).unwrap();
    write_demos(&demos, 5);
    let promp = dir.join("promp.json");
    let o = encode(&demos, &promp, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p = tcpromp::promp::ProMp::load(&promp).unwrap();
    let m = p.marginals();
    let chain = tcpromp::robot::xarm7_gripper();
    let tool = chain.fk(&m.mu[15]).unwrap().tool().translation.vector;
    let scene = format!(
        "name = \"probe\"\nrobot = \"xarm7\"\n\n[[obstacles]]\ntype = \"sphere\"\ncenter = [{}, {}, {}]\nradius = 0.03\n\n[[walls]]\nnormal = [0.0, 0.0, 1.0]\noffset = {}\n",
        tool.x + 0.09,
        tool.y,
        tool.z,
        tool.z + 0.01
    );
    let scene_path = dir.join("scene.toml");
    std::fs::write(&scene_path, scene).unwrap();
    (promp, scene_path)
}

#[test]
fn constraints_lists_feature_steps_with_monte_carlo_beside() {
    let dir = tempfile::tempdir().unwrap();
    let (promp, scene) = promp_and_scene(dir.path());
    let o = tcpromp()
        .args(["constraints", "--promp"])
        .arg(&promp)
        .arg("--scene")
        .arg(&scene)
        .args(["--json", "--monte-carlo", "4000"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let features: Vec<u64> = v["feature_steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    assert!(features.contains(&15), "feature steps {features:?}");
    for step in v["steps"].as_array().unwrap() {
        let p = step["probabilities"].as_array().unwrap();
        let mc = step["monte_carlo"].as_array().unwrap();
        assert_eq!(p.len(), mc.len());
        assert!(!step["violated"].as_array().unwrap().is_empty());
    }
    // The table form names the violated constraints.
    let o = tcpromp()
        .args(["constraints", "--promp"])
        .arg(&promp)
        .arg("--scene")
        .arg(&scene)
        .args(["--monte-carlo", "1000"])
        .output()
        .unwrap();
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("feature steps") && text.contains("step 15"),
        "{text}"
    );
    println!("{text}");
}

#[test]
fn constraints_rejects_bad_files_and_options() {
    let dir = tempfile::tempdir().unwrap();
    let (promp, scene) = promp_and_scene(dir.path());
    let o = tcpromp()
        .args(["constraints", "--promp"])
        .arg(&scene) // a TOML file where JSON is expected
        .arg("--scene")
        .arg(&scene)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let o = tcpromp()
        .args(["constraints", "--promp"])
        .arg(&promp)
        .arg("--scene")
        .arg(&scene)
        .args(["--moment-set", "cube"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("corners or sigma"));
}
