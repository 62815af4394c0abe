//! Joint gradients of every clearance (link–obstacle for each obstacle type, walls through the
//! capsule distance, self-collision) against central finite differences, over random
//! configurations inside the joint limits (proptest, fixed seed, few cases).

mod common;

use nalgebra::{UnitQuaternion, Vector3};
use proptest::prelude::*;
use tcpromp::geometry::{
    ArmClearance, ClearanceModel, Cuboid, Cylinder, Obstacle, RobotGeometry, SelfClearance, Sphere,
};
use tcpromp::robot::xarm7_gripper;

/// Finite-difference step (rad) and the allowed gradient error (m/rad).
const FD_STEP: f64 = 1e-6;
const FD_TOL: f64 = 1e-6;

fn obstacles() -> Vec<Obstacle> {
    vec![
        Obstacle::Cylinder(Cylinder::new(0.45, 0.05, 0.0, 0.25, 0.036).unwrap()),
        Obstacle::Cylinder(Cylinder::unbounded(0.2, -0.35, 0.05).unwrap()),
        Obstacle::Cylinder(Cylinder::new(0.3, 0.3, 0.3, 0.6, 0.08).unwrap()),
        Obstacle::Sphere(Sphere::new(Vector3::new(0.35, 0.0, 0.45), 0.06).unwrap()),
        Obstacle::Box(
            Cuboid::new(
                Vector3::new(0.4, -0.2, 0.1),
                Vector3::new(0.05, 0.08, 0.1),
                UnitQuaternion::from_euler_angles(0.1, 0.2, 0.7),
            )
            .unwrap(),
        ),
    ]
}

fn check(model: &dyn ClearanceModel, q: &[f64]) -> Result<(), TestCaseError> {
    let chain = xarm7_gripper();
    let n = model.n_pairs();
    let mut v = vec![0.0; n];
    let mut g = vec![0.0; n * 7];
    model.clearances(&chain.fk(q).unwrap(), &mut v, Some(&mut g));
    for k in 0..7 {
        let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
        qp[k] += FD_STEP;
        qm[k] -= FD_STEP;
        let (mut vp, mut vm) = (vec![0.0; n], vec![0.0; n]);
        model.clearances(&chain.fk(&qp).unwrap(), &mut vp, None);
        model.clearances(&chain.fk(&qm).unwrap(), &mut vm, None);
        for i in 0..n {
            let fd = (vp[i] - vm[i]) / (2.0 * FD_STEP);
            prop_assert!(
                (fd - g[i * 7 + k]).abs() < FD_TOL,
                "{} dof {k} at {q:?}: fd {fd} vs analytic {}",
                model.pair_label(i),
                g[i * 7 + k]
            );
        }
    }
    Ok(())
}

fn q_strategy() -> impl Strategy<Value = Vec<f64>> {
    xarm7_gripper()
        .limits()
        .iter()
        .map(|&(lo, hi)| (lo.max(-3.0)..hi.min(3.0)).boxed())
        .collect::<Vec<_>>()
}

proptest! {
    #![proptest_config(common::proptest_config_seeded(24, 20261212))]

    #[test]
    fn obstacle_clearance_gradients_match_central_differences(q in q_strategy()) {
        let chain = xarm7_gripper();
        let arm = ArmClearance::new(RobotGeometry::xarm7(&chain).unwrap(), obstacles()).unwrap();
        check(&arm, &q)?;
    }

    #[test]
    fn self_collision_gradients_match_central_differences(q in q_strategy()) {
        let chain = xarm7_gripper();
        check(&SelfClearance::new(RobotGeometry::xarm7(&chain).unwrap()), &q)?;
    }
}
