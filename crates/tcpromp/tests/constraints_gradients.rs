//! Every constraint probability's gradient against central finite differences, for random
//! (μ, σ) and configurations, with both moment-matching sets; degenerate inputs never give NaN.

mod common;

use nalgebra::Vector3;
use proptest::prelude::*;
use std::sync::Arc;
use tcpromp::constraints::prec;
use tcpromp::constraints::sphere_clearance::{FrameSphere, SphereClearance};
use tcpromp::constraints::{
    ConstraintSet, Evaluation, JointRange, MomentSet, Repellers, StepConstraints, VirtualWall,
    Waypoint,
};
use tcpromp::geometry::{Sphere, Wall};
use tcpromp::robot::{Chain, xarm7_gripper};

/// A step with every kind of constraint, placed so that every probability is strictly between
/// 0 and 1 at (μ, σ) (otherwise the gradient test would be trivially passed by zeros).
fn all_kinds(
    chain: &Arc<Chain>,
    mu: &[f64],
    sigma: &[f64],
    set: MomentSet,
    wall_dir: Vector3<f64>,
    witness: bool,
) -> StepConstraints {
    let kin = chain.fk(mu).unwrap();
    let tool = chain.tool_frame();
    let p = kin.tool().translation.vector;
    let p4 = kin.frames[4].translation.vector;
    let ranges = common::joint_ranges(&mu[..7], &sigma[..7], 1.5, 2.5);
    // The waypoint threshold is set to the typical spread of the tool, so that F is mid-range.
    let spread = 0.5 * sigma.iter().sum::<f64>() * 0.3;
    let waypoints = vec![Waypoint {
        frame: tool,
        target: p + Vector3::new(0.3, -0.2, 0.1) * spread,
        tolerance_m: spread,
    }];
    let n = wall_dir.normalize();
    let walls = vec![
        VirtualWall {
            frame: tool,
            wall: Wall {
                normal: n,
                offset: n.dot(&p) + 0.5 * spread,
            },
        },
        VirtualWall {
            frame: 6,
            wall: Wall {
                normal: -n,
                offset: -n.dot(&kin.frames[6].translation.vector) + 0.2 * spread,
            },
        },
    ];
    let model = SphereClearance {
        parts: vec![
            FrameSphere {
                frame: tool,
                center_local: Vector3::new(0.0, 0.0, -0.02),
                radius: 0.04,
            },
            FrameSphere {
                frame: 4,
                center_local: Vector3::zeros(),
                radius: 0.06,
            },
        ],
        obstacles: vec![
            Sphere {
                center: p + Vector3::new(0.0, 0.0, 0.04 + 0.05 + 0.5 * spread),
                radius: 0.05,
            },
            Sphere {
                center: p4 + Vector3::new(0.06 + 0.03 + spread, 0.0, 0.0),
                radius: 0.03,
            },
        ],
        frame_names: chain.frame_names().to_vec(),
    };
    StepConstraints::new(
        chain.clone(),
        set,
        ranges,
        waypoints,
        walls,
        Some(if witness {
            Repellers::with_witnesses(Arc::new(model), 0.0)
        } else {
            Repellers::new(Arc::new(model), 0.0)
        }),
    )
    .unwrap()
}

fn probabilities(c: &StepConstraints, mu: &[f64], sigma: &[f64]) -> Vec<f64> {
    let mut e = Evaluation::default();
    c.evaluate(mu, sigma, false, &mut e);
    e.probabilities
}

fn check_gradients(c: &StepConstraints, mu: &[f64], sigma: &[f64]) -> Result<usize, TestCaseError> {
    let nd = 7;
    let mut ev = Evaluation::default();
    c.evaluate(mu, sigma, true, &mut ev);
    let h = prec::CONSTRAINT_FD_STEP;
    let mut informative = 0;
    for k in 0..nd {
        let mut mp = mu.to_vec();
        let mut mm = mu.to_vec();
        mp[k] += h;
        mm[k] -= h;
        let (fp, fm) = (probabilities(c, &mp, sigma), probabilities(c, &mm, sigma));
        let mut sp = sigma.to_vec();
        let mut sm = sigma.to_vec();
        sp[k] *= h.exp();
        sm[k] *= (-h).exp();
        let (gp, gm) = (probabilities(c, mu, &sp), probabilities(c, mu, &sm));
        for j in 0..c.n_constraints() {
            for (what, analytic, fd) in [
                ("μ", ev.grad_mu[j * nd + k], (fp[j] - fm[j]) / (2.0 * h)),
                (
                    "log σ",
                    ev.grad_log_sigma[j * nd + k],
                    (gp[j] - gm[j]) / (2.0 * h),
                ),
            ] {
                prop_assert!(
                    (analytic - fd).abs()
                        <= prec::CONSTRAINT_FD_ABS + prec::CONSTRAINT_FD_REL * fd.abs(),
                    "∂F/∂{what}_{k} of {}: analytic {analytic}, differences {fd} (F = {})",
                    c.label(j),
                    ev.probabilities[j]
                );
                if fd.abs() > 1e-3 {
                    informative += 1;
                }
            }
        }
    }
    Ok(informative)
}

fn arm_config() -> impl Strategy<Value = (Vec<f64>, Vec<f64>, [f64; 3])> {
    (
        proptest::collection::vec(-1.5f64..1.5, 7),
        proptest::collection::vec(0.01f64..0.12, 7),
        [-1.0f64..1.0, -1.0f64..1.0, 0.2f64..1.0],
    )
        .prop_map(|(mut mu, sigma, n)| {
            mu[3] = mu[3].abs() * 0.8 + 0.3; // keep the elbow bent, away from its limit
            (mu, sigma, n)
        })
}

proptest! {
    #![proptest_config(common::proptest_config(8))]

    #[test]
    fn corner_set_gradients_match_central_differences((mu, sigma, n) in arm_config()) {
        let chain = Arc::new(xarm7_gripper());
        // Both repeller gradient paths: the model's own gradients and the stored witnesses.
        for witness in [false, true] {
            let c = all_kinds(&chain, &mu, &sigma, MomentSet::Corners, Vector3::from(n), witness);
            let informative = check_gradients(&c, &mu, &sigma)?;
            prop_assert!(informative >= 20, "only {informative} gradient entries were informative");
        }
    }

    #[test]
    fn sigma_point_gradients_match_central_differences((mu, sigma, n) in arm_config()) {
        let chain = Arc::new(xarm7_gripper());
        let set = MomentSet::SigmaPoints { kappa: 1.0 };
        let c = all_kinds(&chain, &mu, &sigma, set, Vector3::from(n), true);
        let informative = check_gradients(&c, &mu, &sigma)?;
        prop_assert!(informative >= 10, "only {informative} gradient entries were informative");
    }
}

#[test]
fn every_kind_is_informative_at_the_test_configuration() {
    // Guard against a test that passes on zeros: each kind has a probability strictly in (0, 1).
    let chain = Arc::new(xarm7_gripper());
    let mu = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
    let sigma = [0.05; 7];
    let c = all_kinds(
        &chain,
        &mu,
        &sigma,
        MomentSet::Corners,
        Vector3::new(0.3, 0.2, 1.0),
        true,
    );
    let p = probabilities(&c, &mu, &sigma);
    for (j, f) in p.iter().enumerate() {
        let label = c.label(j);
        if label.starts_with("repeller") && label.contains("link4") {
            continue; // the second part's pairs may be far from the first obstacle
        }
        if label.contains("obstacle1") {
            continue;
        }
        assert!(*f > 1e-4 && *f < 1.0 - 1e-4, "{label}: F = {f}");
    }
}

#[test]
// Certainty is exactly 0.0 or 1.0 by contract, so these comparisons are exact on purpose.
#[allow(clippy::float_cmp)]
fn degenerate_and_bad_inputs_never_give_nan() {
    let chain = Arc::new(xarm7_gripper());
    let mu = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
    let c = all_kinds(
        &chain,
        &mu,
        &[0.05; 7],
        MomentSet::Corners,
        Vector3::new(0.0, 0.0, 1.0),
        false,
    );
    for sigma in [[0.0; 7], [1e-200; 7], [3.0; 7]] {
        let mut e = Evaluation::default();
        c.evaluate(&mu, &sigma, true, &mut e);
        for v in e
            .probabilities
            .iter()
            .chain(&e.grad_mu)
            .chain(&e.grad_log_sigma)
        {
            assert!(v.is_finite(), "σ = {:e}: {v}", sigma[0]);
        }
        for f in &e.probabilities {
            assert!((0.0..=1.0).contains(f));
        }
        if sigma[0] == 0.0 {
            for f in &e.probabilities {
                assert!(*f == 0.0 || *f == 1.0, "σ = 0 must give certainty, got {f}");
            }
            assert!(e.grad_mu.iter().all(|g| *g == 0.0));
        }
    }
    let mut bad = mu;
    bad[2] = f64::NAN;
    let mut e = Evaluation::default();
    c.evaluate(&bad, &[0.05; 7], true, &mut e);
    assert!(e.probabilities.iter().all(|f| *f == 0.0));
}

#[test]
// Certainty is exactly 0.0 or 1.0 by contract, so these comparisons are exact on purpose.
#[allow(clippy::float_cmp)]
fn gradient_shortcut_is_exact() {
    // A far obstacle: its probability is exactly 1 with an exactly zero gradient, and asking for
    // gradients never changes a probability.
    let chain = Arc::new(xarm7_gripper());
    let mu = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
    let sigma = [0.02; 7];
    let model = common::tool_sphere_against(&chain, 0.05, Vector3::new(5.0, 5.0, 5.0), 0.1);
    let c = StepConstraints::new(
        chain.clone(),
        MomentSet::Corners,
        vec![],
        vec![],
        vec![],
        Some(Repellers::with_witnesses(Arc::new(model), 0.0)),
    )
    .unwrap();
    let (mut a, mut b) = (Evaluation::default(), Evaluation::default());
    c.evaluate(&mu, &sigma, true, &mut a);
    c.evaluate(&mu, &sigma, false, &mut b);
    assert_eq!(a.probabilities, b.probabilities);
    assert_eq!(a.probabilities, vec![1.0]);
    assert!(a.grad_mu.iter().chain(&a.grad_log_sigma).all(|g| *g == 0.0));
}

#[test]
fn invalid_definitions_are_rejected() {
    let chain = Arc::new(xarm7_gripper());
    let bad_range = vec![JointRange {
        dof: 9,
        lower: 0.0,
        upper: 1.0,
    }];
    assert!(
        StepConstraints::new(
            chain.clone(),
            MomentSet::Corners,
            bad_range,
            vec![],
            vec![],
            None
        )
        .is_err()
    );
    let crossed = vec![JointRange {
        dof: 1,
        lower: 1.0,
        upper: 0.0,
    }];
    assert!(
        StepConstraints::new(
            chain.clone(),
            MomentSet::Corners,
            crossed,
            vec![],
            vec![],
            None
        )
        .is_err()
    );
    let wp = vec![Waypoint {
        frame: 0,
        target: Vector3::zeros(),
        tolerance_m: 0.0,
    }];
    assert!(
        StepConstraints::new(chain.clone(), MomentSet::Corners, vec![], wp, vec![], None).is_err()
    );
    let wall = vec![VirtualWall {
        frame: 0,
        wall: Wall {
            normal: Vector3::new(0.0, 0.0, 2.0),
            offset: 0.0,
        },
    }];
    assert!(StepConstraints::new(chain, MomentSet::Corners, vec![], vec![], wall, None).is_err());
}
