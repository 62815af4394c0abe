//! Tests of the round loop's stopping rules (`rounds.rs`) on one-dimensional sets with a known
//! answer.

use super::*;
use crate::constraints::cdf::normal_cdf;

/// F = Φ((b − μ)/σ) (the dof below `b`), with its gradient reported exactly (`sign` = 1) or with
/// the wrong sign (`sign` = −1: no line search along the reported descent direction decreases L,
/// so an inner solve never moves θ).
struct Wall {
    b: f64,
    sign: f64,
}

impl ConstraintSet for Wall {
    fn n_dofs(&self) -> usize {
        1
    }
    fn n_constraints(&self) -> usize {
        1
    }
    fn label(&self, _j: usize) -> String {
        "wall".into()
    }
    fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
        out.reset(1, 1, with_gradient);
        let z = (self.b - mu[0]) / sigma[0];
        out.probabilities[0] = normal_cdf(z);
        if with_gradient {
            let p = normal_pdf(z);
            out.grad_mu[0] = -self.sign * p / sigma[0];
            out.grad_log_sigma[0] = -self.sign * z * p;
        }
    }
}

/// One step from N(0, 0.3²) with the robot path's budgets.
fn run(set: &Wall, stall_rounds: usize) -> StepReport {
    let opts = StepOptions {
        stall_rounds,
        line_search_evaluations: crate::optimize::ROBOT_LINE_SEARCH_EVALUATIONS,
        max_evaluations: crate::optimize::ROBOT_MAX_EVALUATIONS,
        ..StepOptions::default()
    };
    optimize_step(0, set, &[0.0], &[0.3], &[0.95], &opts)
}

#[test]
fn a_step_whose_rounds_never_move_theta_stops_after_the_stall_rounds() {
    let misleading = Wall {
        b: -1.0,
        sign: -1.0,
    };
    let without = run(&misleading, 0);
    let with = run(&misleading, 2);
    // Both end Infeasible at the prior (θ never moved) ...
    for r in [&without, &with] {
        assert_eq!(r.status, StepStatus::Infeasible, "{r:?}");
        assert_eq!((r.mu[0], r.sigma[0]), (0.0, 0.3), "{r:?}");
    }
    // ... the rule after two unmoved rounds (plus the round restarted from the prior with λ⁰
    // after the poor start estimate), without it when a multiplier passes its bound.
    assert_eq!(with.outer_iterations, 3, "{with:?}");
    assert!(
        with.evaluations < without.evaluations && with.outer_iterations < without.outer_iterations,
        "with the rule {} evaluations / {} rounds, without {} / {}",
        with.evaluations,
        with.outer_iterations,
        without.evaluations,
        without.outer_iterations
    );
}

#[test]
fn the_stall_rule_leaves_a_solvable_step_unchanged() {
    // The prior's 95 % point at 0.49 lies beyond b = 0.2: the step moves and converges.
    let wall = Wall { b: 0.2, sign: 1.0 };
    let (without, with) = (run(&wall, 0), run(&wall, 2));
    assert_eq!(with.status, StepStatus::Converged, "{with:?}");
    assert!(with.probabilities[0] >= 0.95 - 1e-4, "{with:?}");
    assert_eq!(
        (
            with.mu[0].to_bits(),
            with.sigma[0].to_bits(),
            with.evaluations
        ),
        (
            without.mu[0].to_bits(),
            without.sigma[0].to_bits(),
            without.evaluations
        )
    );
}
