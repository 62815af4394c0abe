//! The Table 5 skeleton on the shipped scenes: every (scenario, method) row with every field of
//! the format, measures only from checked successes, files written.

use std::path::PathBuf;
use tcpromp::check::CheckSettings;
use tcpromp::scene::Scene;
use tcpromp_baselines::planner::{EndpointIk, PlanningProblem};
use tcpromp_baselines::rrt_connect::RrtConnect;
use tcpromp_baselines::stomp::Stomp;
use tcpromp_experiments::table5::{self, Method, Table5Case};

#[test]
fn rows_for_every_scenario_and_method_with_every_field() {
    let cases: Vec<Table5Case> = ["single_obstacle", "three_obstacles"]
        .iter()
        .flat_map(|name| {
            let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
                .join("../../scenes")
                .join(format!("{name}.toml"));
            let scene = Scene::load(&path).unwrap();
            let problem = PlanningProblem::from_scene(
                &scene,
                CheckSettings::default(),
                &EndpointIk::default(),
            )
            .unwrap();
            (0..2).map(move |configuration| Table5Case {
                scenario: name.to_string(),
                configuration,
                problem: problem.clone(),
            })
        })
        .collect();
    let (rrt, stomp) = (RrtConnect::default(), Stomp::default());
    let methods = [
        Method {
            planner: &rrt,
            offline_time_s: 0.0,
        },
        Method {
            planner: &stomp,
            offline_time_s: 0.0,
        },
    ];
    let trials = table5::run_trials(&cases, &methods, 3).unwrap();
    assert_eq!(trials.len(), 8);
    let rows = table5::rows(&trials, &methods);
    assert_eq!(rows.len(), 4);
    for r in &rows {
        assert_eq!(r.n, 2);
        let successes = trials
            .iter()
            .filter(|t| t.scenario == r.scenario && t.method == r.method && t.success)
            .count();
        assert!((r.success_rate - successes as f64 / 2.0).abs() < 1e-12);
        if successes > 0 {
            let eta = r.energy_efficiency_mean.unwrap();
            assert!(eta > 0.0 && eta <= 1.0, "{r:?}");
            assert!(r.path_length_m_mean.unwrap() > 0.0 && r.pose_change_mean.unwrap() > 0.0);
        }
        assert!(r.online_time_s_mean > 0.0);
    }
    let dir = tempfile::tempdir().unwrap();
    table5::write(dir.path(), &rows, &trials).unwrap();
    let text = std::fs::read_to_string(dir.path().join("table5.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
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
    for row in json.as_array().unwrap() {
        let obj = row.as_object().unwrap();
        assert_eq!(obj.len(), keys.len());
        for k in keys {
            assert!(obj.contains_key(k), "{k} missing in {row}");
        }
    }
    assert!(dir.path().join("table5_trials.json").exists());
}
