//! Tests of the fast step evaluation against its oracle (`reference.rs`), bit for bit.

use super::*;
use crate::robot::xarm7_gripper;

#[test]
fn corner_fk_is_identical_to_fk_of_every_corner() {
    let mu = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
    let sigma = [0.03, 0.04, 0.03, 0.05, 0.03, 0.04, 0.05];
    // The constraints do not enter the forward kinematics: any corner set of the arm will do.
    let c = arm_step(&mu, MomentSet::Corners, 0.05, true);
    let chain = c.chain.clone();
    let mut sc = Scratch {
        kins: vec![Kinematics::new(&chain); 128],
        ..Scratch::default()
    };
    c.corner_fk(&mu, &sigma, &mut sc);
    let mut q = vec![0.0; 7];
    let mut reference = Kinematics::new(&chain);
    for s in 0..128 {
        c.points.point_into(s, &mu, &sigma, &mut q);
        chain.fk_into(&q, &mut reference);
        let k = &sc.kins[s];
        for (a, b) in k.frames.iter().zip(&reference.frames) {
            assert_eq!(a.translation.vector, b.translation.vector, "corner {s}");
            assert_eq!(a.rotation.coords, b.rotation.coords, "corner {s}");
        }
        assert_eq!(k.axes, reference.axes);
        assert_eq!(k.origins, reference.origins);
    }
}

/// The bench-like step: joint ranges, waypoints and walls (on the tool and on frame 6) near
/// the current spread, and the xArm7's links against three cylinders `gap` m from the arm.
fn arm_step(mu: &[f64], set: MomentSet, gap: f64, witness: bool) -> StepConstraints {
    use super::super::kinds::JointRange;
    use crate::geometry::{ArmClearance, Cylinder, Obstacle, RobotGeometry, Wall};
    let chain = Arc::new(xarm7_gripper());
    let kin = chain.fk(mu).unwrap();
    let tool = kin.tool().translation.vector;
    let elbow = kin.frames[4].translation.vector;
    let tf = chain.tool_frame();
    let ranges = (0..7)
        .map(|k| JointRange {
            dof: k,
            lower: mu[k] - 0.1,
            upper: mu[k] + 0.08,
        })
        .collect();
    let waypoints = vec![
        Waypoint {
            frame: tf,
            target: tool + Vector3::new(0.0005, 0.0, 0.0),
            tolerance_m: 0.001,
        },
        Waypoint {
            frame: 6,
            target: kin.frames[6].translation.vector + Vector3::new(0.0, 0.01, 0.0),
            tolerance_m: 0.02,
        },
    ];
    let walls = [
        (tf, Vector3::y(), tool.y + 0.05),
        (tf, -Vector3::z(), -(tool.z - 0.1)),
        (6, Vector3::x(), kin.frames[6].translation.vector.x + 0.03),
        // The mean tool point 3 cm on the wrong side: F far below the log form's F₀.
        (tf, -Vector3::y(), -(tool.y + 0.03)),
    ]
    .into_iter()
    .map(|(frame, normal, offset)| VirtualWall {
        frame,
        wall: Wall { normal, offset },
    })
    .collect();
    let cylinders = [
        (tool.x + 0.08 + gap, tool.y),
        (elbow.x, elbow.y + 0.12 + gap),
        (tool.x - 0.1 - gap, tool.y - 0.1 - gap),
    ]
    .map(|(x, y)| Obstacle::Cylinder(Cylinder::new(x, y, 0.0, 0.6, 0.036).unwrap()))
    .to_vec();
    let geometry = RobotGeometry::xarm7(&chain).unwrap();
    let model = Arc::new(ArmClearance::new(geometry, cylinders).unwrap());
    let repellers = if witness {
        Repellers::with_witnesses(model, 0.0)
    } else {
        Repellers::new(model, 0.0)
    };
    StepConstraints::new(chain, set, ranges, waypoints, walls, Some(repellers)).unwrap()
}

fn assert_bits_equal(label: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{label}");
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(x.to_bits(), y.to_bits(), "{label}[{i}]: {x:e} vs {y:e}");
    }
}

/// Each gradient row (one constraint's 7 entries) within `PERIODIC_SUM_ROUNDING` of its
/// largest |entry|; returns how many entries were not bit-identical.
fn assert_rows_close(label: &str, a: &[f64], b: &[f64], nd: usize) -> usize {
    assert_eq!(a.len(), b.len(), "{label}");
    let mut n_differ = 0;
    for (j, (ra, rb)) in a.chunks(nd).zip(b.chunks(nd)).enumerate() {
        let scale = rb.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for (k, (x, y)) in ra.iter().zip(rb).enumerate() {
            let tol = super::super::prec::PERIODIC_SUM_ROUNDING * scale;
            assert!(
                (x - y).abs() <= tol,
                "{label}: constraint {j} dof {k}: {x:e} vs {y:e} (tolerance {tol:e})"
            );
            n_differ += usize::from(x.to_bits() != y.to_bits());
        }
    }
    n_differ
}

#[test]
fn fast_evaluation_matches_the_reference() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let base = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
    let mut n_nonzero = 0;
    let mut n_rounded = 0;
    let mut n_log_rows = 0;
    for case in 0..24 {
        let mu: Vec<f64> = base
            .iter()
            .map(|m| m + rng.random_range(-0.3..0.3))
            .collect();
        let sigma: Vec<f64> = (0..7).map(|_| rng.random_range(0.005..0.08)).collect();
        let set = if case % 3 == 2 {
            MomentSet::SigmaPoints { kappa: 1.0 }
        } else {
            MomentSet::Corners
        };
        let gap = [0.0, 0.02, 0.5][case % 3];
        let c = arm_step(&mu, set, gap, case % 4 != 3);
        let (mut fast, mut slow) = (Evaluation::default(), Evaluation::default());
        c.evaluate(&mu, &sigma, true, &mut fast);
        c.evaluate_reference(&mu, &sigma, true, &mut slow);
        let label = format!("case {case} with gradient");
        assert_bits_equal(&label, &fast.probabilities, &slow.probabilities);
        // Ranges, waypoints and walls (the rows before the repellers) bit for bit; the
        // repellers within the periodic sum's rounding.
        let n_pairs = c.repellers().map_or(0, |r| r.n_pairs());
        let point_rows = (c.n_constraints() - n_pairs) * 7;
        assert_bits_equal(
            &label,
            &fast.grad_mu[..point_rows],
            &slow.grad_mu[..point_rows],
        );
        assert_bits_equal(
            &label,
            &fast.grad_log_sigma[..point_rows],
            &slow.grad_log_sigma[..point_rows],
        );
        n_rounded += assert_rows_close(&label, &fast.grad_mu, &slow.grad_mu, 7);
        n_rounded += assert_rows_close(&label, &fast.grad_log_sigma, &slow.grad_log_sigma, 7);
        // The log form the same way: ln F bit for bit, its gradient rows as the direct ones.
        assert_bits_equal(&label, &fast.log_probabilities, &slow.log_probabilities);
        assert_bits_equal(
            &label,
            &fast.log_grad_mu[..point_rows],
            &slow.log_grad_mu[..point_rows],
        );
        assert_bits_equal(
            &label,
            &fast.log_grad_log_sigma[..point_rows],
            &slow.log_grad_log_sigma[..point_rows],
        );
        assert_rows_close(&label, &fast.log_grad_mu, &slow.log_grad_mu, 7);
        assert_rows_close(
            &label,
            &fast.log_grad_log_sigma,
            &slow.log_grad_log_sigma,
            7,
        );
        let nr = c.joint_ranges().len();
        n_log_rows += (nr..c.n_constraints())
            .filter(|&j| {
                fast.probabilities[j] < LOG_FORM_BELOW
                    && fast.log_grad_mu[j * 7..(j + 1) * 7]
                        .iter()
                        .any(|g| *g != 0.0)
            })
            .count();
        n_nonzero += fast.grad_mu.iter().filter(|g| **g != 0.0).count();
        // Values only: the fast path computes the clearances as the gradient path does (the
        // witness model, every pair's value reused where its frame's pose repeats), so its
        // probabilities are bit for bit those of the reference with gradients. The
        // reference's values-only path uses the plain model, whose capsules are moved by a
        // rotation matrix instead of the quaternion: the same values up to rounding.
        let (mut values, mut plain) = (Evaluation::default(), Evaluation::default());
        c.evaluate(&mu, &sigma, false, &mut values);
        c.evaluate_reference(&mu, &sigma, false, &mut plain);
        let label = format!("case {case} values only");
        assert_bits_equal(&label, &values.probabilities, &slow.probabilities);
        assert!(values.grad_mu.is_empty() && values.grad_log_sigma.is_empty());
        for (j, (a, b)) in values
            .probabilities
            .iter()
            .zip(&plain.probabilities)
            .enumerate()
        {
            assert!(
                (a - b).abs() <= super::super::prec::VALUES_ONLY_ROUNDING,
                "{label}[{j}]: {a:e} vs the plain model's {b:e}"
            );
        }
    }
    // The comparison covers real gradients, not only skipped (zero) ones, and the periodic
    // sums really ran (their rounding differs from the reference's somewhere).
    assert!(n_nonzero > 1000, "{n_nonzero}");
    // Cartesian rows in log form were compared, not only direct ones.
    assert!(n_log_rows >= 24, "{n_log_rows}");
    assert!(
        n_rounded > 0,
        "no periodic repeller gradient differed from the reference"
    );
}
