//! Inverse kinematics: round trips on random reachable poses, position-only targets, tighter
//! bands, unreachable targets, trajectories, and every bad input.

mod common;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use tcpromp::Error;
use tcpromp::robot::{
    Chain, IkOptions, IkSolver, IkStatus, IkTarget, XARM7_HOME, xarm7, xarm7_gripper,
};

/// Tolerances named in one place.
mod tol {
    /// Required position accuracy of a converged solve (issue 2: ≤ 0.1 mm).
    pub const POSITION_M: f64 = 1e-4;
    /// Required rotation accuracy of a converged solve (issue 2: ≤ 1 mrad).
    pub const ROTATION_RAD: f64 = 1e-3;
    /// Required share of random reachable poses that converge (issue 2: ≥ 99 %).
    pub const ROUND_TRIP_SHARE: f64 = 0.99;
    /// Agreement of a report's residuals with a fresh FK of its q.
    pub const RESIDUAL_RECOMPUTE: f64 = 1e-12;
}

fn random_q(chain: &Chain, rng: &mut ChaCha8Rng) -> Vec<f64> {
    chain
        .limits()
        .iter()
        .map(|&(lo, hi)| rng.random_range(lo..=hi))
        .collect()
}

/// Residuals recomputed from scratch for a report's q.
fn residuals(chain: &Chain, q: &[f64], target: &IkTarget) -> (f64, f64) {
    let tool = *chain.fk(q).unwrap().tool();
    match target {
        IkTarget::Pose(p) => (
            (p.translation.vector - tool.translation.vector).norm(),
            p.rotation.angle_to(&tool.rotation),
        ),
        IkTarget::Position(p) => ((p - tool.translation.vector).norm(), 0.0),
    }
}

fn assert_honest(
    chain: &Chain,
    solver: &IkSolver,
    report: &tcpromp::robot::IkReport,
    target: &IkTarget,
) {
    for (d, (&q, &(lo, hi))) in report.q.iter().zip(solver.bounds()).enumerate() {
        assert!(q >= lo && q <= hi, "dof {d}: {q} outside [{lo}, {hi}]");
    }
    let (dp, dr) = residuals(chain, &report.q, target);
    assert!(
        (dp - report.position_error_m).abs() < tol::RESIDUAL_RECOMPUTE,
        "{report:?}"
    );
    assert!(
        (dr - report.rotation_error_rad).abs() < 1e-9,
        "{dr} vs {report:?}"
    );
    if report.converged() {
        assert!(
            dp <= tol::POSITION_M && dr <= tol::ROTATION_RAD,
            "{report:?}"
        );
    }
}

fn round_trip(chain: &Chain, position_only: bool, restarts: usize) -> (usize, usize) {
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let options = IkOptions {
        restarts,
        seed: 7,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(chain, options).unwrap();
    let n = 1000;
    let mut converged = 0;
    let mut restarted = 0;
    let (mut worst_p, mut worst_r, mut iterations) = (0.0_f64, 0.0_f64, Vec::new());
    for i in 0..n {
        let q = random_q(chain, &mut rng);
        let pose = *chain.fk(&q).unwrap().tool();
        let target = if position_only {
            IkTarget::Position(pose.translation.vector)
        } else {
            IkTarget::Pose(pose)
        };
        let r = solver.solve(&target, &XARM7_HOME).unwrap();
        assert_honest(chain, &solver, &r, &target);
        if r.converged() {
            converged += 1;
            worst_p = worst_p.max(r.position_error_m);
            worst_r = worst_r.max(r.rotation_error_rad);
            iterations.push(r.iterations);
        } else {
            eprintln!(
                "case {i}: {:?} position {:.3e} m rotation {:.3e} rad after {} iterations, {} restarts, q_true {q:?}",
                r.status, r.position_error_m, r.rotation_error_rad, r.iterations, r.restarts
            );
        }
        if r.restarts > 0 {
            restarted += 1;
        }
    }
    eprintln!(
        "IK round trip ({}, {}, up to {restarts} restarts): {converged}/{n} converged from XARM7_HOME, \
         {restarted} used restarts",
        chain.name(),
        if position_only {
            "position only"
        } else {
            "6-D pose"
        }
    );
    iterations.sort_unstable();
    eprintln!(
        "  converged: max position error {worst_p:.2e} m, max rotation error {worst_r:.2e} rad, \
         iterations median {} max {}",
        iterations.get(iterations.len() / 2).unwrap_or(&0),
        iterations.last().unwrap_or(&0)
    );
    (converged, n)
}

/// 1000 poses FK(q) of q uniform within the hardware limits (seed 2026); initial guess the fixed
/// home configuration XARM7_HOME, up to 20 seeded random restarts.
#[test]
fn round_trip_on_1000_random_reachable_poses() {
    let chain = xarm7_gripper();
    let (without, n) = round_trip(&chain, false, 0);
    eprintln!("without restarts: {without}/{n}");
    let (ok, n) = round_trip(&chain, false, 20);
    assert!(ok as f64 >= tol::ROUND_TRIP_SHARE * n as f64, "{ok}/{n}");
    // The arm without gripper (tool = flange).
    let (ok, n) = round_trip(&xarm7(), false, 20);
    assert!(ok as f64 >= tol::ROUND_TRIP_SHARE * n as f64, "{ok}/{n}");
}

#[test]
fn position_only_round_trip() {
    let (ok, n) = round_trip(&xarm7_gripper(), true, 20);
    assert!(ok as f64 >= tol::ROUND_TRIP_SHARE * n as f64, "{ok}/{n}");
}

/// From a perturbation of the true configuration (each joint + N(0, 0.1 rad), clamped into the
/// limits) the solver must converge without restarts: the warm-start case of trajectories.
#[test]
fn round_trip_from_a_perturbed_guess_without_restarts() {
    let chain = xarm7_gripper();
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let noise = Normal::new(0.0, 0.1).unwrap();
    let mut solver = IkSolver::new(&chain, IkOptions::default()).unwrap();
    let n = 1000;
    let mut ok = 0;
    for _ in 0..n {
        let q = random_q(&chain, &mut rng);
        let target = IkTarget::Pose(*chain.fk(&q).unwrap().tool());
        let guess: Vec<f64> = q
            .iter()
            .zip(chain.limits())
            .map(|(v, &(lo, hi))| (v + noise.sample(&mut rng)).clamp(lo, hi))
            .collect();
        let r = solver.solve(&target, &guess).unwrap();
        assert_honest(&chain, &solver, &r, &target);
        ok += usize::from(r.converged());
    }
    eprintln!("perturbed guess, no restarts: {ok}/{n} converged");
    assert!(ok as f64 >= tol::ROUND_TRIP_SHARE * n as f64, "{ok}/{n}");
}

#[test]
fn tighter_band_is_respected_and_reported() {
    let chain = xarm7_gripper();
    // A pose reached at joint1 = 0.6 rad. With joint1 in [-0.2, 0.2] the redundancy still
    // reaches it (joint1 ends inside the band); with joint1 and joint3 both held in [-0.1, 0.1]
    // the base cannot turn far enough and the band stops the solve.
    let q_true = [0.6, -0.3, 0.0, 1.0, 0.0, 1.3, 0.0];
    let pose = IkTarget::Pose(*chain.fk(&q_true).unwrap().tool());
    let mut band = chain.limits().to_vec();
    band[0] = (-0.2, 0.2);
    let options = IkOptions {
        bounds: Some(band.clone()),
        restarts: 5,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&chain, options.clone()).unwrap();
    let r = solver.solve(&pose, &XARM7_HOME).unwrap();
    assert!(r.converged(), "{r:?}");
    assert!(r.q[0] >= -0.2 && r.q[0] <= 0.2, "{r:?}");
    assert_honest(&chain, &solver, &r, &pose);

    band[0] = (-0.1, 0.1);
    band[2] = (-0.1, 0.1);
    let mut tight = IkSolver::new(
        &chain,
        IkOptions {
            bounds: Some(band),
            ..options
        },
    )
    .unwrap();
    let r = tight.solve(&pose, &XARM7_HOME).unwrap();
    assert_eq!(r.status, IkStatus::BoundsActive, "{r:?}");
    assert!(r.bounds_active.contains(&0), "{r:?}");
    assert!(r.position_error_m > 1e-3, "{r:?}");
    assert_honest(&chain, &tight, &r, &pose);
    // With held_stop the same out-of-band solve ends at its plateau, in fewer iterations, with
    // the same honest verdict; the solves that reach their target are unchanged.
    tight.set_held_stop(Some(0.9)).unwrap();
    let held = tight.solve(&pose, &XARM7_HOME).unwrap();
    assert_eq!(held.status, IkStatus::BoundsActive, "{held:?}");
    assert!(held.iterations < r.iterations, "{held:?} vs {r:?}");
    assert!(held.position_error_m > 1e-3, "{held:?}");
    assert_honest(&chain, &tight, &held, &pose);
    let mut wide_held = solver.clone();
    wide_held.set_held_stop(Some(0.9)).unwrap();
    assert_eq!(
        wide_held.solve(&pose, &XARM7_HOME).unwrap(),
        solver.solve(&pose, &XARM7_HOME).unwrap()
    );
    tight.set_held_stop(None).unwrap();

    // Position only has redundancy to spare: the tight band holds and the target is reached.
    let position = IkTarget::Position(pose.translation());
    let r = tight.solve(&position, &XARM7_HOME).unwrap();
    assert!(r.converged(), "{r:?}");
    assert_honest(&chain, &tight, &r, &position);
    // An initial guess outside the band is clamped into it, not rejected.
    let mut outside = XARM7_HOME;
    outside[0] = 2.0;
    let r = tight.solve(&position, &outside).unwrap();
    assert!(r.converged() && r.q[0] <= 0.1, "{r:?}");
}

#[test]
fn band_outside_the_hardware_limits_or_reversed_is_rejected() {
    let chain = xarm7_gripper();
    let with_bounds = |band: Vec<(f64, f64)>| {
        IkSolver::new(
            &chain,
            IkOptions {
                bounds: Some(band),
                ..IkOptions::default()
            },
        )
    };
    // The hardware limits with joint `k`'s band replaced.
    let band_with = |k: usize, b: (f64, f64)| {
        let mut band = chain.limits().to_vec();
        band[k] = b;
        band
    };
    let e = with_bounds(band_with(1, (-3.0, 0.0))) // joint2's hardware limit is -2.059
        .unwrap_err()
        .to_string();
    assert!(e.contains("joint2") && e.contains("hardware limits"), "{e}");
    let e = with_bounds(band_with(3, (1.0, 0.5)))
        .unwrap_err()
        .to_string();
    assert!(e.contains("joint4") && e.contains("reversed"), "{e}");
    assert!(with_bounds(band_with(0, (f64::NAN, 0.5))).is_err());
    let e = with_bounds(vec![(0.0, 0.1); 6]).unwrap_err();
    assert!(
        matches!(
            e,
            Error::DimensionMismatch {
                expected: 7,
                found: 6,
                ..
            }
        ),
        "{e}"
    );
    for bad in [
        IkOptions {
            position_tolerance_m: 0.0,
            ..IkOptions::default()
        },
        IkOptions {
            rotation_tolerance_rad: f64::NAN,
            ..IkOptions::default()
        },
        IkOptions {
            max_iterations: 0,
            ..IkOptions::default()
        },
        IkOptions {
            held_stop: Some(1.0),
            ..IkOptions::default()
        },
        IkOptions {
            held_stop: Some(f64::NAN),
            ..IkOptions::default()
        },
    ] {
        assert!(IkSolver::new(&chain, bad.clone()).is_err(), "{bad:?}");
    }
    let mut solver = IkSolver::new(&chain, IkOptions::default()).unwrap();
    let e = solver.set_held_stop(Some(0.0)).unwrap_err().to_string();
    assert!(e.contains("held_stop"), "{e}");
    assert_eq!(solver.options().held_stop, None);
}

#[test]
fn unreachable_pose_is_not_converged_with_honest_residuals() {
    let chain = xarm7_gripper();
    let options = IkOptions {
        restarts: 3,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&chain, options).unwrap();
    // 2 m away: the xArm7 reaches about 0.7 m (+ 0.172 m gripper).
    for target in [
        IkTarget::Pose(Isometry3::translation(2.0, 0.0, 0.5)),
        IkTarget::Position(Vector3::new(0.0, 2.0, 0.5)),
    ] {
        let r = solver.solve(&target, &XARM7_HOME).unwrap();
        assert_ne!(r.status, IkStatus::Converged, "{r:?}");
        assert!(r.position_error_m > 1.0, "{r:?}");
        assert_eq!(r.restarts, 3);
        assert_honest(&chain, &solver, &r, &target);
    }
}

#[test]
fn trajectory_ik_warm_starts_and_stays_continuous() {
    let chain = xarm7_gripper();
    // 30 poses along a smooth joint path; each step solved from the previous solution.
    let a = [0.1, -0.3, 0.2, 0.9, -0.1, 1.1, 0.3];
    let b = [0.8, 0.1, -0.3, 1.4, 0.4, 0.8, -0.5];
    let qs: Vec<Vec<f64>> = (0..30)
        .map(|k| {
            let s = k as f64 / 29.0;
            a.iter().zip(&b).map(|(x, y)| x + s * (y - x)).collect()
        })
        .collect();
    let targets: Vec<IkTarget> = qs
        .iter()
        .map(|q| IkTarget::Pose(*chain.fk(q).unwrap().tool()))
        .collect();
    let mut solver = IkSolver::new(&chain, IkOptions::default()).unwrap();
    let report = solver.solve_trajectory(&targets, &a).unwrap();
    assert_eq!(report.steps.len(), 30);
    assert!(
        report.all_converged(),
        "failed steps {:?}",
        report.failed_steps()
    );
    for (step, t) in report.steps.iter().zip(&targets) {
        assert_honest(&chain, &solver, step, t);
        assert_eq!(step.restarts, 0);
    }
    // The true path moves each joint at most 0.8 / 29 ≈ 0.028 rad per step; a warm-started
    // solution follows it rather than jumping to another branch of the redundancy.
    let max_step = report.max_joint_step();
    assert!(max_step < 0.1, "largest joint step {max_step} rad");
    // The one-call form gives the same, reproducibly.
    let again = chain
        .ik_trajectory(&targets, &a, IkOptions::default())
        .unwrap();
    assert_eq!(again, report);
    // A bad target anywhere in the list is an error naming its step.
    let mut bad = targets.clone();
    bad[17] = IkTarget::Position(Vector3::new(f64::NAN, 0.0, 0.0));
    let e = solver.solve_trajectory(&bad, &a).unwrap_err().to_string();
    assert!(e.contains("step 17"), "{e}");
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let chain = xarm7();
    let mut solver = IkSolver::new(&chain, IkOptions::default()).unwrap();
    let good = IkTarget::position([0.3, 0.0, 0.3]).unwrap();
    // Wrong initial-guess length, NaN or infinite initial guess.
    assert!(matches!(
        solver.solve(&good, &[0.0; 6]),
        Err(Error::DimensionMismatch {
            expected: 7,
            found: 6,
            ..
        })
    ));
    let mut nan = XARM7_HOME;
    nan[2] = f64::NAN;
    assert!(matches!(
        solver.solve(&good, &nan),
        Err(Error::NotFinite { .. })
    ));
    nan[2] = f64::INFINITY;
    assert!(matches!(
        solver.solve(&good, &nan),
        Err(Error::NotFinite { .. })
    ));
    // NaN pose, non-unit quaternion.
    assert!(IkTarget::position([0.3, f64::NAN, 0.3]).is_err());
    assert!(IkTarget::pose_wxyz([0.3, 0.0, f64::INFINITY], [1.0, 0.0, 0.0, 0.0]).is_err());
    assert!(IkTarget::pose_wxyz([0.3, 0.0, 0.3], [f64::NAN, 0.0, 0.0, 0.0]).is_err());
    let e = IkTarget::pose_wxyz([0.3, 0.0, 0.3], [1.0, 0.1, 0.0, 0.0])
        .unwrap_err()
        .to_string();
    assert!(e.contains("norm"), "{e}");
    assert!(IkTarget::pose_wxyz([0.3, 0.0, 0.3], [0.0, 0.0, 0.0, 0.0]).is_err());
    // A target built directly from a NaN isometry is caught by the solver.
    let nan_pose = IkTarget::Pose(Isometry3::from_parts(
        Vector3::new(f64::NAN, 0.0, 0.0).into(),
        UnitQuaternion::identity(),
    ));
    assert!(matches!(
        solver.solve(&nan_pose, &XARM7_HOME),
        Err(Error::NotFinite { .. })
    ));
    let raw = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(2.0, 0.0, 0.0, 0.0));
    let unnormalised = IkTarget::Pose(Isometry3::from_parts(Vector3::zeros().into(), raw));
    assert!(matches!(
        solver.solve(&unnormalised, &XARM7_HOME),
        Err(Error::InvalidInput { .. })
    ));
    // A unit quaternion within the tolerance is accepted and normalised.
    let t = IkTarget::pose_wxyz([0.3, 0.0, 0.3], [0.0, 1.0 + 5e-7, 0.0, 0.0]).unwrap();
    assert!(solver.solve(&t, &XARM7_HOME).is_ok());
}

#[test]
fn extreme_targets_and_short_chains_do_not_panic() {
    let chain = xarm7_gripper();
    let options = IkOptions {
        restarts: 2,
        ..IkOptions::default()
    };
    for target in [
        IkTarget::position([1e300, 0.0, 0.0]).unwrap(),
        IkTarget::pose_wxyz([-1e200, 1e200, 0.0], [0.0, 0.0, 0.0, 1.0]).unwrap(),
    ] {
        let r = chain.ik(&target, &XARM7_HOME, options.clone()).unwrap();
        assert!(!r.converged(), "{r:?}");
        assert!(r.q.iter().all(|v| v.is_finite()), "{r:?}");
    }
    // A 2-dof planar arm cannot reach a general 6-D pose but can reach a position in its plane.
    let planar = Chain::from_urdf_str(
        r#"<robot name="planar"><link name="base"/><link name="a"/><link name="b"/>
        <joint name="s" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
          <limit lower="-3" upper="3" velocity="1"/></joint>
        <joint name="e" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0.5 0 0"/>
          <axis xyz="0 0 1"/><limit lower="-3" upper="3" velocity="1"/></joint>
        <link name="end"/><joint name="t" type="fixed"><parent link="b"/><child link="end"/>
          <origin xyz="0.4 0 0"/></joint></robot>"#,
        "planar",
        None,
    )
    .unwrap();
    let pose = IkTarget::pose_wxyz([0.2, 0.3, 0.1], [0.0, 1.0, 0.0, 0.0]).unwrap();
    let r = planar.ik(&pose, &[0.1, 0.1], options.clone()).unwrap();
    assert!(!r.converged() && r.position_error_m >= 0.1 - 1e-9, "{r:?}");
    let reachable = IkTarget::position([0.2, 0.3, 0.0]).unwrap();
    let r = planar.ik(&reachable, &[0.1, 0.1], options).unwrap();
    assert!(r.converged(), "{r:?}");
}

proptest::proptest! {
    #![proptest_config(common::proptest_config(32))]

    /// Round trip as a property: FK(q) solved from q + δ (|δ_i| ≤ 0.2 rad) converges, stays in the
    /// limits and reports the residuals of its own q.
    #[test]
    fn ik_inverts_fk_near_the_solution(
        u in proptest::array::uniform7(0.0f64..1.0),
        delta in proptest::array::uniform7(-0.2f64..0.2),
    ) {
        let chain = xarm7_gripper();
        let q: Vec<f64> = u
            .iter()
            .zip(chain.limits())
            .map(|(s, &(lo, hi))| lo + s * (hi - lo))
            .collect();
        let target = IkTarget::Pose(*chain.fk(&q).unwrap().tool());
        let guess: Vec<f64> = q.iter().zip(&delta).map(|(a, b)| a + b).collect();
        let options = IkOptions { restarts: 5, ..IkOptions::default() };
        let mut solver = IkSolver::new(&chain, options).unwrap();
        let r = solver.solve(&target, &guess).unwrap();
        proptest::prop_assert!(r.converged(), "{:?}", r);
        assert_honest(&chain, &solver, &r, &target);
    }
}
