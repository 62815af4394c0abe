//! `tcpromp optimize --problem`: both methods on a small task-space problem, exit codes, output.

use std::process::Command;

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
}

/// A small 2-D problem: 21 steps, 5 basis functions per dimension, one obstacle beside the path.
fn small_problem() -> serde_json::Value {
    let (n_steps, n_basis) = (21usize, 5usize);
    let basis: Vec<Vec<f64>> = (0..n_steps)
        .map(|t| {
            let z = t as f64 / (n_steps - 1) as f64;
            let r: Vec<f64> = (0..n_basis)
                .map(|i| (-0.5 * ((z - i as f64 / (n_basis - 1) as f64) * 4.0).powi(2)).exp())
                .collect();
            let s: f64 = r.iter().sum();
            r.iter().map(|v| v / s).collect()
        })
        .collect();
    let mut w_mean: Vec<f64> = (0..n_basis).map(|i| -1.0 + 2.0 * i as f64 / 4.0).collect();
    w_mean.extend(std::iter::repeat_n(0.0, n_basis));
    let n_w = 2 * n_basis;
    let w_cov: Vec<Vec<f64>> = (0..n_w)
        .map(|i| (0..n_w).map(|j| if i == j { 0.05 } else { 0.0 }).collect())
        .collect();
    serde_json::json!({
        "name": "small",
        "n_dims": 2,
        "basis": basis,
        "w_mean": w_mean,
        "w_cov": w_cov,
        "repellers": [{"center": [0.0, 0.35], "radius": 0.3}],
        "violation_probability_max": 1e-3
    })
}

#[test]
fn both_methods_write_the_documented_report() {
    let dir = tempfile::tempdir().unwrap();
    let problem = dir.path().join("p.json");
    std::fs::write(&problem, small_problem().to_string()).unwrap();
    let parsed = tcpromp::optimize::task_space::TaskSpaceProblem::parse(
        &small_problem().to_string(),
        "small",
    )
    .unwrap();
    let prior = parsed
        .monte_carlo(&parsed.w_mean, &parsed.w_cov, 2000, 1)
        .unwrap()
        .violation_rate;
    assert!(prior > 0.25, "the prior must violate often: {prior}");
    for method in ["ours", "cpromp"] {
        let out = dir.path().join(format!("{method}.json"));
        let status = bin()
            .args(["optimize", "--problem"])
            .arg(&problem)
            .args(["--method", method, "--samples", "2000", "--out"])
            .arg(&out)
            .status()
            .unwrap();
        assert!(
            status.code() == Some(0) || status.code() == Some(1),
            "{method}: {status}"
        );
        let r: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        assert_eq!(r["method"], method);
        assert_eq!(r["w_mean"].as_array().unwrap().len(), 10);
        assert_eq!(r["w_cov"].as_array().unwrap().len(), 10);
        for key in ["kl", "violation_rate", "time_s"] {
            assert!(r[key].as_f64().is_some(), "{method}: {key} missing");
        }
        assert!(r["steps"].is_array());
        let rate = r["violation_rate"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&rate));
        // The prior enters the obstacle often; both methods must do much better.
        eprintln!("{method}: violation rate {rate} (prior {prior})");
        assert!(
            rate < 0.25 * prior,
            "{method}: violation rate {rate}, prior {prior}"
        );
    }
}

#[test]
fn bad_input_exits_2_with_a_message_naming_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    let problem = dir.path().join("bad.json");
    let mut p = small_problem();
    p["w_mean"] = serde_json::json!([1.0, 2.0]);
    std::fs::write(&problem, p.to_string()).unwrap();
    let out = bin()
        .args(["optimize", "--problem"])
        .arg(&problem)
        .args(["--out", "/dev/null"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("w_mean"), "{err}");
    // Malformed JSON names the file and line.
    std::fs::write(&problem, "{\n  \"n_dims\": 2,\n  oops\n}").unwrap();
    let out = bin()
        .args(["optimize", "--problem"])
        .arg(&problem)
        .args(["--out", "/dev/null"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json:3"), "{err}");
}

#[test]
fn promp_in_a_scene_is_optimised_into_a_loadable_promp_with_a_report() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let (csv, scene) = (
        root.join("scenes/single_obstacle_above_joints.csv"),
        root.join("scenes/single_obstacle.toml"),
    );
    if !csv.exists() || !scene.exists() {
        eprintln!("skipping: scenes/ not found");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let (promp, out, report) = (
        dir.path().join("p.json"),
        dir.path().join("p_opt.json"),
        dir.path().join("report.json"),
    );
    let st = bin()
        .args(["encode", "--trajectories"])
        .arg(&csv)
        .arg("--out")
        .arg(&promp)
        .status()
        .unwrap();
    assert!(st.success());
    let st = bin()
        .args(["optimize", "--promp"])
        .arg(&promp)
        .arg("--scene")
        .arg(&scene)
        .arg("--out")
        .arg(&out)
        .arg("--report")
        .arg(&report)
        .status()
        .unwrap();
    assert_eq!(st.code(), Some(0));
    let optimised = tcpromp::promp::ProMp::load(&out).unwrap();
    assert_eq!(optimised.n_dofs(), 7);
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).unwrap()).unwrap();
    // As the paper found for this scene (§4.1), the demonstration-derived ProMP violates no
    // constraint: no feature step, nothing optimised, and the ProMP comes back with the same
    // marginals. The feature-step path is exercised in crates/tcpromp/tests/optimize_robot.rs.
    let features = r["feature_steps"].as_array().unwrap();
    assert!(features.is_empty(), "{features:?}");
    assert_eq!(r["steps"].as_array().unwrap().len(), features.len());
    assert_eq!(r["all_feasible"], true);
    let initial = tcpromp::promp::ProMp::load(&promp).unwrap();
    let (m0, m1) = (initial.marginals(), optimised.marginals());
    for t in 0..m0.n_steps() {
        for k in 0..7 {
            let (a, b) = (m0.mu[t][k], m1.mu[t][k]);
            assert!((a - b).abs() < 1e-9, "step {t} joint {k}: {a} vs {b}");
        }
    }
}

#[test]
fn redetect_rounds_and_the_per_step_violation_share_reach_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let problem = dir.path().join("p.json");
    std::fs::write(&problem, small_problem().to_string()).unwrap();
    let out = dir.path().join("ours.json");
    let status = bin()
        .args(["optimize", "--problem"])
        .arg(&problem)
        .args(["--samples", "2000", "--redetect-rounds", "2", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(
        status.code() == Some(0) || status.code() == Some(1),
        "{status}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(r["details"]["redetect_rounds"], 2);
    let added = r["details"]["steps_per_pass"].as_array().unwrap();
    assert!((1..=3).contains(&added.len()), "{added:?}");
    let (step_max, union) = (
        r["step_violation_max"].as_f64().unwrap(),
        r["violation_rate"].as_f64().unwrap(),
    );
    assert!(step_max <= union + 1e-12, "{step_max} > {union}");
    assert!(r["step_violation_max_step"].as_u64().unwrap() < 21);
}
