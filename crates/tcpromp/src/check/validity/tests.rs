//! Tests of the validity checker against the ground-truth check.

use super::*;
use crate::check::check_trajectory;
use crate::geometry::{Cuboid, Cylinder, RobotGeometry, Sphere};
use crate::robot::xarm7_gripper;
use crate::trajectory::JointTrajectory;
use nalgebra::{DMatrix, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn scene_parts() -> (Vec<Obstacle>, Vec<Wall>) {
    let obstacles = vec![
        Obstacle::Cylinder(Cylinder::new(0.4, 0.0, 0.0, 0.2, 0.036).unwrap()),
        Obstacle::Cylinder(Cylinder::unbounded(0.3, -0.3, 0.05).unwrap()),
        Obstacle::Sphere(Sphere::new(Vector3::new(0.2, 0.3, 0.4), 0.08).unwrap()),
        Obstacle::Box(
            Cuboid::new(
                Vector3::new(-0.3, 0.2, 0.2),
                Vector3::new(0.05, 0.1, 0.2),
                UnitQuaternion::from_euler_angles(0.1, 0.2, 0.3),
            )
            .unwrap(),
        ),
    ];
    let walls = vec![
        Wall::new(Vector3::new(0.0, 0.0, -1.0), -0.01).unwrap(),
        Wall::new(Vector3::new(0.0, 1.0, 0.0), 0.45).unwrap(),
    ];
    (obstacles, walls)
}

/// The ground-truth check of one configuration: a 2-step trajectory that stands still, with
/// start and end at its tool position.
fn oracle(scene: &CheckScene, settings: &CheckSettings, q: &[f64]) -> bool {
    let tool = scene.chain.fk(q).unwrap().tool().translation.vector;
    let s = CheckScene {
        start: tool,
        end: tool,
        ..*scene
    };
    let m = DMatrix::from_fn(2, q.len(), |_, k| q[k]);
    let traj = JointTrajectory::new(vec![0.0, 1.0], m).unwrap();
    check_trajectory(&s, &traj, settings).unwrap().clear
}

#[test]
fn same_verdict_as_the_ground_truth_check_on_random_configurations() {
    let chain = xarm7_gripper();
    let geometry = RobotGeometry::xarm7(&chain).unwrap();
    let (obstacles, walls) = scene_parts();
    let scene = CheckScene::without_ends(&chain, &geometry, &obstacles, &walls);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for (settings, n) in [
        (CheckSettings::default(), 600),
        (
            CheckSettings {
                clearance_margin_m: 0.02,
                wall_points: WallPoints::AllCapsules,
                ..CheckSettings::default()
            },
            300,
        ),
    ] {
        let mut checker = ValidityChecker::new(&scene, &settings).unwrap();
        let (mut n_valid, mut n_invalid) = (0, 0);
        for _ in 0..n {
            // Sample a little beyond the limits so the limit test is exercised too.
            let q: Vec<f64> = chain
                .limits()
                .iter()
                .map(|&(lo, hi)| {
                    let pad = 0.02 * (hi - lo);
                    rng.random_range(lo - pad..hi + pad)
                })
                .collect();
            let fast = checker.is_valid(&q);
            assert_eq!(fast, oracle(&scene, &settings, &q), "q = {q:?}");
            if fast {
                n_valid += 1;
            } else {
                n_invalid += 1;
            }
        }
        // Both verdicts must occur, or the comparison says little.
        assert!(
            n_valid > n / 20 && n_invalid > n / 20,
            "{n_valid} / {n_invalid}"
        );
    }
}

#[test]
fn a_motion_through_an_obstacle_is_rejected_and_a_free_one_accepted() {
    let chain = xarm7_gripper();
    let geometry = RobotGeometry::xarm7(&chain).unwrap();
    let settings = CheckSettings::default();
    let free_scene = CheckScene::without_ends(&chain, &geometry, &[], &[]);
    let a = crate::robot::XARM7_HOME.to_vec();
    let mut b = a.clone();
    b[0] += 1.0;
    // The tool point's world position halfway: put a sphere there.
    let mut mid = a.clone();
    mid[0] += 0.5;
    let p = chain.fk(&mid).unwrap().tool().translation.vector;
    let obstacles = [Obstacle::Sphere(Sphere::new(p, 0.02).unwrap())];
    let blocked = CheckScene {
        obstacles: &obstacles,
        ..free_scene
    };
    let mut free = ValidityChecker::new(&free_scene, &settings).unwrap();
    assert!(free.is_valid(&a) && free.is_valid(&b));
    assert!(free.is_motion_valid(&a, &b, 0.01));
    let mut checker = ValidityChecker::new(&blocked, &settings).unwrap();
    assert!(checker.is_valid(&a) && checker.is_valid(&b));
    let (s, v) = checker.motion_violation(&a, &b, 0.01).unwrap();
    assert!(matches!(v, Violation::Obstacle { .. }), "{v}");
    assert!((0.3..0.7).contains(&s), "{s}");
    // Midpoint first: found at the first test after the end point.
    assert_eq!(checker.n_checks(), 2 + 2);
    assert_eq!(ValidityChecker::n_intervals(&a, &b, 0.01), 100);
}

#[test]
fn base_in_an_obstacle_makes_everything_invalid() {
    let chain = xarm7_gripper();
    let geometry = RobotGeometry::xarm7(&chain).unwrap();
    let obstacles = [Obstacle::Sphere(
        Sphere::new(Vector3::new(0.0, 0.0, 0.05), 0.02).unwrap(),
    )];
    let scene = CheckScene::without_ends(&chain, &geometry, &obstacles, &[]);
    let mut c = ValidityChecker::new(&scene, &CheckSettings::default()).unwrap();
    assert!(c.static_violation().is_some());
    assert!(!c.is_valid(&crate::robot::XARM7_HOME));
}
