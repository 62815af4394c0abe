//! RRT-Connect and STOMP on the shipped scenes and on constructed cases: success only through the
//! ground-truth check, reproducibility per seed, budgets, invalid endpoints.

use std::path::PathBuf;
use tcpromp::check::CheckSettings;
use tcpromp::scene::Scene;
use tcpromp_baselines::planner::{
    EndpointIk, JudgedPlan, MotionPlanner, PlanStatus, PlanningProblem, plan_and_check,
};
use tcpromp_baselines::rrt_connect::{RrtConnect, RrtConnectConfig};
use tcpromp_baselines::stomp::{Stomp, StompConfig};

fn scene(name: &str) -> Scene {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(format!("{name}.toml"));
    Scene::load(&path).unwrap()
}

fn problem(name: &str) -> PlanningProblem {
    PlanningProblem::from_scene(
        &scene(name),
        CheckSettings::default(),
        &EndpointIk::default(),
    )
    .unwrap()
}

fn describe(j: &JudgedPlan) -> String {
    format!(
        "{:?} {:.3} ms, {} iterations, {} checks, {}; success {}; {:?}; violations {:?}",
        j.report.status,
        1e3 * j.report.planning_time_s,
        j.report.iterations,
        j.report.validity_checks,
        j.report.message,
        j.success,
        j.metrics,
        j.check.as_ref().map(|c| c.violations.clone())
    )
}

#[test]
fn rrt_connect_solves_the_shipped_scenes_and_the_check_passes() {
    let planner = RrtConnect::default();
    for name in ["single_obstacle", "three_obstacles"] {
        let p = problem(name);
        for seed in 0..3 {
            let j = plan_and_check(&planner, &p, seed).unwrap();
            eprintln!("{name} seed {seed}: {}", describe(&j));
            assert_eq!(j.report.status, PlanStatus::Solved, "{}", describe(&j));
            assert!(j.success, "{}", describe(&j));
        }
    }
}

#[test]
fn rrt_connect_same_seed_same_path() {
    let p = problem("three_obstacles");
    let planner = RrtConnect::default();
    let a = planner.plan(&p, 11).unwrap();
    let b = planner.plan(&p, 11).unwrap();
    assert_eq!(a.status, PlanStatus::Solved);
    assert_eq!(a.trajectory, b.trajectory);
    assert_eq!(a.iterations, b.iterations);
    let _ = RrtConnectConfig::default();
}

#[test]
fn stomp_on_the_shipped_scenes() {
    for (label, config) in [
        ("default", StompConfig::default()),
        (
            "reference 20x40",
            StompConfig {
                max_iterations: 40,
                ..StompConfig::default()
            },
        ),
    ] {
        let planner = Stomp { config };
        for name in ["single_obstacle", "three_obstacles"] {
            let p = problem(name);
            for seed in 0..3 {
                let j = plan_and_check(&planner, &p, seed).unwrap();
                eprintln!("stomp {label} {name} seed {seed}: {}", describe(&j));
            }
        }
    }
}
