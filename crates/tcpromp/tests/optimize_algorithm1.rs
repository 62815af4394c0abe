//! Algorithm 1 (Optimisation 1): closed-form optimum, gradients, convergence and infeasibility.

use nalgebra::DMatrix;
use tcpromp::constraints::cdf::{normal_cdf, normal_pdf};
use tcpromp::constraints::{ConstraintSet, Evaluation};
use tcpromp::optimize::lbfgs::Objective;
use tcpromp::optimize::step::Lagrangian;
use tcpromp::optimize::task_space::{TaskConstraint, TaskSpaceSet};
use tcpromp::optimize::{
    ALPHA, Algorithm1Options, InnerSolver, Marginals, StepConstraints, StepOptions, StepStatus,
    optimize_marginals, optimize_step,
};

#[path = "optimize_support/task_set.rs"]
mod task_set;

/// Tolerances, in one place.
mod tol {
    /// Closed-form optimum of the 1-D wall problem (μ*, σ*).
    pub const CLOSED_FORM: f64 = 1e-3;
    /// Closed-form optimum reached by the default schedule, relative to σ⁰.
    pub const CLOSED_FORM_TIGHT: f64 = 1e-4;
    /// Analytic vs central-difference gradients.
    pub const GRADIENT: f64 = 1e-5;
}

/// Φ⁻¹(0.95), from tables (A&S 26.2).
const Z95: f64 = 1.644_853_626_951_472_2;

/// Exact Gaussian half-spaces on independent dofs: F_j = Φ(s_j (b_j − μ_{k_j}) / σ_{k_j}),
/// s_j = +1 for q ≤ b, −1 for q ≥ b.
struct HalfSpaces {
    n_dofs: usize,
    /// (dof, bound, sign)
    items: Vec<(usize, f64, f64)>,
}

impl ConstraintSet for HalfSpaces {
    fn n_dofs(&self) -> usize {
        self.n_dofs
    }
    fn n_constraints(&self) -> usize {
        self.items.len()
    }
    fn label(&self, j: usize) -> String {
        format!("half-space {j}")
    }
    fn evaluate(&self, mu: &[f64], sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
        out.reset(self.items.len(), self.n_dofs, with_gradient);
        for (j, &(k, b, s)) in self.items.iter().enumerate() {
            let z = s * (b - mu[k]) / sigma[k];
            out.probabilities[j] = normal_cdf(z);
            if with_gradient {
                let p = normal_pdf(z);
                out.grad_mu[j * self.n_dofs + k] = -s * p / sigma[k];
                out.grad_log_sigma[j * self.n_dofs + k] = -z * p;
            }
        }
    }
}

/// min KL(N(μ,σ)‖N(μ⁰,σ⁰)) s.t. μ + zσ ≤ b, active: σ solves (1+z²)σ² − z(b−μ⁰)σ − σ⁰² = 0.
fn closed_form(mu0: f64, sigma0: f64, b: f64, z: f64) -> (f64, f64) {
    let c = b - mu0;
    let sigma = (z * c + (z * z * c * c + 4.0 * (1.0 + z * z) * sigma0 * sigma0).sqrt())
        / (2.0 * (1.0 + z * z));
    (b - z * sigma, sigma)
}

/// KL(N(μ, σ²) ‖ N(μ⁰, σ⁰²)) in one dimension.
fn kl_1d(mu: f64, sigma: f64, mu0: f64, sigma0: f64) -> f64 {
    (sigma0 / sigma).ln() + (sigma * sigma + (mu - mu0).powi(2)) / (2.0 * sigma0 * sigma0) - 0.5
}

#[test]
fn one_dimensional_wall_reaches_the_closed_form_optimum() {
    let set = HalfSpaces {
        n_dofs: 1,
        items: vec![(0, 0.5, 1.0)],
    };
    let (mu0, sigma0) = (0.4, 0.3);
    let (mu_star, sigma_star) = closed_form(mu0, sigma0, 0.5, Z95);
    // The paper's λ⁰ = 100 starts far above λ*, and with η = 1 the multiplier approaches it slowly;
    // a tight tolerance and enough rounds let the multiplier method reach the KKT point.
    let opts = StepOptions {
        max_outer: 2000,
        feasibility_tol: 1e-6,
        theta_tol: 1e-7,
        kl_rel_tol: 0.0,
        eta: 5.0,
        ..StepOptions::paper()
    };
    for solver in [InnerSolver::Own, InnerSolver::Argmin] {
        let r = optimize_step(
            0,
            &set,
            &[mu0],
            &[sigma0],
            &[ALPHA],
            &StepOptions {
                inner_solver: solver,
                ..opts.clone()
            },
        );
        assert_eq!(r.status, StepStatus::Converged, "{solver:?}: {r:?}");
        assert!(
            (r.mu[0] - mu_star).abs() < tol::CLOSED_FORM,
            "{solver:?}: μ {} vs {mu_star}",
            r.mu[0]
        );
        assert!(
            (r.sigma[0] - sigma_star).abs() < tol::CLOSED_FORM,
            "{solver:?}: σ {} vs {sigma_star}",
            r.sigma[0]
        );
        assert!((r.probabilities[0] - ALPHA).abs() < 1e-4, "{r:?}");
    }
}

#[test]
fn paper_settings_meet_the_wall_constraint() {
    let set = HalfSpaces {
        n_dofs: 1,
        items: vec![(0, 0.5, 1.0)],
    };
    let r = optimize_step(0, &set, &[0.4], &[0.3], &[ALPHA], &StepOptions::paper());
    assert!(
        matches!(r.status, StepStatus::Converged | StepStatus::MaxIters),
        "{r:?}"
    );
    assert!(r.probabilities[0] >= ALPHA - 1e-4, "{r:?}");
    // The reported KL is the KL of the reported marginal, and a feasible marginal cannot beat the
    // closed-form optimum (by more than the 1e-4 slack the probability was allowed).
    assert!(
        (r.kl - kl_1d(r.mu[0], r.sigma[0], 0.4, 0.3)).abs() < 1e-12,
        "{r:?}"
    );
    let (mu_star, sigma_star) = closed_form(0.4, 0.3, 0.5, Z95);
    let kl_star = kl_1d(mu_star, sigma_star, 0.4, 0.3);
    assert!(
        r.kl >= kl_star * (1.0 - 1e-3),
        "{} vs closed form {kl_star}",
        r.kl
    );
}

#[test]
fn default_schedule_reaches_the_wall_closed_form_in_few_rounds() {
    let set = HalfSpaces {
        n_dofs: 1,
        items: vec![(0, 0.5, 1.0)],
    };
    for (mu0, sigma0) in [(0.4, 0.3), (0.0, 0.5), (0.48, 0.02)] {
        let (mu_star, sigma_star) = closed_form(mu0, sigma0, 0.5, Z95);
        let opts = StepOptions::default();
        let r = optimize_step(0, &set, &[mu0], &[sigma0], &[ALPHA], &opts);
        assert_eq!(r.status, StepStatus::Converged, "{r:?}");
        assert!(r.outer_iterations <= 6, "{r:?}");
        assert!(r.evaluations <= 40, "{r:?}");
        assert!(
            (r.mu[0] - mu_star).abs() < tol::CLOSED_FORM_TIGHT * sigma0,
            "μ {} vs {mu_star}",
            r.mu[0]
        );
        assert!(
            (r.sigma[0] - sigma_star).abs() < tol::CLOSED_FORM_TIGHT * sigma0,
            "σ {} vs {sigma_star}",
            r.sigma[0]
        );
        assert!(r.duality_gap.abs() < 1e-4, "{r:?}");
    }
}

/// Independent dofs, each with at most one one-sided bound, so the optimum is the closed form per
/// dof; plus bounds that are met at the prior and stay inactive.
fn independent_walls() -> (HalfSpaces, [f64; 4], [f64; 4], Vec<f64>) {
    let set = HalfSpaces {
        n_dofs: 4,
        items: vec![
            (0, 0.5, 1.0),   // active: q0 ≤ 0.5
            (1, -0.2, -1.0), // active: q1 ≥ −0.2
            (2, 2.0, 1.0),   // inactive: q2 ≤ 2 (prior 0 ± 0.1)
            (3, 0.3, 1.0),   // active with α = 0.999
            (0, -3.0, -1.0), // inactive: q0 ≥ −3
        ],
    };
    let mu0 = [0.4, 0.0, 0.0, 0.1];
    let sigma0 = [0.3, 0.2, 0.1, 0.15];
    let alpha = vec![ALPHA, ALPHA, ALPHA, 0.999, ALPHA];
    (set, mu0, sigma0, alpha)
}

#[test]
fn default_schedule_converges_on_a_multi_constraint_problem_to_the_closed_form() {
    let (set, mu0, sigma0, alpha) = independent_walls();
    let opts = StepOptions::default();
    let r = optimize_step(0, &set, &mu0, &sigma0, &alpha, &opts);
    assert_eq!(r.status, StepStatus::Converged, "{r:?}");
    assert!(r.outer_iterations <= 8, "{r:?}");
    let z999 = 3.090_232_306_167_813_5; // Φ⁻¹(0.999), A&S 26.2
    let expected = [
        closed_form(mu0[0], sigma0[0], 0.5, Z95),
        // q ≥ −0.2 is q' = −q ≤ 0.2 with μ'⁰ = 0.
        {
            let (m, s) = closed_form(-mu0[1], sigma0[1], 0.2, Z95);
            (-m, s)
        },
        (mu0[2], sigma0[2]),
        closed_form(mu0[3], sigma0[3], 0.3, z999),
    ];
    for (k, (m, s)) in expected.iter().enumerate() {
        assert!(
            (r.mu[k] - m).abs() < tol::CLOSED_FORM_TIGHT * sigma0[k],
            "dof {k}: μ {} vs {m}",
            r.mu[k]
        );
        assert!(
            (r.sigma[k] - s).abs() < tol::CLOSED_FORM_TIGHT * sigma0[k],
            "dof {k}: σ {} vs {s}",
            r.sigma[k]
        );
    }
    for (p, a) in r.probabilities.iter().zip(&alpha) {
        assert!(*p >= a - opts.feasibility_tol, "{r:?}");
    }
    // The paper's loop over-satisfies the active constraints: its KL is not lower.
    let paper = optimize_step(0, &set, &mu0, &sigma0, &alpha, &StepOptions::paper());
    assert!(r.kl <= paper.kl + 1e-9, "{} vs paper {}", r.kl, paper.kl);
}

#[test]
fn paper_preset_runs_the_literal_loop() {
    let set = HalfSpaces {
        n_dofs: 1,
        items: vec![(0, 0.5, 1.0)],
    };
    let paper = StepOptions::paper();
    assert!((paper.lambda0 - 100.0).abs() < 1e-12 && (paper.eta - 1.0).abs() < 1e-12);
    assert_eq!(paper.lbfgs.max_iters, 5);
    let one = optimize_step(
        0,
        &set,
        &[0.4],
        &[0.3],
        &[ALPHA],
        &StepOptions {
            max_outer: 1,
            ..paper.clone()
        },
    );
    // Round 1: λ⁰ = 100, at most 5 L-BFGS iterations.
    assert_eq!(one.outer_iterations, 1);
    assert!((one.lambda[0] - 100.0).abs() < 1e-12, "{one:?}");
    assert!(one.inner_iterations <= 5, "{one:?}");
    let two = optimize_step(
        0,
        &set,
        &[0.4],
        &[0.3],
        &[ALPHA],
        &StepOptions {
            max_outer: 2,
            ..paper
        },
    );
    // Round 2 runs with λ¹ = λ⁰ · exp(η (α − F(θ¹))).
    let expected = 100.0 * (ALPHA - one.probabilities[0]).exp();
    assert!(
        (two.lambda[0] - expected).abs() < 1e-9 * expected,
        "{} vs {expected}",
        two.lambda[0]
    );
}

/// A constraint that no local move can raise: F = 0 with zero gradient everywhere.
struct Hopeless;

impl ConstraintSet for Hopeless {
    fn n_dofs(&self) -> usize {
        2
    }
    fn n_constraints(&self) -> usize {
        1
    }
    fn label(&self, _j: usize) -> String {
        "hopeless".into()
    }
    fn evaluate(&self, _mu: &[f64], _sigma: &[f64], with_gradient: bool, out: &mut Evaluation) {
        out.reset(1, 2, with_gradient);
    }
}

#[test]
fn a_constraint_without_gradient_is_given_up_at_once() {
    let r = optimize_step(
        0,
        &Hopeless,
        &[0.0, 1.0],
        &[0.1, 0.2],
        &[ALPHA],
        &StepOptions::default(),
    );
    assert_eq!(r.status, StepStatus::Infeasible, "{r:?}");
    assert_eq!(r.outer_iterations, 1, "{r:?}");
    assert!(r.evaluations <= 3, "{r:?}");
}

fn task_set() -> TaskSpaceSet {
    task_set::one_of_each(
        ([0.1, 0.0], 0.4),
        ([0.0, 1.0], 0.9),
        ([0.0, 0.6], 0.3),
        None,
    )
}

#[test]
fn lagrangian_gradient_matches_central_differences() {
    let set = task_set();
    let mu0 = [0.0, 0.3];
    let sigma0 = [0.2, 0.25];
    let alpha = [0.999, 0.95, 0.95];
    let lambda = [3.0, 50.0, 7.0];
    let lag = Lagrangian::new(&set, &mu0, &sigma0, &alpha, &lambda);
    for theta in [
        [0.05, 0.45, (0.15f64).ln(), (0.1f64).ln()],
        [-0.2, 0.7, (0.3f64).ln(), (0.05f64).ln()],
    ] {
        let mut g = [0.0; 4];
        lag.value_and_gradient(&theta, &mut g);
        let mut tmp = [0.0; 4];
        for i in 0..4 {
            let h = 1e-6;
            let (mut p, mut m) = (theta, theta);
            p[i] += h;
            m[i] -= h;
            let fd = (lag.value_and_gradient(&p, &mut tmp) - lag.value_and_gradient(&m, &mut tmp))
                / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < tol::GRADIENT * (1.0 + g[i].abs()),
                "θ_{i}: {} vs {fd}",
                g[i]
            );
        }
    }
}

#[test]
fn feasible_problem_converges_and_meets_every_constraint() {
    let set = task_set();
    let alpha = [0.999, 0.95, 0.95];
    let r = optimize_step(
        3,
        &set,
        &[0.0, 0.3],
        &[0.2, 0.25],
        &alpha,
        &StepOptions::paper(),
    );
    assert!(
        r.initial_probabilities[0] < 0.999,
        "the start must violate: {r:?}"
    );
    assert_eq!(r.status, StepStatus::Converged, "{r:?}");
    for (p, a) in r.probabilities.iter().zip(alpha) {
        assert!(*p >= a - 1e-4, "{r:?}");
    }
    assert!(r.kl > 0.0);
    // The default schedule meets every constraint within its evaluation budget. (The moment-matched
    // waypoint has a cliff at its centre, where the inner solves stall: MaxIters is allowed.)
    let opts = StepOptions::default();
    let d = optimize_step(3, &set, &[0.0, 0.3], &[0.2, 0.25], &alpha, &opts);
    assert!(
        matches!(d.status, StepStatus::Converged | StepStatus::MaxIters),
        "{d:?}"
    );
    for (p, a) in d.probabilities.iter().zip(alpha) {
        assert!(*p >= a - opts.feasibility_tol, "{d:?}");
    }
    // Measured: 244 evaluations (deterministic); a 25% margin for other platforms' rounding.
    const MEASURED_EVALUATIONS: usize = 244;
    assert!(
        d.evaluations <= MEASURED_EVALUATIONS * 5 / 4,
        "{} evaluations, measured {MEASURED_EVALUATIONS}",
        d.evaluations
    );
    assert!(d.kl <= r.kl, "{} vs paper {}", d.kl, r.kl);
}

#[test]
fn impossible_problem_reports_infeasible_within_its_budget() {
    // q ≤ 0 and q ≥ 1, each with probability 0.95: no Gaussian does both.
    let set = HalfSpaces {
        n_dofs: 1,
        items: vec![(0, 0.0, 1.0), (0, 1.0, -1.0)],
    };
    let opts = StepOptions::default();
    let r = optimize_step(0, &set, &[0.5], &[0.2], &[ALPHA, ALPHA], &opts);
    assert_eq!(r.status, StepStatus::Infeasible, "{r:?}");
    // The verdict matches the reported numbers: they are the half-spaces' probabilities at the
    // reported marginal, P(q ≤ 0) + P(q ≥ 1) ≤ 1 as for any distribution, and so at least one
    // of them is below α.
    let z0 = (0.0 - r.mu[0]) / r.sigma[0];
    let z1 = (r.mu[0] - 1.0) / r.sigma[0];
    assert!((r.probabilities[0] - normal_cdf(z0)).abs() < 1e-12, "{r:?}");
    assert!((r.probabilities[1] - normal_cdf(z1)).abs() < 1e-12, "{r:?}");
    assert!(
        r.probabilities[0] + r.probabilities[1] <= 1.0 + 1e-12,
        "{r:?}"
    );
    assert!(
        r.probabilities
            .iter()
            .any(|p| *p < ALPHA - opts.feasibility_tol),
        "{r:?}"
    );
    assert!(r.mu[0].is_finite() && r.sigma[0].is_finite());
}

#[test]
fn only_feature_steps_change_and_they_are_reported() {
    let n_steps = 5;
    let rep = TaskSpaceSet::new(
        2,
        vec![TaskConstraint::Repeller {
            center: vec![0.0, 0.0],
            radius: 0.3,
        }],
        vec!["repeller".into()],
    );
    let mu = DMatrix::from_fn(
        n_steps,
        2,
        |t, k| if k == 0 { -2.0 + t as f64 } else { 0.1 },
    );
    let sigma = DMatrix::from_element(n_steps, 2, 0.05);
    let marginals = Marginals::new(mu, sigma).unwrap();
    let sets: Vec<StepConstraints<'_>> = (0..n_steps)
        .map(|_| StepConstraints::uniform(&rep, 0.999))
        .collect();
    let out = optimize_marginals(&marginals, &sets, &Algorithm1Options::default()).unwrap();
    assert_eq!(out.feature_steps, vec![2], "{:?}", out.feature_steps);
    assert_eq!(out.reports.len(), 1);
    assert!(out.estimated_all_feasible(), "{:?}", out.reports);
    for t in [0, 1, 3, 4] {
        for k in 0..2 {
            assert!((out.marginals.mu[(t, k)] - marginals.mu[(t, k)]).abs() < 1e-15);
            assert!((out.marginals.sigma[(t, k)] - marginals.sigma[(t, k)]).abs() < 1e-15);
        }
    }
    // Mismatched sizes are errors, not panics.
    assert!(optimize_marginals(&marginals, &sets[..3], &Algorithm1Options::default()).is_err());
}
