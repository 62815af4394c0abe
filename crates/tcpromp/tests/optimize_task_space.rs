//! Task-space problems (identity kinematics): the Monte-Carlo rates of the report against an
//! independent estimate, and the feature-step re-detection loop of Algorithm 1.

mod common;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use tcpromp::constraints::ConstraintSet;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::step::probabilities;
use tcpromp::optimize::task_space::{
    PassStop, ProblemFile, RepellerSpec, TaskMoments, TaskSpaceProblem,
};

/// Tolerances and sizes, in one place.
mod tol {
    /// Agreement of two independent Monte-Carlo estimates, in combined standard errors.
    pub const STANDARD_ERRORS: f64 = 4.0;
    /// Samples of the report's own estimate.
    pub const N_REPORT: usize = 20_000;
    /// Samples of the independent estimate.
    pub const N_CHECK: usize = 20_000;
}

/// A small 2-D problem in the setting of the shipped ones: `n_steps` steps, `n_basis` normalised
/// Gaussian basis functions over z = t/(n_steps − 1), prior weight covariance `var`·I, prior mean
/// the least-squares straight line (−1, 0) → (1, 0), one obstacle at `center` of `radius`.
fn small_problem(
    n_steps: usize,
    n_basis: usize,
    var: f64,
    center: [f64; 2],
    radius: f64,
) -> TaskSpaceProblem {
    let basis = common::normalized_gaussian_basis(n_steps, n_basis);
    let psi = DMatrix::from_fn(n_steps, n_basis, |t, i| basis[t][i]);
    let line = DVector::from_fn(n_steps, |t, _| -1.0 + 2.0 * t as f64 / (n_steps - 1) as f64);
    let gram = psi.transpose() * &psi + DMatrix::identity(n_basis, n_basis) * 1e-9;
    let wx = gram.cholesky().unwrap().solve(&(psi.transpose() * line));
    let mut w_mean: Vec<f64> = wx.iter().copied().collect();
    w_mean.extend(std::iter::repeat_n(0.0, n_basis));
    let n_w = 2 * n_basis;
    let w_cov = (0..n_w)
        .map(|i| (0..n_w).map(|j| if i == j { var } else { 0.0 }).collect())
        .collect();
    TaskSpaceProblem::new(ProblemFile {
        name: Some("small".into()),
        n_dims: 2,
        basis,
        w_mean,
        w_cov,
        repellers: vec![RepellerSpec {
            center: center.to_vec(),
            radius,
        }],
        walls: vec![],
        waypoints: vec![],
        violation_probability_max: 1e-3,
    })
    .unwrap()
}

/// An estimate of the share of trajectories entering the obstacle at some step, sampled
/// independently of [`TaskSpaceProblem::monte_carlo`]: weights through the symmetric eigen
/// decomposition instead of the Cholesky factor, its own seed, trajectories as Ψ W.
fn independent_violation_rate(
    p: &TaskSpaceProblem,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    n: usize,
) -> f64 {
    let eig = cov.clone().symmetric_eigen();
    let root =
        &eig.eigenvectors * DMatrix::from_diagonal(&eig.eigenvalues.map(|v| v.max(0.0).sqrt()));
    let k_b = p.n_basis();
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0f1d);
    let r = &p.file.repellers[0];
    let mut hits = 0usize;
    for _ in 0..n {
        let z = DVector::from_fn(mean.len(), |_, _| StandardNormal.sample(&mut rng));
        let w = mean + &root * z;
        let x = &p.basis * w.rows(0, k_b);
        let y = &p.basis * w.rows(k_b, k_b);
        let inside = (0..p.n_steps()).any(|t| {
            (x[t] - r.center[0]).powi(2) + (y[t] - r.center[1]).powi(2) < r.radius * r.radius
        });
        hits += usize::from(inside);
    }
    hits as f64 / n as f64
}

/// P(x inside the disc) for x ~ N(m, S) in 2-D, by the midpoint rule over x₀ with the exact
/// conditional normal probability in x₁ (`n` slices).
fn disc_probability(m: [f64; 2], s: [[f64; 2]; 2], center: &[f64], radius: f64, n: usize) -> f64 {
    use tcpromp::constraints::cdf::normal_cdf;
    let sd0 = s[0][0].sqrt();
    let h = 2.0 * radius / n as f64;
    (0..n)
        .map(|i| {
            let x0 = center[0] - radius + (i as f64 + 0.5) * h;
            let half = (radius * radius - (x0 - center[0]).powi(2)).max(0.0).sqrt();
            let pdf = (-0.5 * ((x0 - m[0]) / sd0).powi(2)).exp()
                / (sd0 * (2.0 * std::f64::consts::PI).sqrt());
            let m1 = m[1] + s[0][1] / s[0][0] * (x0 - m[0]);
            let sd1 = (s[1][1] - s[0][1] * s[0][1] / s[0][0]).max(1e-300).sqrt();
            pdf * (normal_cdf((center[1] + half - m1) / sd1)
                - normal_cdf((center[1] - half - m1) / sd1))
                * h
        })
        .sum()
}

/// The exact per-step probability of being inside the (single) obstacle at step `t`.
fn step_probability(
    p: &TaskSpaceProblem,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    t: usize,
) -> f64 {
    let k_b = p.n_basis();
    let psi = p.basis.row(t).transpose();
    let m = [0, 1].map(|a| psi.dot(&mean.rows(a * k_b, k_b)));
    let s = [0, 1].map(|a| {
        [0, 1].map(|b| (psi.transpose() * cov.view((a * k_b, b * k_b), (k_b, k_b)) * &psi)[0])
    });
    let r = &p.file.repellers[0];
    disc_probability(m, s, &r.center, r.radius, 2000)
}

fn within_standard_errors(a: f64, na: usize, b: f64, nb: usize) -> bool {
    let p = 0.5 * (a + b);
    let se = (p * (1.0 - p) * (1.0 / na as f64 + 1.0 / nb as f64))
        .sqrt()
        .max(1e-12);
    (a - b).abs() <= tol::STANDARD_ERRORS * se
}

#[test]
fn the_reported_violation_rate_matches_an_independent_monte_carlo() {
    // A case where the corner set (the paper's reading) lets Algorithm 1's result enter the
    // obstacle often (about 12 %), so the comparison is not between two zeros.
    let mut p = small_problem(31, 6, 0.1, [0.0, 0.25], 0.1);
    p.use_paper_reading();
    let report = p
        .run_ours(&Algorithm1Options::default(), tol::N_REPORT, 3)
        .unwrap();
    assert!(report.violation_rate > 0.01, "{}", report.violation_rate);
    let mean = DVector::from_vec(report.w_mean.clone());
    let cov = DMatrix::from_fn(mean.len(), mean.len(), |i, j| report.w_cov[i][j]);
    let check = independent_violation_rate(&p, &mean, &cov, tol::N_CHECK);
    eprintln!("report {} independent {check}", report.violation_rate);
    assert!(
        within_standard_errors(report.violation_rate, tol::N_REPORT, check, tol::N_CHECK),
        "report {} vs independent {check}",
        report.violation_rate
    );
    // The largest per-step share against the exact probability at that step.
    let t = report.step_violation_max_step;
    let exact = step_probability(&p, &mean, &cov, t);
    let se = (exact * (1.0 - exact) / tol::N_REPORT as f64).sqrt();
    assert!(
        (report.step_violation_max - exact).abs() <= tol::STANDARD_ERRORS * se,
        "step {t}: {} vs exact {exact}",
        report.step_violation_max
    );
    let exact_max = (0..p.n_steps())
        .map(|t| step_probability(&p, &mean, &cov, t))
        .fold(0.0, f64::max);
    assert!(report.step_violation_max + tol::STANDARD_ERRORS * se >= exact_max);
    // The prior too, where the rate is large: the same agreement.
    let prior = p
        .monte_carlo(&p.w_mean, &p.w_cov, tol::N_REPORT, 3)
        .unwrap();
    let check = independent_violation_rate(&p, &p.w_mean, &p.w_cov, tol::N_CHECK);
    assert!(
        prior.violation_rate > 0.1,
        "the prior must violate often: {}",
        prior.violation_rate
    );
    assert!(within_standard_errors(
        prior.violation_rate,
        tol::N_REPORT,
        check,
        tol::N_CHECK
    ));
    // Per-step shares never exceed the union, and their sum bounds it.
    assert!(prior.step_violation_max <= prior.violation_rate + 1e-15);
    assert!(prior.step_violation_sum + 1e-12 >= prior.violation_rate);
}

/// Steps where some F_j < α_j − `tol` at the marginals of (`mean`, `cov`).
fn violating_steps(
    p: &TaskSpaceProblem,
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    tol: f64,
) -> Vec<usize> {
    let sets = p.step_sets();
    let m = p.marginals_of(mean, cov).unwrap();
    (0..p.n_steps())
        .filter(|&t| {
            let f = probabilities(
                &sets[t].0 as &dyn ConstraintSet,
                &m.mu_at(t),
                &m.sigma_at(t),
            );
            // The re-detection's slack: tol or a tenth of the allowance 1 − α.
            f.iter()
                .zip(&sets[t].1)
                .any(|(f, a)| *f < a - tol.max(0.1 * (1.0 - a)))
        })
        .collect()
}

#[test]
fn further_passes_terminate_and_reduce_the_violating_steps() {
    let mut p = small_problem(31, 6, 0.02, [0.0, 0.3], 0.2);
    p.use_paper_reading();
    p.moment_set = TaskMoments::AxisPoints;
    let opts = Algorithm1Options::default();
    let tol = opts.step.feasibility_tol;
    let single = p.solve_ours(&opts).unwrap();
    assert_eq!(single.steps_per_pass.len(), 1);
    assert_eq!(single.stop, PassStop::Budget);
    // The single pass: the refitted ProMP violates constraints at some steps.
    let before = violating_steps(&p, &single.refit.w_mean, &single.refit.w_cov, tol);
    assert!(!before.is_empty(), "this case must exercise the loop");
    let mc_before = p
        .monte_carlo(&single.refit.w_mean, &single.refit.w_cov, tol::N_REPORT, 5)
        .unwrap();
    for budget in [1, 3, 30] {
        p.redetect_rounds = budget;
        let again = p.solve_ours(&opts).unwrap();
        let passes = again.steps_per_pass.len();
        assert!(
            (2..=budget + 1).contains(&passes),
            "{:?}",
            again.steps_per_pass
        );
        assert_eq!(
            again.reports.len(),
            again.steps_per_pass.iter().sum::<usize>()
        );
        assert!(
            single
                .feature_steps
                .iter()
                .all(|t| again.feature_steps.contains(t))
        );
        let after = violating_steps(&p, &again.refit.w_mean, &again.refit.w_cov, tol);
        let mc = p
            .monte_carlo(&again.refit.w_mean, &again.refit.w_cov, tol::N_REPORT, 5)
            .unwrap();
        eprintln!(
            "budget {budget}: passes {:?} {:?}, violating {} -> {}, union {} -> {}, step max {} -> {}",
            again.steps_per_pass,
            again.stop,
            before.len(),
            after.len(),
            mc_before.violation_rate,
            mc.violation_rate,
            mc_before.step_violation_max,
            mc.step_violation_max
        );
        match again.stop {
            PassStop::NoViolation => assert!(after.is_empty(), "{after:?}"),
            PassStop::Budget => assert_eq!(passes, budget + 1),
            PassStop::NotPositiveDefinite | PassStop::Infeasible | PassStop::Stalled => {}
        }
        assert!(after.len() < before.len(), "{after:?} vs {before:?}");
    }
    // A zero budget is the single pass.
    p.redetect_rounds = 0;
    assert_eq!(
        p.solve_ours(&opts).unwrap().feature_steps,
        single.feature_steps
    );
}

/// The passes' tail on a shipped problem (one obstacle, a wall, waypoints at both ends): the
/// target margins and the per-step reach extrapolation end the passes sooner than without them,
/// every step aims at or past its own α (and not past (1 + α)/2), and the result of both
/// settings passes the sampling verification.
#[test]
fn target_margins_and_reach_extrapolation_shorten_the_passes() {
    let text = include_str!("../../../problems/obstacle_wall_waypoints.json");
    let p = TaskSpaceProblem::parse(text, "obstacle_wall_waypoints.json").unwrap();
    let mut off = p.clone();
    off.target_margins = (0.0, 0.0);
    off.reach_extrapolation_max = 1.0;
    let opts = Algorithm1Options::default();
    let (with, without) = (p.solve_ours(&opts).unwrap(), off.solve_ours(&opts).unwrap());
    eprintln!(
        "passes with {:?}, without {:?}",
        with.steps_per_pass, without.steps_per_pass
    );
    assert_eq!(with.stop, PassStop::NoViolation);
    assert_eq!(without.stop, PassStop::NoViolation);
    assert!(with.steps_per_pass.len() < without.steps_per_pass.len());
    let sets = p.step_sets();
    for r in with
        .reports
        .iter()
        .filter(|r| !with.range_dropped_steps.contains(&r.step))
    {
        assert_eq!(r.alpha.len(), sets[r.step].1.len());
        for (target, own) in r.alpha.iter().zip(&sets[r.step].1) {
            assert!(
                *target >= *own && *target <= 0.5 * (1.0 + own),
                "{target} vs {own}"
            );
        }
    }
    let vo = tcpromp::optimize::verify::VerifyOptions {
        n_samples: tol::N_REPORT,
        ..Default::default()
    };
    for s in [&with, &without] {
        let v = p.verify(&s.refit.w_mean, &s.refit.w_cov, &vo).unwrap();
        assert!(v.passed, "{:?}", s.steps_per_pass);
    }
}
