//! Tests of the round loop's stopping rules (`rounds.rs`) on one-dimensional sets with a known
//! answer.

use super::*;
use crate::constraints::cdf::normal_cdf;

/// F = Φ((b − μ)/σ): the dof below `b`.
struct Wall {
    b: f64,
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
            out.grad_mu[0] = -p / sigma[0];
            out.grad_log_sigma[0] = -z * p;
        }
    }
}

/// One step from N(0, 0.3²) below b = 0.2 (the prior's 95 % point, 0.49, lies beyond it) with
/// the robot path's line-search budget, started from the paper's λ⁰ = 100: the first round
/// over-satisfies the constraint, and later rounds lower λ towards λ*.
fn run(max_evaluations: usize, budget_lookahead: bool) -> StepReport {
    let opts = StepOptions {
        budget_lookahead,
        max_evaluations,
        lambda0_from_prior: false,
        line_search_evaluations: crate::optimize::ROBOT_LINE_SEARCH_EVALUATIONS,
        ..StepOptions::default()
    };
    optimize_step(0, &Wall { b: 0.2 }, &[0.0], &[0.3], &[0.95], &opts)
}

#[test]
fn the_budget_lookahead_stops_after_a_feasible_round_the_budget_cannot_follow() {
    // With a budget that lets it converge, the rule never fires: the same step bit for bit.
    let (on, off) = (run(200, true), run(200, false));
    assert_eq!(on.status, StepStatus::Converged, "{on:?}");
    assert_eq!(
        (on.mu[0].to_bits(), on.sigma[0].to_bits(), on.evaluations),
        (off.mu[0].to_bits(), off.sigma[0].to_bits(), off.evaluations)
    );
    // Under tighter budgets it never takes more evaluations, never loses feasibility, and at
    // some budget it stops early, MaxIters, every constraint met.
    let mut fired = 0;
    for budget in 4..on.evaluations {
        let (on, off) = (run(budget, true), run(budget, false));
        assert!(
            on.evaluations <= off.evaluations,
            "budget {budget}: {on:?} vs {off:?}"
        );
        let met = |r: &StepReport| r.probabilities[0] >= 0.95 - 1e-4;
        assert!(met(&on) || !met(&off), "budget {budget}: {on:?} vs {off:?}");
        if on.evaluations < off.evaluations {
            assert_eq!(on.status, StepStatus::MaxIters, "budget {budget}: {on:?}");
            assert!(met(&on), "budget {budget}: {on:?}");
            fired += 1;
        }
    }
    assert!(
        fired > 0,
        "the rule never fired below {} evaluations",
        on.evaluations
    );
}
