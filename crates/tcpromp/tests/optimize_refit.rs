//! Optimisation 2: the refit reproduces marginals that some weight distribution has, keeps the
//! prior when nothing changed, keeps the prior's cross-dof correlation, is positive definite,
//! and on a robot segment problem keeps the range Optimisation 1 kept.

#[path = "optimize_support/segment.rs"]
mod segment;

use nalgebra::{DMatrix, DVector};
use tcpromp::optimize::Marginals;
use tcpromp::optimize::promp::{initial_marginals, refit_promp};
use tcpromp::optimize::refit::{RefitOptions, RefitProblem, RefitResult, refit};
use tcpromp::optimize::robot::range_kept;
use tcpromp::optimize::{Algorithm1Options, optimize_marginals};

/// Tolerances, in one place.
mod tol {
    /// Largest |μ_t(refit) − μ_t*| (the mean fit is exact when K ≥ T).
    pub const MEAN: f64 = 1e-9;
    /// Largest |σ_t(refit) − σ_t*| / σ_t* of the pure fit (β = 0) on reachable targets.
    pub const SIGMA_REL: f64 = 1e-4;
    /// Relative difference of Σ_w* from Σ_w⁰ when the targets are the prior's own marginals
    /// (rounding of L⁰ L⁰ᵀ).
    pub const UNCHANGED: f64 = 1e-12;
    /// Canonical correlations between two dofs' weights before and after the refit (they are
    /// invariant under the block map; rounding of the factorisations).
    pub const CANONICAL: f64 = 1e-7;
}

fn basis(n_steps: usize, n_basis: usize) -> DMatrix<f64> {
    let width = 0.5 / (n_basis as f64 - 1.0).powi(2);
    let mut b = DMatrix::from_fn(n_steps, n_basis, |t, i| {
        let z = t as f64 / (n_steps - 1) as f64;
        let c = i as f64 / (n_basis - 1) as f64;
        (-(z - c).powi(2) / (2.0 * width)).exp()
    });
    for mut row in b.row_iter_mut() {
        let s: f64 = row.sum();
        row /= s;
    }
    b
}

/// The refit problem of `targets` from the prior (`w0`, `cov0`) with observation noise `noise`.
fn problem_of<'a>(
    b: &'a DMatrix<f64>,
    w0: &'a DVector<f64>,
    cov0: &'a DMatrix<f64>,
    noise: &'a [f64],
    targets: &'a Marginals,
) -> RefitProblem<'a> {
    RefitProblem {
        basis: b,
        w_mean0: w0,
        w_cov0: cov0,
        noise_var: noise,
        targets,
    }
}

/// The default refit of [`problem_of`].
fn default_refit(
    b: &DMatrix<f64>,
    w0: &DVector<f64>,
    cov0: &DMatrix<f64>,
    noise: &[f64],
    targets: &Marginals,
) -> RefitResult {
    refit(
        &problem_of(b, w0, cov0, noise, targets),
        &RefitOptions::default(),
    )
    .unwrap()
}

/// A deterministic, well-conditioned SPD matrix.
fn spd(n: usize, seed: f64, scale: f64) -> DMatrix<f64> {
    let a = DMatrix::from_fn(n, n, |i, j| ((i * 31 + j * 17) as f64 * seed).sin());
    (&a * a.transpose()) * (scale / n as f64) + DMatrix::identity(n, n) * (0.05 * scale)
}

fn marginals_of(
    basis: &DMatrix<f64>,
    w: &DVector<f64>,
    cov: &DMatrix<f64>,
    noise: &[f64],
) -> Marginals {
    let (t_n, k_b) = basis.shape();
    let n = w.len() / k_b;
    let mut mu = DMatrix::zeros(t_n, n);
    let mut sigma = DMatrix::zeros(t_n, n);
    for k in 0..n {
        let m = basis * w.rows(k * k_b, k_b);
        let c = cov.view((k * k_b, k * k_b), (k_b, k_b));
        for t in 0..t_n {
            mu[(t, k)] = m[t];
            let phi = basis.row(t);
            sigma[(t, k)] = ((phi * c * phi.transpose())[0] + noise[k]).sqrt();
        }
    }
    Marginals::new(mu, sigma).unwrap()
}

/// Canonical correlations between the weights of dofs `a` and `b` under `cov`: the singular
/// values of L_a⁻¹ Σ_ab L_b⁻ᵀ (independent of the factors chosen, invariant under any
/// invertible map acting on each dof's weights separately).
fn canonical_correlations(cov: &DMatrix<f64>, k_b: usize, a: usize, b: usize) -> DVector<f64> {
    let block = |i: usize, j: usize| cov.view((i * k_b, j * k_b), (k_b, k_b)).into_owned();
    let la = block(a, a).cholesky().unwrap().unpack();
    let lb = block(b, b).cholesky().unwrap().unpack();
    let x = la.solve_lower_triangular(&block(a, b)).unwrap();
    let y = lb.solve_lower_triangular(&x.transpose()).unwrap();
    y.svd(false, false).singular_values
}

#[test]
fn refit_reproduces_reachable_targets() {
    let (n_steps, n_basis, n_dofs) = (30, 8, 2);
    let b = basis(n_steps, n_basis);
    let n_w = n_basis * n_dofs;
    let w_true = DVector::from_fn(n_w, |i, _| (i as f64 * 0.7).cos());
    let cov_true = spd(n_w, 0.37, 0.02);
    let noise = [1e-4, 2e-4];
    let targets = marginals_of(&b, &w_true, &cov_true, &noise);
    let w0 = DVector::from_fn(n_w, |i, _| (i as f64 * 0.3).sin());
    let cov0 = spd(n_w, 0.11, 0.05);
    let problem = problem_of(&b, &w0, &cov0, &noise, &targets);
    // The pure fit (no KL term) reproduces targets that a ProMP has.
    let mut opts = RefitOptions {
        kl_weight: 0.0,
        ..RefitOptions::default()
    };
    opts.lbfgs.max_iters = 3000;
    let r = refit(&problem, &opts).unwrap();
    assert!(r.mean_residual_max < tol::MEAN, "{r:?}");
    assert!(r.sigma_residual_rel_max < tol::SIGMA_REL, "{r:?}");
    assert_eq!(r.targets_raised, 0);
    // The default (with the small KL term) stays within 1 %.
    let default = refit(&problem, &RefitOptions::default()).unwrap();
    assert!(default.sigma_residual_rel_max < 0.01, "{default:?}");
    // Σ_w* is a covariance: symmetric positive definite.
    assert!((&r.w_cov - r.w_cov.transpose()).amax() == 0.0);
    assert!(r.w_cov.clone().cholesky().is_some());
    // The independent check: recompute the marginals of the result.
    let back = marginals_of(&b, &r.w_mean, &r.w_cov, &noise);
    for t in 0..n_steps {
        for k in 0..n_dofs {
            let rel = (back.sigma[(t, k)] - targets.sigma[(t, k)]).abs() / targets.sigma[(t, k)];
            assert!(rel < tol::SIGMA_REL, "step {t} dof {k}: {rel}");
        }
    }
}

#[test]
fn refit_of_the_priors_own_marginals_returns_the_prior() {
    let b = basis(20, 6);
    let w0 = DVector::from_fn(12, |i, _| i as f64 * 0.1);
    let cov0 = spd(12, 0.23, 0.1);
    let targets = marginals_of(&b, &w0, &cov0, &[1e-6, 0.0]);
    let r = default_refit(&b, &w0, &cov0, &[1e-6, 0.0], &targets);
    assert!((&r.w_mean - &w0).amax() < 1e-9);
    assert!(
        (&r.w_cov - &cov0).amax() <= tol::UNCHANGED * cov0.amax(),
        "{:e}",
        (&r.w_cov - &cov0).amax()
    );
    assert!(r.sigma_residual_rel_max < 1e-9, "{r:?}");
}

#[test]
fn refit_keeps_the_priors_cross_dof_correlation() {
    // Two dofs whose weights move together (dof 1 = 0.8 · dof 0 + independent spread): a
    // redundant arm's joints reaching one end point.
    let (n_steps, n_basis) = (30, 8);
    let b = basis(n_steps, n_basis);
    let s = spd(n_basis, 0.29, 0.02);
    let mut cov0 = DMatrix::zeros(2 * n_basis, 2 * n_basis);
    cov0.view_mut((0, 0), (n_basis, n_basis)).copy_from(&s);
    cov0.view_mut((0, n_basis), (n_basis, n_basis))
        .copy_from(&(&s * 0.8));
    cov0.view_mut((n_basis, 0), (n_basis, n_basis))
        .copy_from(&(&s * 0.8));
    cov0.view_mut((n_basis, n_basis), (n_basis, n_basis))
        .copy_from(&(&s * 0.64 + spd(n_basis, 0.53, 0.002)));
    let w0 = DVector::zeros(2 * n_basis);
    let noise = [1e-6, 1e-6];
    let prior = marginals_of(&b, &w0, &cov0, &noise);
    // Optimisation 1 narrowed steps 10–14 by 40 % in both dofs and moved their means.
    let mut targets = prior.clone();
    for t in 10..15 {
        for k in 0..2 {
            targets.sigma[(t, k)] *= 0.6;
            targets.mu[(t, k)] += 0.05;
        }
    }
    let r = default_refit(&b, &w0, &cov0, &noise, &targets);
    assert!(r.w_cov.clone().cholesky().is_some());
    let before = canonical_correlations(&cov0, n_basis, 0, 1);
    let after = canonical_correlations(&r.w_cov, n_basis, 0, 1);
    assert!(before.max() > 0.9, "{before}");
    assert!(
        (&after - &before).amax() < tol::CANONICAL,
        "{before} vs {after}"
    );
    // And per step: the joint correlation of q_t,0 and q_t,1 stays high where the prior's is
    // (a refit without the cross-dof blocks would make it 0).
    for t in 0..n_steps {
        let phi = b.row(t);
        let c = |i: usize, j: usize| {
            (phi * r.w_cov.view((i * n_basis, j * n_basis), (n_basis, n_basis)) * phi.transpose())
                [0]
        };
        let c0 = |i: usize, j: usize| {
            (phi * cov0.view((i * n_basis, j * n_basis), (n_basis, n_basis)) * phi.transpose())[0]
        };
        let rho = c(0, 1) / (c(0, 0) * c(1, 1)).sqrt();
        let rho0 = c0(0, 1) / (c0(0, 0) * c0(1, 1)).sqrt();
        assert!(rho > 0.9 * rho0, "step {t}: {rho} vs prior {rho0}");
    }
}

/// A two-dof prior of rank 3 plus a 1e-8 floor, as a ProMP learned from 4 demonstrations: zero
/// mean, `2 · n_basis` weights.
fn rank3_prior(n_basis: usize) -> (DVector<f64>, DMatrix<f64>) {
    let u = DMatrix::from_fn(2 * n_basis, 3, |i, j| {
        ((i * 7 + j * 13) as f64 * 0.21).sin() * 0.1
    });
    let cov0 = &u * u.transpose() + DMatrix::identity(2 * n_basis, 2 * n_basis) * 1e-8;
    (DVector::zeros(2 * n_basis), cov0)
}

#[test]
fn refit_is_positive_definite_for_targets_below_the_noise_and_with_no_noise() {
    let (n_steps, n_basis) = (30, 35);
    let b = basis(n_steps, n_basis);
    let (w0, cov0) = rank3_prior(n_basis);
    for noise in [[1e-8, 1e-8], [0.0, 0.0]] {
        let prior = marginals_of(&b, &w0, &cov0, &noise);
        let mut targets = prior.clone();
        for k in 0..2 {
            // The last step asked 10⁴ times narrower (below σ_n), others halved.
            targets.sigma[(n_steps - 1, k)] *= 1e-4;
            for t in 5..25 {
                targets.sigma[(t, k)] *= 0.5;
            }
        }
        let r = default_refit(&b, &w0, &cov0, &noise, &targets);
        assert!(r.w_cov.clone().cholesky().is_some(), "noise {noise:?}");
        assert!(r.targets_raised >= 2, "{r:?}");
        assert!(r.w_cov.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn refit_keeps_the_range_optimisation_1_kept_on_a_robot_segment() {
    // Shipped with the repository: a missing file is a failure, not a skip.
    assert!(
        segment::scene_path().exists(),
        "scenes/three_obstacles.toml is missing"
    );
    let (promp, task) = segment::segment(0.0);
    let (initial, sets) = segment::prior_and_sets(&promp, &task);
    let step_constraints = segment::uniform(&sets, task.alpha);
    // Optimisation 1 on every feature step (the end waypoint and the links passing the
    // obstacles), as Algorithm 1 runs it.
    let opt1 =
        optimize_marginals(&initial, &step_constraints, &Algorithm1Options::default()).unwrap();
    let chosen = &opt1.feature_steps;
    let targets = opt1.marginals.clone();
    let (out, fit) = refit_promp(&promp, &targets, &RefitOptions::default()).unwrap();
    assert!(out.w_cov().clone().cholesky().is_some());
    let before = range_kept(&initial, &targets).unwrap();
    let after = range_kept(&initial, &initial_marginals(&out).unwrap()).unwrap();
    eprintln!(
        "steps {chosen:?}: range kept {before:.4} before the refit, {after:.4} after; largest \
         relative σ residual {:.3} (reachable targets), {} targets raised to the noise floor",
        fit.sigma_residual_rel_max_reachable, fit.targets_raised
    );
    // The refit loses less range than Optimisation 1 itself removed (the refit this replaced
    // lost 0.67 on the whole segment, 0.80 → 0.13, against Optimisation 1's 0.20). It cannot
    // lose none: see the module notes of `optimize::refit` on the prior's rank.
    assert!(
        after >= before - (1.0 - before),
        "range kept {before} before, {after} after"
    );
}

#[test]
fn a_weight_on_variances_above_their_targets_reaches_a_changed_step_closer_and_stays_positive_definite()
 {
    // The rank-3 prior; one step's σ asked to halve, the others kept.
    let (n_steps, n_basis) = (30, 35);
    let b = basis(n_steps, n_basis);
    let (w0, cov0) = rank3_prior(n_basis);
    let noise = [1e-8, 1e-8];
    let prior = marginals_of(&b, &w0, &cov0, &noise);
    let mut targets = prior.clone();
    let changed = 14;
    for k in 0..2 {
        targets.sigma[(changed, k)] *= 0.5;
    }
    let problem = problem_of(&b, &w0, &cov0, &noise, &targets);
    let fit = |w: f64| {
        let opts = RefitOptions {
            above_weight: w,
            ..RefitOptions::default()
        };
        let r = refit(&problem, &opts).unwrap();
        let m = marginals_of(&b, &r.w_mean, &r.w_cov, &noise);
        // Positive definite by construction: the factor's diagonal is positive, Σ_w* = M Mᵀ.
        let f = &r.w_cov_factor;
        assert!((0..f.nrows()).all(|i| f[(i, i)] > 0.0), "w₊ = {w}");
        assert!(((f * f.transpose()) - &r.w_cov).amax() <= 1e-12 * r.w_cov.amax());
        assert!(r.w_cov.clone().cholesky().is_some(), "w₊ = {w}");
        // Log-σ distance to the changed step's target, summed over the dofs.
        (0..2)
            .map(|k| (m.sigma[(changed, k)] / targets.sigma[(changed, k)]).ln())
            .sum::<f64>()
    };
    let sym = fit(1.0);
    let weighted = fit(4.0);
    // Both fall short (above the target), the weighted fit by less.
    assert!(sym > 0.0 && weighted > 0.0, "{sym} {weighted}");
    assert!(weighted < 0.8 * sym, "symmetric {sym}, w₊ = 4: {weighted}");
}
