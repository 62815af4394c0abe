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

/// Two dofs, three constraints: μ₀ below 0.1, μ₁ above −0.2, and μ₀ + μ₁ below 0.05 (each a
/// Gaussian margin, the sum with σ = (σ₀² + σ₁²)^½).
struct Corner;

impl ConstraintSet for Corner {
    fn n_dofs(&self) -> usize {
        2
    }
    fn n_constraints(&self) -> usize {
        3
    }
    fn label(&self, j: usize) -> String {
        format!("corner {j}")
    }
    fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
        out.reset(3, 2, with_gradient);
        // dof 0 below 0.1, dof 1 above −0.2 (F = Φ((μ₁ + 0.2)/σ₁)).
        for (j, (k, sign, b)) in [(0usize, -1.0, 0.1), (1, 1.0, 0.2)].into_iter().enumerate() {
            let z = (sign * mu[k] + b) / sigma[k];
            out.probabilities[j] = normal_cdf(z);
            if with_gradient {
                let p = normal_pdf(z);
                out.grad_mu[j * 2 + k] = sign * p / sigma[k];
                out.grad_log_sigma[j * 2 + k] = -z * p;
            }
        }
        let s = (sigma[0] * sigma[0] + sigma[1] * sigma[1]).sqrt();
        let z = (0.05 - mu[0] - mu[1]) / s;
        out.probabilities[2] = normal_cdf(z);
        if with_gradient {
            let p = normal_pdf(z);
            for (k, sd) in sigma.iter().enumerate() {
                out.grad_mu[4 + k] = -p / s;
                out.grad_log_sigma[4 + k] = -p * z * sd * sd / (s * s);
            }
        }
    }
}

#[test]
fn a_reused_workspace_gives_the_results_of_a_fresh_one_bit_for_bit() {
    // Two problems of different sizes (1 dof × 1 constraint, 2 dofs × 3 constraints), both
    // schedules, solved in sequence in one workspace; each must equal its solve in a fresh
    // workspace and through the thread's own (`optimize_step`). Debug prints every f64 in its
    // shortest round-trip form, so equal text is equal bits.
    let paper = StepOptions::paper();
    let fast = StepOptions::default();
    let corner_alpha = [0.95, 0.99, 0.95];
    let problem = |step, set: &'static dyn ConstraintSet, mu0, sigma0, alpha| StepProblem {
        step,
        set,
        mu0,
        sigma0,
        alpha,
    };
    let cases: [(StepProblem, &StepOptions); 4] = [
        (problem(0, &Wall { b: 0.2 }, &[0.0], &[0.3], &[0.95]), &fast),
        (
            problem(1, &Corner, &[0.3, -0.1], &[0.2, 0.4], &corner_alpha),
            &fast,
        ),
        (
            problem(2, &Corner, &[0.3, -0.1], &[0.2, 0.4], &corner_alpha),
            &paper,
        ),
        (
            problem(3, &Wall { b: 0.4 }, &[0.1], &[0.5], &[0.99]),
            &paper,
        ),
    ];
    let fresh: Vec<StepReport> = cases
        .iter()
        .map(|&(p, opts)| optimize_step_in(p, opts, &mut StepWorkspace::new()))
        .collect();
    // Every case takes several rounds (not a trivial first-round stop), and the fast schedule
    // on the corner takes rounds back (the kept feasible round and its L-BFGS memory are
    // reused buffers too).
    for r in &fresh {
        eprintln!(
            "{:?} {} {} {}",
            r.status, r.outer_iterations, r.rounds_taken_back, r.evaluations
        );
        assert!(r.outer_iterations >= 2 && r.evaluations > 5, "{r:?}");
        assert!(r.kl > 1e-3, "{r:?}");
    }
    assert!(fresh[1].rounds_taken_back > 0, "{:?}", fresh[1]);
    let mut ws = StepWorkspace::new();
    // Forwards, then backwards (the large problem's buffers meet the small one again).
    let order: Vec<usize> = (0..cases.len()).chain((0..cases.len()).rev()).collect();
    for i in order {
        let (problem, opts) = cases[i];
        let reused = optimize_step_in(problem, opts, &mut ws);
        assert_eq!(format!("{reused:?}"), format!("{:?}", fresh[i]), "case {i}");
        let p = problem;
        let own = optimize_step(p.step, p.set, p.mu0, p.sigma0, p.alpha, opts);
        assert_eq!(format!("{own:?}"), format!("{:?}", fresh[i]), "case {i}");
    }
}
