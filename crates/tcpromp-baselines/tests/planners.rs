//! RRT-Connect and STOMP on the shipped scenes and on constructed cases: success only through the
//! ground-truth check, reproducibility per seed, budgets, invalid endpoints.

use nalgebra::{UnitQuaternion, Vector3};
use std::path::PathBuf;
use tcpromp::check::CheckSettings;
use tcpromp::geometry::{Cuboid, Obstacle, Sphere};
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

/// The problem with a small sphere added around the tool position of `q`.
fn with_sphere_at(p: &PlanningProblem, q: &[f64]) -> PlanningProblem {
    let tool = p.chain.fk(q).unwrap().tool().translation.vector;
    let mut obstacles = p.obstacles.clone();
    obstacles.push(Obstacle::Sphere(Sphere::new(tool, 0.02).unwrap()));
    PlanningProblem::new(
        "with a sphere",
        p.chain.clone(),
        p.geometry.clone(),
        obstacles,
        p.walls.clone(),
        p.settings,
        p.q_start.clone(),
        p.q_goal.clone(),
    )
    .unwrap()
}

/// Valid start and goal on either side of a fence the tool point cannot pass: the fence covers
/// the walls' whole band (|y| < 0.3 m, 0.01 < z < 0.575 m in the world) at x = 0.39 m, and the
/// walls bound the tool point, so no path exists although the arm reaches over the fence.
fn fenced() -> PlanningProblem {
    let mut s = scene("single_obstacle");
    s.obstacles = vec![Obstacle::Box(
        Cuboid::new(
            Vector3::new(0.39, 0.0, 0.295),
            Vector3::new(0.015, 0.35, 0.295),
            UnitQuaternion::identity(),
        )
        .unwrap(),
    )];
    let mut start = s.start.unwrap();
    let mut end = s.end.unwrap();
    start.position = Vector3::new(0.27, 0.0, 0.40);
    end.position = Vector3::new(0.51, 0.0, 0.40);
    s.start = Some(start);
    s.end = Some(end);
    PlanningProblem::from_scene(&s, CheckSettings::default(), &EndpointIk::default()).unwrap()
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

fn planners() -> Vec<Box<dyn MotionPlanner>> {
    vec![Box::new(RrtConnect::default()), Box::new(Stomp::default())]
}

#[test]
fn both_planners_solve_the_shipped_scenes_and_the_check_passes() {
    let classic = RrtConnect {
        config: RrtConnectConfig {
            try_direct_first: false,
            ..RrtConnectConfig::default()
        },
    };
    let mut all = planners();
    all.push(Box::new(classic));
    for name in ["single_obstacle", "three_obstacles"] {
        let p = problem(name);
        for planner in &all {
            for seed in 0..3 {
                let j = plan_and_check(planner.as_ref(), &p, seed).unwrap();
                let what = format!("{} {name} seed {seed}: {}", planner.name(), describe(&j));
                assert_eq!(j.report.status, PlanStatus::Solved, "{what}");
                assert!(j.success, "{what}");
                let check = j.check.as_ref().unwrap();
                assert!(check.clear && check.n_samples > 10, "{what}");
                let m = j.metrics.unwrap();
                assert!(
                    m.path_length_m >= m.straight_line_m && m.energy_efficiency <= 1.0,
                    "{what}"
                );
            }
        }
    }
}

#[test]
fn the_same_seed_gives_the_same_path() {
    let p = problem("single_obstacle");
    for planner in planners() {
        let a = planner.plan(&p, 11).unwrap();
        let b = planner.plan(&p, 11).unwrap();
        assert_eq!(a.status, PlanStatus::Solved, "{}", planner.name());
        assert!(a.trajectory.is_some());
        assert_eq!(a.trajectory, b.trajectory, "{}", planner.name());
        assert_eq!(a.iterations, b.iterations, "{}", planner.name());
        // A different seed takes a different path (the searches are random).
        let c = planner.plan(&p, 12).unwrap();
        assert_ne!(a.trajectory, c.trajectory, "{}", planner.name());
    }
}

#[test]
fn a_goal_inside_an_obstacle_is_reported_within_the_budget() {
    let base = problem("single_obstacle");
    let p = with_sphere_at(&base, &base.q_goal);
    for planner in planners() {
        let j = plan_and_check(planner.as_ref(), &p, 0).unwrap();
        assert_eq!(j.report.status, PlanStatus::GoalInvalid, "{}", describe(&j));
        assert!(
            j.report.message.starts_with("goal:"),
            "{}",
            j.report.message
        );
        assert!(!j.success && j.report.trajectory.is_none());
        assert!(j.report.planning_time_s < 0.5, "{}", describe(&j));
    }
}

#[test]
fn a_start_in_collision_is_reported_as_such() {
    let base = problem("three_obstacles");
    let p = with_sphere_at(&base, &base.q_start);
    for planner in planners() {
        let j = plan_and_check(planner.as_ref(), &p, 0).unwrap();
        assert_eq!(
            j.report.status,
            PlanStatus::StartInvalid,
            "{}",
            describe(&j)
        );
        assert!(
            j.report.message.contains("obstacle"),
            "{}",
            j.report.message
        );
        assert!(!j.success);
    }
}

#[test]
fn an_unreachable_goal_with_valid_endpoints_ends_inside_the_budget() {
    let p = fenced();
    let mut checker = p.validity_checker().unwrap();
    assert!(
        checker.is_valid(&p.q_start),
        "{:?}",
        checker.first_violation(&p.q_start)
    );
    assert!(
        checker.is_valid(&p.q_goal),
        "{:?}",
        checker.first_violation(&p.q_goal)
    );
    let budget_s = 0.3;
    // Only the time budget can end this search (an iteration budget that a fast, idle machine
    // exhausts within 0.3 s would make the status depend on the machine's speed).
    let rrt = RrtConnect {
        config: RrtConnectConfig {
            time_budget_s: budget_s,
            max_iterations: usize::MAX,
            ..RrtConnectConfig::default()
        },
    };
    let j = plan_and_check(&rrt, &p, 0).unwrap();
    assert_eq!(j.report.status, PlanStatus::Timeout, "{}", describe(&j));
    assert!(
        j.report.planning_time_s < budget_s + 0.1,
        "{}",
        describe(&j)
    );
    assert!(!j.success);
    let few = RrtConnect {
        config: RrtConnectConfig {
            max_iterations: 50,
            ..RrtConnectConfig::default()
        },
    };
    let j = plan_and_check(&few, &p, 0).unwrap();
    assert_eq!(j.report.status, PlanStatus::Failed, "{}", describe(&j));
    assert_eq!(j.report.iterations, 50);
    let stomp = Stomp {
        config: StompConfig {
            max_iterations: 30,
            ..StompConfig::default()
        },
    };
    let j = plan_and_check(&stomp, &p, 0).unwrap();
    assert_eq!(j.report.status, PlanStatus::Failed, "{}", describe(&j));
    assert_eq!(j.report.iterations, 30);
    // STOMP hands its last trajectory to the check, which rejects it.
    assert!(j.check.is_some() && !j.success, "{}", describe(&j));
    let stomp = Stomp {
        config: StompConfig {
            time_budget_s: 0.05,
            max_iterations: 1_000_000,
            ..StompConfig::default()
        },
    };
    let j = plan_and_check(&stomp, &p, 0).unwrap();
    assert_eq!(j.report.status, PlanStatus::Timeout, "{}", describe(&j));
    assert!(j.report.planning_time_s < 0.05 + 0.1, "{}", describe(&j));
}

#[test]
fn start_equal_to_goal_is_solved_standing_still() {
    let base = problem("single_obstacle");
    let p = PlanningProblem::new(
        "still",
        base.chain.clone(),
        base.geometry.clone(),
        base.obstacles.clone(),
        base.walls.clone(),
        base.settings,
        base.q_start.clone(),
        base.q_start.clone(),
    )
    .unwrap();
    for planner in planners() {
        let j = plan_and_check(planner.as_ref(), &p, 0).unwrap();
        assert_eq!(j.report.status, PlanStatus::Solved, "{}", describe(&j));
        assert!(j.success, "{}", describe(&j));
        let t = j.report.trajectory.unwrap();
        assert!((0..t.n_steps()).all(|i| t.step(i) == p.q_start));
    }
}
