//! Tests of the re-detection passes and the left-short rules.

use super::*;
use crate::constraints::Evaluation;
use crate::constraints::cdf::{normal_cdf, normal_pdf};
use crate::optimize::StepStatus;
use crate::optimize::lbfgs::LbfgsStatus;
use nalgebra::{DMatrix, DVector};

/// F = Φ((b − μ)/σ) ≥ α on one dof (an upper bound).
struct UpperBound(f64);

impl ConstraintSet for UpperBound {
    fn n_dofs(&self) -> usize {
        1
    }
    fn n_constraints(&self) -> usize {
        1
    }
    fn label(&self, _j: usize) -> String {
        "upper bound".into()
    }
    fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
        out.reset(1, 1, with_gradient);
        let z = (self.0 - mu[0]) / sigma[0];
        out.probabilities[0] = normal_cdf(z);
        if with_gradient {
            out.grad_mu[0] = -normal_pdf(z) / sigma[0];
            out.grad_log_sigma[0] = -normal_pdf(z) * z;
        }
    }
}

/// One step under [`UpperBound`]; the "refit" reaches `reach` of the change to its targets
/// (the robot's refit reaches about half of one step's change).
struct Toy {
    set: UpperBound,
    alpha: Vec<f64>,
    reach: f64,
}

impl PassProblem for Toy {
    type Model = Marginals;
    fn n_steps(&self) -> usize {
        1
    }
    fn begin_pass(&mut self, _initial: &Marginals) {}
    fn set(&self, _t: usize) -> (&dyn ConstraintSet, &[f64]) {
        (&self.set, &self.alpha)
    }
    fn refit(&self, model: &Marginals, targets: &Marginals) -> Result<(Marginals, RefitResult)> {
        let r = self.reach;
        let mu = &model.mu + (&targets.mu - &model.mu) * r;
        let sigma = model
            .sigma
            .zip_map(&targets.sigma, |a, b| a * (b / a).powf(r));
        let fit = RefitResult {
            w_mean: DVector::zeros(0),
            w_cov: DMatrix::zeros(0, 0),
            w_cov_factor: DMatrix::zeros(0, 0),
            mean_residual_max: 0.0,
            mean_residual_rms: 0.0,
            sigma_residual_max: 0.0,
            sigma_residual_rel_max: 0.0,
            sigma_residual_rel_max_reachable: 0.0,
            targets_raised: 0,
            iterations: 0,
            status: LbfgsStatus::Converged,
            covariance_objective: 0.0,
        };
        Ok((Marginals::new(mu, sigma)?, fit))
    }
    fn marginals(&self, model: &Marginals) -> Option<Marginals> {
        Some(model.clone())
    }
    fn stop_on_repeated_infeasible(&self) -> bool {
        true
    }
}

fn run_toy(rules: LeftShortOptions, max_evaluations: usize) -> PassesOutcome<Marginals> {
    run_toy_with(rules, max_evaluations, 0.5, -2.0)
}

fn run_toy_with(
    rules: LeftShortOptions,
    max_evaluations: usize,
    reach: f64,
    bound: f64,
) -> PassesOutcome<Marginals> {
    run_toy_passes(
        rules,
        max_evaluations,
        reach,
        bound,
        &PassOptions::default(),
    )
}

fn run_toy_passes(
    rules: LeftShortOptions,
    max_evaluations: usize,
    reach: f64,
    bound: f64,
    passes: &PassOptions,
) -> PassesOutcome<Marginals> {
    let prior = Marginals::new(
        DMatrix::from_element(1, 1, 0.0),
        DMatrix::from_element(1, 1, 1.0),
    )
    .unwrap();
    let mut toy = Toy {
        set: UpperBound(bound),
        alpha: vec![0.95],
        reach,
    };
    let mut opts = Algorithm1Options::default();
    opts.step.max_evaluations = max_evaluations;
    opts.robot_left_short = rules;
    run_passes(&mut toy, prior.clone(), prior, &opts, passes).unwrap()
}

#[test]
fn secant_targets_extrapolate_by_the_measured_reach() {
    // A refit that reaches 0.3 of every change: the fixed ω = 2 closes 0.6 of the remaining
    // shortfall per pass; the secant measures ρ = 0.3 in pass 1 and asks 1/0.3 times the
    // change in pass 2, which the refit then reaches.
    let fixed = PassOptions::default();
    let secant = PassOptions {
        secant: true,
        ..fixed
    };
    let f = run_toy_passes(LeftShortOptions::off(), 200, 0.3, -2.0, &fixed);
    let s = run_toy_passes(LeftShortOptions::off(), 200, 0.3, -2.0, &secant);
    for r in [&f, &s] {
        assert_eq!(r.stop, PassStop::NoViolation, "{:?}", r.steps_per_pass);
        let (mu, sigma) = (r.model.mu[(0, 0)], r.model.sigma[(0, 0)]);
        assert!(normal_cdf((-2.0 - mu) / sigma) >= 0.95 - redetect_slack(1e-4, 0.95));
    }
    assert_eq!(s.steps_per_pass.len(), 2, "{:?}", s.steps_per_pass);
    assert!(f.steps_per_pass.len() > 2, "{:?}", f.steps_per_pass);
    // The paper's single-pass targets are the optimised marginals whatever the first ω.
    let first2 = PassOptions {
        first_overrelaxation: 2.0,
        ..fixed
    };
    let o = run_toy_passes(LeftShortOptions::off(), 200, 0.3, -2.0, &first2);
    assert!((o.first_pass_marginals.mu[(0, 0)] - f.first_pass_marginals.mu[(0, 0)]).abs() < 1e-12);
    // A bound on ω: with ω_max = 2 the secant is the fixed ω here (ρ = 0.6 at ω = 2).
    let capped = PassOptions {
        max_overrelaxation: 2.0,
        ..secant
    };
    let c = run_toy_passes(LeftShortOptions::off(), 200, 0.3, -2.0, &capped);
    assert_eq!(c.steps_per_pass, f.steps_per_pass);
}

#[test]
fn an_escalated_budget_solves_a_step_the_old_stall_rule_gave_up_on() {
    // F = Φ(−2) = 0.023 at the prior; a budget of 2 evaluations per step leaves the step
    // short in every pass by more than half as much as before (the half-reaching refit gives
    // part of it back), so the old rule stops after two passes.
    let old = run_toy(LeftShortOptions::off(), 2);
    assert_eq!(old.stop, PassStop::Infeasible);
    assert_eq!(old.steps_per_pass.len(), 2);
    let new = run_toy(LeftShortOptions::default(), 2);
    assert_eq!(new.stop, PassStop::NoViolation, "{:?}", new.steps_per_pass);
    let (mu, sigma) = (new.model.mu[(0, 0)], new.model.sigma[(0, 0)]);
    assert!(normal_cdf((-2.0 - mu) / sigma) >= 0.95 - redetect_slack(1e-4, 0.95));
    // The later passes ran with an escalated budget.
    assert!(new.reports.iter().skip(1).any(|r| r.evaluations > 2));
}

#[test]
fn a_result_further_from_its_constraints_than_its_start_is_no_target() {
    let report = |status, start: f64, end: f64| StepReport {
        step: 0,
        status,
        outer_iterations: 1,
        rounds_taken_back: 0,
        inner_iterations: 1,
        evaluations: 1,
        labels: vec!["a".into(), "b".into()],
        alpha: vec![0.95, 0.95],
        initial_probabilities: vec![start, 0.96],
        probabilities: vec![0.96, end],
        lambda: vec![1.0, 1.0],
        kl: 1.0,
        duality_gap: 0.0,
        mu: vec![5.0],
        sigma: vec![0.1],
    };
    // Started 0.2 short on `a`, ended 0.95 short on `b` (a range at F = 0): harm.
    assert!(no_harm(&report(StepStatus::Infeasible, 0.75, 0.0)));
    // Closer than it started, or feasible: a target.
    assert!(!no_harm(&report(StepStatus::Infeasible, 0.75, 0.9)));
    assert!(!no_harm(&report(StepStatus::Converged, 0.75, 0.0)));
    let prior = Marginals::new(
        DMatrix::from_element(1, 1, 0.0),
        DMatrix::from_element(1, 1, 1.0),
    )
    .unwrap();
    let left = LeftShort::new(LeftShortOptions::default(), &prior);
    let mut targets = prior.clone();
    targets.mu[(0, 0)] = 5.0;
    left.end_pass(
        &mut targets,
        &prior,
        &[report(StepStatus::Infeasible, 0.75, 0.0)],
    );
    assert_eq!(targets, prior);
    let off = LeftShort::new(LeftShortOptions::off(), &prior);
    targets.mu[(0, 0)] = 5.0;
    off.end_pass(
        &mut targets,
        &prior,
        &[report(StepStatus::Infeasible, 0.75, 0.0)],
    );
    assert!((targets.mu[(0, 0)] - 5.0).abs() < 1e-12);
}

#[test]
fn the_escalated_budget_doubles_per_pass_left_short() {
    let step = crate::optimize::StepOptions::default();
    assert_eq!(
        escalated_budget(&step, 0).max_evaluations,
        step.max_evaluations
    );
    let twice = escalated_budget(&step, 2);
    assert_eq!(twice.max_evaluations, 4 * step.max_evaluations);
    assert_eq!(
        twice.line_search_evaluations,
        4 * step.line_search_evaluations
    );
    assert_eq!(twice.max_outer, step.max_outer);
}

#[test]
fn a_repeated_infeasible_step_stalls_unless_its_shortfall_halves() {
    // The structural case of Table 4: F = 0 against α = 0.95 in both passes.
    assert!(stalled(&[(0, 0.95)], &[(0, 0.95)]));
    // A step that gets closer (9e-2 -> 2e-2) goes on, and so does one only infeasible once.
    assert!(!stalled(&[(14, 0.087)], &[(14, 0.017)]));
    assert!(!stalled(&[(14, 0.087)], &[(15, 0.087)]));
    assert!(!stalled(&[], &[(3, 0.5)]));
    // Just above half the previous shortfall is no progress.
    assert!(stalled(&[(2, 0.1), (5, 0.2)], &[(5, 0.11)]));
}

#[test]
fn a_step_starts_fresh_from_the_prior_at_most_its_bound_of_times() {
    // The prior leaves the step short (F = Φ(−2) at μ = 0); the pass's marginals moved it further
    // away (μ = 1): a fresh start, once with the default bound, every time when unbounded.
    let mut toy = Toy {
        set: UpperBound(-2.0),
        alpha: vec![0.95],
        reach: 0.5,
    };
    let prior = Marginals::new(
        DMatrix::from_element(1, 1, 0.0),
        DMatrix::from_element(1, 1, 1.0),
    )
    .unwrap();
    let mut moved = prior.clone();
    moved.mu[(0, 0)] = 1.0;
    toy.begin_pass(&moved);
    let mut once = LeftShort::new(LeftShortOptions::default(), &prior);
    assert_eq!(once.rules.fresh_starts_per_step, DEFAULT_FRESH_STARTS);
    let mut unbounded = LeftShort::new(
        LeftShortOptions {
            fresh_starts_per_step: usize::MAX,
            ..LeftShortOptions::default()
        },
        &prior,
    );
    let mut fresh = (Vec::new(), Vec::new());
    for _ in 0..3 {
        once.begin_pass(&toy, &moved, &[0], false);
        unbounded.begin_pass(&toy, &moved, &[0], false);
        fresh.0.push(once.fresh[0]);
        fresh.1.push(unbounded.fresh[0]);
    }
    assert_eq!(fresh.0, vec![true, false, false]);
    assert_eq!(fresh.1, vec![true, true, true]);
    // Never in the first pass, and not for a step the passes moved closer to its constraints.
    let mut first = LeftShort::new(LeftShortOptions::default(), &prior);
    first.begin_pass(&toy, &moved, &[0], true);
    assert!(!first.fresh[0]);
    let mut closer = prior.clone();
    closer.mu[(0, 0)] = -1.0;
    first.begin_pass(&toy, &closer, &[0], false);
    assert!(!first.fresh[0]);
    // Where a fresh start begins: the prior's marginals.
    once.begin_pass(&toy, &moved, &[0], false);
    let mut again = LeftShort::new(LeftShortOptions::default(), &prior);
    again.begin_pass(&toy, &moved, &[0], false);
    let (mu0, _, _) = again.start(0, &moved, &crate::optimize::StepOptions::default());
    assert!(mu0[0].abs() < 1e-12);
    let (mu1, _, _) = once.start(0, &moved, &crate::optimize::StepOptions::default());
    assert!((mu1[0] - 1.0).abs() < 1e-12);
}
