//! Tests of the repellers' mean guard: the case it exists for (a mean configuration inside an
//! obstacle, every corner clear), its gradients against central differences, direct and in log
//! form, with the plain and the witness model.

use super::super::super::kinds::DEFAULT_ALPHA;
use super::super::super::prec;
use super::super::super::sphere_clearance::{FrameSphere, SphereClearance};
use super::super::super::task::monte_carlo;
use super::*;
use crate::geometry::Sphere;
use crate::robot::xarm7_gripper;

const MU: [f64; 7] = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];

/// A step with one repeller: a 2 cm sphere on the tool frame against a 3 cm obstacle sphere
/// centred `offset` from the tool point at μ (`offset` 0: the mean configuration's tool sphere
/// is 5 cm deep inside it).
fn tool_near_obstacle(offset: Vector3<f64>, witness: bool, guard: bool) -> StepConstraints {
    let chain = Arc::new(xarm7_gripper());
    let tool = chain.tool_frame();
    let p = chain.fk(&MU).unwrap().tool().translation.vector;
    let model = Arc::new(SphereClearance {
        parts: vec![FrameSphere {
            frame: tool,
            center_local: Vector3::zeros(),
            radius: 0.02,
        }],
        obstacles: vec![Sphere {
            center: p + offset,
            radius: 0.03,
        }],
        frame_names: chain.frame_names().to_vec(),
    });
    let mut r = if witness {
        Repellers::with_witnesses(model, 0.0)
    } else {
        Repellers::new(model, 0.0)
    };
    r.mean_guard = guard;
    StepConstraints::new(chain, MomentSet::Corners, vec![], vec![], vec![], Some(r)).unwrap()
}

fn evaluate(c: &StepConstraints, mu: &[f64], sigma: &[f64], grad: bool) -> Evaluation {
    let mut e = Evaluation::default();
    c.evaluate(mu, sigma, grad, &mut e);
    e
}

/// The clearance of the step's only pair at configuration `q`.
fn clearance_at(c: &StepConstraints, q: &[f64]) -> f64 {
    let kin = c.chain().fk(q).unwrap();
    let mut v = [0.0];
    c.repellers().unwrap().clearances(&kin, &mut v, None);
    v[0]
}

#[test]
fn a_mean_inside_an_obstacle_with_clear_corners_is_not_accepted() {
    let sigma = [0.2; 7];
    for witness in [false, true] {
        let old = tool_near_obstacle(Vector3::zeros(), witness, false);
        let new = tool_near_obstacle(Vector3::zeros(), witness, true);
        // The premise: the mean configuration is 5 cm inside, every one of the 128 corners is
        // clear, and the paper's corner estimate accepts the step.
        assert!(clearance_at(&old, &MU) < -0.049);
        let points = old.points().clone();
        let mut q = vec![0.0; 7];
        let min_corner = (0..points.n_points())
            .map(|s| {
                points.point_into(s, &MU, &sigma, &mut q);
                clearance_at(&old, &q)
            })
            .fold(f64::INFINITY, f64::min);
        assert!(min_corner > 0.0, "a corner is not clear: {min_corner}");
        let f_old = evaluate(&old, &MU, &sigma, false).probabilities[0];
        assert!(f_old >= DEFAULT_ALPHA, "corner estimate {f_old}");
        // The guard: F = min(F_S, F_μ) < 0.5 (c(μ) < 0), and the truth is far below α.
        let f_new = evaluate(&new, &MU, &sigma, false).probabilities[0];
        assert!(f_new < 0.5, "guarded estimate {f_new}");
        // The truth at this spread (0.2 rad on every joint against a 3 cm sphere): the sampled
        // share is ≈ 0.98, so here the guard rejects a step that holds — the thin-obstacle
        // case of `Repellers::mean_guard`'s doc (a rule, not a bound), pinned as such.
        let sampled = monte_carlo(&new, &MU, &sigma, 20_000, 3).unwrap()[0];
        assert!(sampled > f_new, "sampled share {sampled}");
        // Away from the obstacle (1 m) the guard changes nothing.
        let far = Vector3::new(1.0, 0.0, 0.0);
        let (a, b) = (
            evaluate(&tool_near_obstacle(far, witness, false), &MU, &sigma, false),
            evaluate(&tool_near_obstacle(far, witness, true), &MU, &sigma, false),
        );
        assert_eq!(a.probabilities[0].to_bits(), b.probabilities[0].to_bits());
    }
}

/// ∂F/∂μ, ∂F/∂log σ and their log forms against central differences of F and ln F, at steps
/// where the guard's F_μ is the estimate (three placements of the obstacle near the mean's tool
/// point; which of them reach the log form is not pinned), with the plain and the witness model.
#[test]
fn guarded_gradients_match_central_differences() {
    let sigma = [0.05, 0.04, 0.06, 0.05, 0.07, 0.05, 0.06];
    let h = prec::CONSTRAINT_FD_STEP;
    let mut n_cases = 0;
    for offset in [
        Vector3::new(0.053, 0.0, 0.0),
        Vector3::new(0.0, 0.046, 0.02),
        Vector3::new(0.0, 0.0, 0.03),
    ] {
        for witness in [false, true] {
            let c = tool_near_obstacle(offset, witness, true);
            let ev = evaluate(&c, &MU, &sigma, true);
            let f = ev.probabilities[0];
            let f_paper = evaluate(
                &tool_near_obstacle(offset, witness, false),
                &MU,
                &sigma,
                false,
            )
            .probabilities[0];
            assert!(
                f < f_paper - 0.05,
                "the guard is not the estimate: {f} vs {f_paper}"
            );
            assert!(f > 1e-12, "F = {f}: no informative gradient");
            // The fast path and the reference share the guard: the same F, gradients within
            // the periodic sum's rounding.
            let mut slow = Evaluation::default();
            c.evaluate_reference(&MU, &sigma, true, &mut slow);
            assert_eq!(f.to_bits(), slow.probabilities[0].to_bits());
            for (a, b) in ev
                .grad_mu
                .iter()
                .chain(&ev.log_grad_log_sigma)
                .zip(slow.grad_mu.iter().chain(&slow.log_grad_log_sigma))
            {
                assert!(
                    (a - b).abs() <= prec::PERIODIC_SUM_ROUNDING * (1.0 + b.abs()),
                    "{a} vs {b}"
                );
            }
            for k in 0..7 {
                let at = |dmu: f64, dls: f64| {
                    let mut m = MU.to_vec();
                    let mut s = sigma.to_vec();
                    m[k] += dmu;
                    s[k] *= dls.exp();
                    let e = evaluate(&c, &m, &s, false);
                    (e.probabilities[0], e.log_probabilities[0])
                };
                let (mp, mm) = (at(h, 0.0), at(-h, 0.0));
                let (sp, sm) = (at(0.0, h), at(0.0, -h));
                let checks = [
                    ("μ", ev.grad_mu[k], (mp.0 - mm.0) / (2.0 * h)),
                    ("log σ", ev.grad_log_sigma[k], (sp.0 - sm.0) / (2.0 * h)),
                    ("ln F, μ", ev.log_grad_mu[k], (mp.1 - mm.1) / (2.0 * h)),
                    (
                        "ln F, log σ",
                        ev.log_grad_log_sigma[k],
                        (sp.1 - sm.1) / (2.0 * h),
                    ),
                ];
                for (what, analytic, fd) in checks {
                    assert!(
                        (analytic - fd).abs()
                            <= prec::CONSTRAINT_FD_ABS + prec::CONSTRAINT_FD_REL * fd.abs(),
                        "offset {offset:?} witness {witness} ∂/∂{what}_{k}: analytic {analytic}, differences {fd} (F = {f})"
                    );
                }
            }
            // Both terms of the guard's gradient are exercised: the centre's on μ and the
            // corner variance's on log σ.
            assert!(ev.grad_mu.iter().any(|g| g.abs() > 1e-2));
            assert!(
                ev.grad_log_sigma
                    .iter()
                    .chain(&ev.log_grad_log_sigma)
                    .any(|g| g.abs() > 1e-4)
            );
            n_cases += 1;
        }
    }
    assert_eq!(n_cases, 6);
}
