//! The ground-truth trajectory check: one trajectory that passes, and the cases that must fail
//! (through an obstacle, between two clear steps, beyond a joint limit, through a wall, missing the
//! end by 2 mm), plus bad input.

mod common;

use nalgebra::{DMatrix, Vector3};
use tcpromp::check::{CheckScene, CheckSettings, WallPoints, check_trajectory};
use tcpromp::geometry::{Cylinder, Obstacle, RobotGeometry, Sphere, Wall};
use tcpromp::robot::{Chain, xarm7_gripper};
use tcpromp::trajectory::JointTrajectory;

/// MuJoCo Menagerie's xArm7 "home" keyframe and a second configuration near it.
const Q_A: [f64; 7] = [0.0, -0.247, 0.0, 0.909, 0.0, 1.15644, 0.0];
const Q_B: [f64; 7] = [0.6, -0.1, 0.1, 1.1, -0.2, 1.2, 0.4];

fn line(q_a: &[f64; 7], q_b: &[f64; 7], n_steps: usize) -> JointTrajectory {
    let q = DMatrix::from_fn(n_steps, 7, |i, k| {
        let s = i as f64 / (n_steps - 1) as f64;
        q_a[k] + s * (q_b[k] - q_a[k])
    });
    JointTrajectory::new((0..n_steps).map(|i| 0.1 * i as f64).collect(), q).unwrap()
}

fn tool(chain: &Chain, q: &[f64]) -> Vector3<f64> {
    chain.fk(q).unwrap().tool().translation.vector
}

struct Fixture {
    chain: Chain,
    geometry: RobotGeometry,
    obstacles: Vec<Obstacle>,
    walls: Vec<Wall>,
    start: Vector3<f64>,
    end: Vector3<f64>,
}

impl Fixture {
    fn new(trajectory: &JointTrajectory) -> Self {
        let chain = xarm7_gripper();
        let geometry = RobotGeometry::xarm7(&chain).unwrap();
        let start = tool(&chain, &trajectory.step(0));
        let end = tool(&chain, &trajectory.step(trajectory.n_steps() - 1));
        Fixture {
            chain,
            geometry,
            // A bottle well away from the arm, and a wall the tool never reaches.
            obstacles: vec![Obstacle::Cylinder(
                Cylinder::new(-0.5, 0.5, 0.0, 0.2, 0.03623).unwrap(),
            )],
            walls: vec![Wall::new(Vector3::z(), 0.9).unwrap()],
            start,
            end,
        }
    }

    fn scene(&self) -> CheckScene<'_> {
        CheckScene {
            chain: &self.chain,
            geometry: &self.geometry,
            obstacles: &self.obstacles,
            walls: &self.walls,
            start: self.start,
            end: self.end,
        }
    }
}

#[test]
fn a_clear_trajectory_passes() {
    let traj = line(&Q_A, &Q_B, 30);
    let f = Fixture::new(&traj);
    let r = check_trajectory(&f.scene(), &traj, &CheckSettings::default()).unwrap();
    assert!(r.clear, "{:?}", r.violations);
    assert_eq!(r.n_samples, 29 * 10 + 1);
    assert_eq!(r.obstacle_clearances.len(), 9);
    assert!(
        r.obstacle_clearances
            .iter()
            .all(|p| p.min_clearance_m > 0.1)
    );
    assert_eq!(r.self_collision.len(), 16);
    assert!(r.self_collision.iter().all(|p| p.min_clearance_m >= 0.0));
    assert!(r.start_error_m < 1e-12 && r.end_error_m < 1e-12);
    // The clearance margin is honoured: demanding more than the smallest clearance fails.
    let smallest = r
        .obstacle_clearances
        .iter()
        .map(|p| p.min_clearance_m)
        .fold(f64::INFINITY, f64::min);
    let strict = CheckSettings {
        clearance_margin_m: smallest + 1e-3,
        ..CheckSettings::default()
    };
    assert!(!check_trajectory(&f.scene(), &traj, &strict).unwrap().clear);
}

#[test]
fn a_trajectory_through_an_obstacle_fails() {
    let traj = line(&Q_A, &Q_B, 30);
    let mut f = Fixture::new(&traj);
    let p = tool(&f.chain, &traj.step(15));
    f.obstacles
        .push(Obstacle::Sphere(Sphere::new(p, 0.02).unwrap()));
    let r = check_trajectory(&f.scene(), &traj, &CheckSettings::default()).unwrap();
    assert!(!r.clear);
    let hit = r
        .obstacle_clearances
        .iter()
        .find(|p| p.label == "xarm_gripper_base_link/obstacle1")
        .unwrap();
    assert!(hit.min_clearance_m < 0.0, "{hit:?}");
    assert!(
        r.violations
            .iter()
            .any(|v| v.contains("xarm_gripper_base_link/obstacle1"))
    );
}

#[test]
fn a_collision_between_two_clear_steps_is_found_by_the_sub_steps() {
    use tcpromp::geometry::{ArmClearance, ClearanceModel};
    // Two steps far apart: the gripper sweeps through a small sphere placed at the tool position
    // of the joint-space midpoint, which no link touches at either step.
    let traj = line(&Q_A, &Q_B, 2);
    let mut f = Fixture::new(&traj);
    let mid: Vec<f64> = (0..7).map(|k| 0.5 * (Q_A[k] + Q_B[k])).collect();
    let sphere = Obstacle::Sphere(Sphere::new(tool(&f.chain, &mid), 0.01).unwrap());
    let only_sphere = ArmClearance::new(f.geometry.clone(), vec![sphere]).unwrap();
    for q in [Q_A, Q_B] {
        let mut v = vec![0.0; only_sphere.n_pairs()];
        only_sphere.clearances(&f.chain.fk(&q).unwrap(), &mut v, None);
        assert!(
            v.iter().all(|&d| d > 0.0),
            "the steps themselves are clear: {v:?}"
        );
    }
    f.obstacles.push(sphere);
    let r = check_trajectory(&f.scene(), &traj, &CheckSettings::default()).unwrap();
    assert!(!r.clear);
    let hit = &r.obstacle_clearances[r.obstacle_clearances.len() - 1];
    assert!(hit.min_clearance_m < 0.0);
    assert_eq!(hit.at.step, 0);
    assert!((1..10).contains(&hit.at.sub_step), "{hit:?}");
}

#[test]
fn a_trajectory_beyond_a_joint_limit_fails() {
    let mut traj = line(&Q_A, &Q_B, 30);
    traj.q[(12, 5)] = 3.2; // joint6 upper limit is π
    let f = Fixture::new(&traj);
    let r = check_trajectory(&f.scene(), &traj, &CheckSettings::default()).unwrap();
    assert!(!r.clear);
    assert_eq!(r.joint_limit_violations.len(), 1);
    let v = &r.joint_limit_violations[0];
    assert_eq!(v.joint, "joint6");
    assert_eq!((v.at.step, v.at.sub_step), (12, 0));
    assert!((v.position - 3.2).abs() < 1e-12);
}

#[test]
fn a_trajectory_through_a_wall_fails() {
    let traj = line(&Q_A, &Q_B, 30);
    let mut f = Fixture::new(&traj);
    // A wall half way between the start and end tool positions, facing the end.
    let n = (f.end - f.start).normalize();
    f.walls
        .push(Wall::new(n, n.dot(&(0.5 * (f.start + f.end)))).unwrap());
    let r = check_trajectory(&f.scene(), &traj, &CheckSettings::default()).unwrap();
    assert!(!r.clear);
    assert!(
        r.wall_violations
            .iter()
            .any(|v| v.wall == 1 && v.part == "tool")
    );
    // With every capsule checked, links cross too (and still the tool).
    let all = CheckSettings {
        wall_points: WallPoints::AllCapsules,
        ..CheckSettings::default()
    };
    let r = check_trajectory(&f.scene(), &traj, &all).unwrap();
    assert!(
        r.wall_violations
            .iter()
            .any(|v| v.wall == 1 && v.part != "tool")
    );
    // The high wall (z ≤ 0.9) is never crossed by the tool.
    assert!(
        r.wall_violations
            .iter()
            .all(|v| v.wall == 1 || v.part != "tool")
    );
}

#[test]
fn missing_the_end_by_2_mm_fails() {
    let traj = line(&Q_A, &Q_B, 30);
    let mut f = Fixture::new(&traj);
    f.end += Vector3::new(0.0, 0.002, 0.0);
    let r = check_trajectory(&f.scene(), &traj, &CheckSettings::default()).unwrap();
    assert!(!r.clear);
    assert!((r.end_error_m - 0.002).abs() < 1e-12);
    assert!(r.start_error_m < 1e-12);
    assert!(r.violations.iter().any(|v| v.starts_with("end")));
}

#[test]
fn bad_input_is_an_error() {
    let traj = line(&Q_A, &Q_B, 30);
    let f = Fixture::new(&traj);
    let s = CheckSettings::default();
    let six = JointTrajectory {
        times: traj.times.clone(),
        q: traj.q.columns(0, 6).into_owned(),
    };
    assert!(check_trajectory(&f.scene(), &six, &s).is_err());
    let mut nan = traj.clone();
    nan.q[(3, 2)] = f64::NAN;
    assert!(check_trajectory(&f.scene(), &nan, &s).is_err());
    let mut back = traj.clone();
    back.times[4] = back.times[3];
    assert!(check_trajectory(&f.scene(), &back, &s).is_err());
    let one = JointTrajectory {
        times: vec![0.0],
        q: traj.q.rows(0, 1).into_owned(),
    };
    assert!(check_trajectory(&f.scene(), &one, &s).is_err());
    let few = CheckSettings { sub_steps: 5, ..s };
    assert!(check_trajectory(&f.scene(), &traj, &few).is_err());
    let negative = CheckSettings {
        clearance_margin_m: -0.01,
        ..s
    };
    assert!(check_trajectory(&f.scene(), &traj, &negative).is_err());
}

#[test]
fn reported_minima_equal_a_plain_sample_by_sample_minimum() {
    use tcpromp::geometry::{ArmClearance, ClearanceModel, SelfClearance};
    let traj = line(&Q_A, &Q_B, 12);
    let mut f = Fixture::new(&traj);
    // A short bottle under the tool's path (rim cases) and a tall one beside it.
    let p = tool(&f.chain, &traj.step(6));
    f.obstacles = vec![
        Obstacle::Cylinder(Cylinder::new(p.x, p.y, p.z - 0.3, p.z - 0.12, 0.03623).unwrap()),
        Obstacle::Cylinder(Cylinder::unbounded(p.x + 0.15, p.y - 0.1, 0.03).unwrap()),
    ];
    let r = check_trajectory(&f.scene(), &traj, &CheckSettings::default()).unwrap();
    let all: Vec<usize> = (0..f.geometry.links.len()).collect();
    let arm = ArmClearance::with_links(f.geometry.clone(), f.obstacles.clone(), all).unwrap();
    let selfc = SelfClearance::new(f.geometry.clone());
    let mut min_obs = vec![f64::INFINITY; arm.n_pairs()];
    let mut min_self = vec![f64::INFINITY; selfc.n_pairs()];
    for i in 0..traj.n_steps() {
        let subs = if i + 1 == traj.n_steps() { 1 } else { 10 };
        for j in 0..subs {
            let q: Vec<f64> = (0..7)
                .map(|k| {
                    let next = traj.q[((i + 1).min(traj.n_steps() - 1), k)];
                    traj.q[(i, k)] + j as f64 / 10.0 * (next - traj.q[(i, k)])
                })
                .collect();
            let kin = f.chain.fk(&q).unwrap();
            let mut v = vec![0.0; arm.n_pairs()];
            arm.clearances(&kin, &mut v, None);
            for (m, x) in min_obs.iter_mut().zip(&v) {
                *m = m.min(*x);
            }
            let mut v = vec![0.0; selfc.n_pairs()];
            selfc.clearances(&kin, &mut v, None);
            for (m, x) in min_self.iter_mut().zip(&v) {
                *m = m.min(*x);
            }
        }
    }
    for (p, m) in r.obstacle_clearances.iter().zip(&min_obs) {
        assert!(
            (p.min_clearance_m - m).abs() < 1e-12,
            "{}: {} vs {m}",
            p.label,
            p.min_clearance_m
        );
    }
    for (p, m) in r.self_collision.iter().zip(&min_self) {
        assert!(
            (p.min_clearance_m - m).abs() < 1e-12,
            "{}: {} vs {m}",
            p.label,
            p.min_clearance_m
        );
    }
}

mod clear_means_nothing_violated {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(common::proptest_config_seeded(24, 7))]

        /// Whatever the scene, `clear` holds exactly when every reported measure is within its
        /// bound, and each violated measure has a message.
        #[test]
        fn clear_iff_every_measure_is_within_bounds(
            dq in proptest::collection::vec(-1.5f64..1.5, 7),
            ox in 0.1f64..0.6, oy in -0.4f64..0.4, oz in 0.0f64..0.5,
            wall_offset in 0.0f64..0.6,
            end_offset in 0.0f64..0.003,
            margin in 0.0f64..0.05,
        ) {
            let mut q_b = Q_A;
            for k in 0..7 {
                q_b[k] += dq[k];
            }
            let traj = line(&Q_A, &q_b, 8);
            let mut f = Fixture::new(&traj);
            f.obstacles.push(Obstacle::Sphere(Sphere::new(Vector3::new(ox, oy, oz), 0.05).unwrap()));
            f.walls.push(Wall::new(Vector3::z(), wall_offset).unwrap());
            f.end += Vector3::new(end_offset, 0.0, 0.0);
            let s = CheckSettings { clearance_margin_m: margin, ..CheckSettings::default() };
            let r = check_trajectory(&f.scene(), &traj, &s).unwrap();
            let obstacle_bad = r.obstacle_clearances.iter().filter(|p| p.min_clearance_m.is_nan() || p.min_clearance_m < margin).count();
            let self_bad = r.self_collision.iter().filter(|p| p.min_clearance_m.is_nan() || p.min_clearance_m < 0.0).count();
            let end_bad = usize::from(r.start_error_m > 1e-3) + usize::from(r.end_error_m > 1e-3);
            let expected = obstacle_bad + self_bad + end_bad + r.joint_limit_violations.len() + r.wall_violations.len();
            prop_assert_eq!(r.violations.len(), expected, "{:?}", r.violations);
            prop_assert_eq!(r.clear, expected == 0);
            // Joint limits at every step agree with the chain's own check.
            for i in 0..traj.n_steps() {
                if f.chain.check_limits(&traj.step(i)).is_err() {
                    prop_assert!(!r.clear);
                }
            }
        }
    }
}

#[test]
fn the_paper_scene_resolves_into_a_check_scene() {
    let dir = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    let scene = tcpromp::scene::Scene::load(&dir.join("single_obstacle.toml")).unwrap();
    let chain = xarm7_gripper();
    let geometry = RobotGeometry::xarm7(&chain).unwrap();
    let cs = CheckScene::from_scene(&scene, &chain, &geometry).unwrap();
    assert_eq!(cs.obstacles.len(), 1);
    assert_eq!(cs.walls.len(), scene.walls.len());
    assert!((cs.end - scene.end.unwrap().position).norm() < 1e-15);
    let mut no_end = scene.clone();
    no_end.end = None;
    assert!(CheckScene::from_scene(&no_end, &chain, &geometry).is_err());
}
