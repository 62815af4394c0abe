//! Table 5 quick run: every (scenario, method) row — 3 scenarios × ours, STOMP, RRT-Connect —
//! with every field of the format, finite, n as asked; measures only from checked
//! successes; the mode counts add up; the files and Figure 7b written.

use tcpromp_experiments::table5::{self, PassMode, classify_pass, trajectory_mode};
use tcpromp_experiments::{ExperimentOptions, run};

#[test]
fn quick_run_gives_every_row_with_finite_fields() {
    let dir = tempfile::tempdir().unwrap();
    let opts = ExperimentOptions {
        configurations: Some(1),
        ..ExperimentOptions::quick(dir.path(), 7)
    };
    let summary = run("table5", &opts).unwrap();
    let text = std::fs::read_to_string(dir.path().join("table5.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let rows = json.as_array().unwrap();
    assert_eq!(rows.len(), 9, "{}", summary.text);
    let keys = [
        "scenario",
        "method",
        "pose_change_mean",
        "pose_change_std",
        "path_length_m_mean",
        "path_length_m_std",
        "energy_efficiency_mean",
        "energy_efficiency_std",
        "success_rate",
        "offline_time_s_mean",
        "online_time_s_mean",
        "n",
    ];
    let trials: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("table5_trials.json")).unwrap(),
    )
    .unwrap();
    let trials = trials.as_array().unwrap();
    assert_eq!(trials.len(), 9);
    for scenario in ["hazardous", "infinitely_high", "varying"] {
        for method in ["ours", "stomp", "rrt_connect"] {
            let row = rows
                .iter()
                .find(|r| r["scenario"] == scenario && r["method"] == method)
                .unwrap_or_else(|| panic!("no row {scenario} {method}"));
            let obj = row.as_object().unwrap();
            assert_eq!(obj.len(), keys.len());
            for k in keys {
                assert!(obj.contains_key(k), "{k} missing in {row}");
            }
            assert_eq!(row["n"], 1);
            let t = trials
                .iter()
                .find(|t| t["scenario"] == scenario && t["method"] == method)
                .unwrap();
            let success = t["success"].as_bool().unwrap();
            assert!(
                (row["success_rate"].as_f64().unwrap() - f64::from(u8::from(success))).abs()
                    < 1e-12
            );
            for k in ["success_rate", "offline_time_s_mean", "online_time_s_mean"] {
                let v = row[k].as_f64().unwrap();
                assert!(v.is_finite() && v >= 0.0, "{k} {row}");
            }
            assert!(row["online_time_s_mean"].as_f64().unwrap() > 0.0);
            if method == "ours" {
                assert!(row["offline_time_s_mean"].as_f64().unwrap() > 0.0);
            } else {
                assert!(row["offline_time_s_mean"].as_f64().unwrap().abs() < 1e-12);
            }
            // Measures exist exactly for checked successes, finite, η in (0, 1].
            for k in &keys[2..8] {
                assert_eq!(row[*k].is_null(), !success, "{k} {row}");
                if success {
                    assert!(row[*k].as_f64().unwrap().is_finite(), "{k} {row}");
                }
            }
            if success {
                let eta = row["energy_efficiency_mean"].as_f64().unwrap();
                assert!(eta > 0.0 && eta <= 1.0 + 1e-12, "{row}");
                assert!(!t["mode"].is_null());
            }
        }
    }
    let modes: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.path().join("table5_modes.json")).unwrap(),
    )
    .unwrap();
    for m in modes.as_array().unwrap() {
        let total: u64 = ["above", "left", "right", "ambiguous", "not_successful"]
            .iter()
            .map(|k| m[*k].as_u64().unwrap())
            .sum();
        assert_eq!(total, 1, "{m}");
    }
    let svg = std::fs::read_to_string(dir.path().join("fig7b.svg")).unwrap();
    assert!(svg.starts_with("<svg") || svg.starts_with("<?xml"));
    assert!(svg.contains("ours"));
    assert!(dir.path().join("table5.csv").exists());
    assert_eq!(table5::QUICK_CONFIGURATIONS, 2);
}

#[test]
fn passes_are_classified_by_where_the_path_crosses_the_obstacle_plane() {
    use nalgebra::Vector3;
    use tcpromp::geometry::Cylinder;
    let c = Cylinder {
        x: 0.5,
        y: 0.0,
        z_min: 0.0,
        z_max: 0.2,
        radius: 0.04,
    };
    let path = |mid: Vector3<f64>| {
        vec![
            Vector3::new(0.3, 0.0, 0.1),
            mid,
            Vector3::new(0.7, 0.0, 0.1),
        ]
    };
    assert_eq!(
        classify_pass(&path(Vector3::new(0.5, 0.0, 0.3)), &c),
        PassMode::Above
    );
    assert_eq!(
        classify_pass(&path(Vector3::new(0.5, 0.1, 0.1)), &c),
        PassMode::Left
    );
    assert_eq!(
        classify_pass(&path(Vector3::new(0.5, -0.1, 0.1)), &c),
        PassMode::Right
    );
    // Back and forth across the plane on both sides: ambiguous.
    let zigzag = vec![
        Vector3::new(0.3, 0.0, 0.1),
        Vector3::new(0.6, 0.1, 0.1),
        Vector3::new(0.4, -0.1, 0.1),
        Vector3::new(0.7, 0.0, 0.1),
    ];
    assert_eq!(classify_pass(&zigzag, &c), PassMode::Ambiguous);
    // Never reaching the obstacle's plane: ambiguous.
    let short = vec![Vector3::new(0.3, 0.0, 0.1), Vector3::new(0.45, 0.0, 0.1)];
    assert_eq!(classify_pass(&short, &c), PassMode::Ambiguous);
    // An infinitely high obstacle is never passed above.
    let high = Cylinder {
        z_max: f64::INFINITY,
        ..c
    };
    assert_eq!(
        classify_pass(&path(Vector3::new(0.5, -0.1, 5.0)), &high),
        PassMode::Right
    );
    assert_eq!(
        trajectory_mode(&[PassMode::Left, PassMode::Left]),
        PassMode::Left
    );
    assert_eq!(
        trajectory_mode(&[PassMode::Left, PassMode::Above]),
        PassMode::Ambiguous
    );
}
