//! `tcpromp optimize`: both methods on small task-space problems and on a ProMP in a scene; the
//! exit code follows the sampling verification; bad outputs are refused before any work.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tcpromp"))
}

/// `tcpromp optimize --problem PROBLEM ARGS --out OUT`.
fn optimize_problem(problem: &Path, args: &[&str], out: &Path) -> Output {
    bin()
        .args(["optimize", "--problem"])
        .arg(problem)
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The shipped single-obstacle scene and a ProMP `tcpromp encode` fitted in `dir` to its
/// demonstrations: (ProMP, scene).
fn shipped_scene_promp(dir: &Path) -> (PathBuf, PathBuf) {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let (csv, scene) = (
        root.join("scenes/single_obstacle_above_joints.csv"),
        root.join("scenes/single_obstacle.toml"),
    );
    assert!(
        csv.exists() && scene.exists(),
        "the shipped scenes/ files are missing"
    );
    let promp = dir.join("p.json");
    let st = bin()
        .args(["encode", "--trajectories"])
        .arg(&csv)
        .arg("--out")
        .arg(&promp)
        .status()
        .unwrap();
    assert!(st.success());
    (promp, scene)
}

/// `tcpromp optimize ARGS --promp PROMP --scene SCENE --out OUT --report REPORT`.
fn optimize_promp(args: &[&str], promp: &Path, scene: &Path, out: &Path, report: &Path) -> Output {
    bin()
        .arg("optimize")
        .args(args)
        .arg("--promp")
        .arg(promp)
        .arg("--scene")
        .arg(scene)
        .arg("--out")
        .arg(out)
        .arg("--report")
        .arg(report)
        .output()
        .unwrap()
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
        let status =
            optimize_problem(&problem, &["--method", method, "--samples", "10000"], &out).status;
        assert!(
            status.code() == Some(0) || status.code() == Some(1),
            "{method}: {status}"
        );
        let r = read_json(&out);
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
    let out = optimize_problem(&problem, &[], Path::new("/dev/null"));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("w_mean"), "{err}");
    // Malformed JSON names the file and line.
    std::fs::write(&problem, "{\n  \"n_dims\": 2,\n  oops\n}").unwrap();
    let out = optimize_problem(&problem, &[], Path::new("/dev/null"));
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.json:3"), "{err}");
}

#[test]
fn promp_in_a_scene_is_optimised_into_a_loadable_promp_with_a_report() {
    let dir = tempfile::tempdir().unwrap();
    let (promp, scene) = shipped_scene_promp(dir.path());
    let (out, report) = (
        dir.path().join("p_opt.json"),
        dir.path().join("report.json"),
    );
    let st = optimize_promp(&[], &promp, &scene, &out, &report).status;
    assert_eq!(st.code(), Some(0));
    let optimised = tcpromp::promp::ProMp::load(&out).unwrap();
    assert_eq!(optimised.n_dofs(), 7);
    let r = read_json(&report);
    // As the paper found for this scene (§4.1), the demonstration-derived ProMP violates no
    // constraint: no feature step, nothing optimised, and the ProMP comes back with the same
    // marginals. The feature-step path is exercised in crates/tcpromp/tests/optimize_robot.rs.
    let features = r["feature_steps"].as_array().unwrap();
    assert!(features.is_empty(), "{features:?}");
    assert_eq!(r["steps"].as_array().unwrap().len(), features.len());
    assert_eq!(r["estimated_all_feasible"], true);
    assert_eq!(r["verification"]["passed"], true);
    assert_eq!(r["verification"]["n_samples"], 10_000);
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
    let status = optimize_problem(
        &problem,
        &["--samples", "10000", "--redetect-rounds", "2"],
        &out,
    )
    .status;
    assert!(
        status.code() == Some(0) || status.code() == Some(1),
        "{status}"
    );
    let r = read_json(&out);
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

/// `small_problem` without its obstacle and with the wall y ≤ `offset` instead.
fn wall_problem(offset: f64) -> serde_json::Value {
    let mut p = small_problem();
    p["repellers"] = serde_json::json!([]);
    p["walls"] = serde_json::json!([{"normal": [0.0, 1.0], "offset": offset}]);
    p
}

/// Exact P(y_t ≤ offset) at every step of the report's weight distribution (y = Ψ_t w_y).
fn exact_wall_probabilities(report: &serde_json::Value, offset: f64) -> Vec<f64> {
    let p = small_problem();
    let basis: Vec<Vec<f64>> = serde_json::from_value(p["basis"].clone()).unwrap();
    let mean: Vec<f64> = serde_json::from_value(report["w_mean"].clone()).unwrap();
    let cov: Vec<Vec<f64>> = serde_json::from_value(report["w_cov"].clone()).unwrap();
    let k_b = basis[0].len();
    basis
        .iter()
        .map(|psi| {
            let m: f64 = (0..k_b).map(|i| psi[i] * mean[k_b + i]).sum();
            let v: f64 = (0..k_b)
                .flat_map(|i| (0..k_b).map(move |j| (i, j)))
                .map(|(i, j)| psi[i] * cov[k_b + i][k_b + j] * psi[j])
                .sum();
            tcpromp::constraints::cdf::normal_cdf((offset - m) / v.sqrt())
        })
        .collect()
}

#[test]
fn the_exit_code_follows_the_sampling_verification() {
    let dir = tempfile::tempdir().unwrap();
    // Solvable: the wall cuts the prior's band by about one σ.
    let problem = dir.path().join("wall.json");
    std::fs::write(&problem, wall_problem(0.15).to_string()).unwrap();
    let out = dir.path().join("wall_out.json");
    let run = optimize_problem(&problem, &["--samples", "20000"], &out);
    let r = read_json(&out);
    assert_eq!(
        run.status.code(),
        Some(0),
        "{}\n{}",
        String::from_utf8_lossy(&run.stdout),
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(r["verification"]["passed"], true);
    assert!(
        r["verification"]["shortfalls"]
            .as_array()
            .unwrap()
            .is_empty()
    );
    assert!(r.get("estimated_all_feasible").is_some());
    // Its samples respect the bound: the exact per-step probabilities of the written
    // distribution are ≥ α up to the verdict's 3 SE (plus one more for the exact-vs-sampled gap).
    let se = (0.95f64 * 0.05 / 20_000.0).sqrt();
    for (t, p) in exact_wall_probabilities(&r, 0.15).iter().enumerate() {
        assert!(*p >= 0.95 - 4.0 * se, "step {t}: exact {p}");
    }
    // Infeasible: y ≤ −0.8 is ≈ 5σ below the prior's mean, against its 95 % range constraint.
    std::fs::write(&problem, wall_problem(-0.8).to_string()).unwrap();
    let run = optimize_problem(&problem, &["--samples", "10000"], &out);
    assert_eq!(run.status.code(), Some(1));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("verification failed"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    let r = read_json(&out);
    assert_eq!(r["verification"]["passed"], false);
    let shortfalls = r["verification"]["shortfalls"].as_array().unwrap();
    assert!(!shortfalls.is_empty());
    for f in shortfalls {
        assert!(f["step"].as_u64().is_some() && f["constraint"].as_str().is_some());
    }
    // Fewer samples than a verdict needs is bad input.
    let run = optimize_problem(&problem, &["--samples", "2000"], &out);
    assert_eq!(run.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&run.stderr).contains("--samples"));
}

#[test]
fn unwritable_outputs_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let problem = dir.path().join("p.json");
    std::fs::write(&problem, small_problem().to_string()).unwrap();
    for (out, what) in [
        (dir.path().join("missing/out.json"), "does not exist"),
        (dir.path().to_path_buf(), "is a folder"),
    ] {
        let run = optimize_problem(&problem, &[], &out);
        assert_eq!(run.status.code(), Some(2));
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(err.contains("--out") && err.contains(what), "{err}");
        // Nothing was computed: the summary line of a finished run is absent.
        assert!(
            run.stdout.is_empty(),
            "{}",
            String::from_utf8_lossy(&run.stdout)
        );
    }
    // A bad --report of --promp fails before --out is written (the ProMP file is not even
    // read: it does not exist, and the error names --report, not the ProMP).
    let out = dir.path().join("opt.json");
    let run = bin()
        .args(["optimize", "--promp"])
        .arg(dir.path().join("no_such_promp.json"))
        .args(["--scene", "no_such_scene.toml", "--out"])
        .arg(&out)
        .arg("--report")
        .arg(dir.path().join("missing/report.json"))
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("--report"), "{err}");
    assert!(!out.exists());
}

#[test]
fn cpromp_on_a_promp_runs_ref_22_on_the_robot_and_is_verified() {
    let dir = tempfile::tempdir().unwrap();
    let (promp, scene) = shipped_scene_promp(dir.path());
    let (out, report) = (dir.path().join("p_cp.json"), dir.path().join("report.json"));
    let st = optimize_promp(&["--method", "cpromp"], &promp, &scene, &out, &report).status;
    let r = read_json(&report);
    assert_eq!(r["method"], "cpromp");
    let passed = r["verification"]["passed"].as_bool().unwrap();
    assert_eq!(st.code(), Some(if passed { 0 } else { 1 }));
    assert!(r["estimated_all_feasible"].is_boolean());
    assert_eq!(tcpromp::promp::ProMp::load(&out).unwrap().n_dofs(), 7);
}
