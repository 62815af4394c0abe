//! One dof's covariance block by virtual conditioning ([`super::CovarianceFit::Conditioning`]):
//! the covariance closest to the prior block in KL whose marginal variances are at most the
//! targets.
//!
//! min_Σ KL(N(0, Σ) ‖ N(0, Σ⁰)) subject to ψ_tᵀ Σ ψ_t ≤ τ_t (every step t) is convex; its
//! stationarity condition ½ (Σ⁰⁻¹ − Σ⁻¹) + Σ_t ν_t ψ_t ψ_tᵀ = 0 with ν_t ≥ 0 says
//! Σ⁻¹ = Σ⁰⁻¹ + Σ_t w_t ψ_t ψ_tᵀ, w_t = 2ν_t: the posterior of the prior block conditioned on
//! one virtual observation per step with precision w_t (none where w_t = 0), the ProMP's own
//! conditioning operation. Complementary slackness: a step with w_t > 0 meets its target
//! exactly, one with w_t = 0 keeps a variance at or below it. A step whose variance
//! Optimisation 1 lowered gets exactly that variance in one refit, but its neighbours shrink
//! with it (the prior's steps are strongly correlated), which costs range
//! ([`super::CovarianceFit`] has the measurements).
//!
//! The dual is solved by exact coordinate ascent (Gauss–Seidel on the w_t with w_t ≥ 0): in
//! whitened coordinates B = Ψ L (L Lᵀ = Σ⁰), the noise-free covariance of the steps is
//! S = B (I + Bᵀ W B)⁻¹ Bᵀ, and raising w_t by Δ changes it by the rank-one update
//! S ← S − Δ s_t s_tᵀ / (1 + Δ S_tt), which sets S_tt to τ_t for Δ = 1/τ_t − 1/S_tt. The factor:
//! Σ = L C Cᵀ Lᵀ with C Cᵀ = (I + Bᵀ W B)⁻¹; C = U⁻¹ for the lower-triangular U with
//! Uᵀ U = I + Bᵀ W B = Jᵀ J, J = [I; W^½ B], from a QR of J with its columns reversed (so U is
//! lower, not upper, triangular), never from a Cholesky of a product.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | B = Ψ L | `b` | whitened basis of the dof, `n_steps × n_basis` |
//! | τ_t | `target` | noise-free target variance (raised where unreachable) |
//! | w_t | `w` | precision of the virtual observation at step t, ≥ 0 |
//! | S | `s` | noise-free covariance of the steps, `n_steps × n_steps` |
//! | U, C = U⁻¹ | `u`, `c` | Uᵀ U = I + Bᵀ W B, C Cᵀ the block in the prior's coordinates |

use super::*;

/// Relative tolerance of the coordinate ascent: every step with w_t > 0 has |S_tt/τ_t − 1| and
/// every other one max(S_tt/τ_t − 1, 0) at most this.
pub const CONDITION_TOL: f64 = 1e-9;

/// Bound on sweeps of the coordinate ascent (each sweep visits every step once).
pub const CONDITION_MAX_SWEEPS: usize = 2000;

/// S = G − G W^½ (I + W^½ G W^½)⁻¹ W^½ G, recomputed from scratch (the rank-one updates of a
/// sweep accumulate rounding).
fn posterior(g: &DMatrix<f64>, w: &[f64]) -> DMatrix<f64> {
    let n = g.nrows();
    let root: Vec<f64> = w.iter().map(|v| v.sqrt()).collect();
    let gw = DMatrix::from_fn(n, n, |i, j| g[(i, j)] * root[j]);
    let mut inner = DMatrix::from_fn(n, n, |i, j| root[i] * gw[(i, j)]);
    for i in 0..n {
        inner[(i, i)] += 1.0;
    }
    let inner = (&inner + inner.transpose()) * 0.5;
    // Eigenvalues ≥ 1: the factor exists in rounding; should it not, keep the updated S.
    match inner.cholesky() {
        Some(chol) => {
            let x = chol.solve(&gw.transpose());
            let s = g - &gw * x;
            (&s + s.transpose()) * 0.5
        }
        None => g.clone(),
    }
}

/// Largest relative violation of the optimality conditions (module header, [`CONDITION_TOL`]).
fn violation(s: &DMatrix<f64>, w: &[f64], target: &[f64]) -> f64 {
    (0..w.len())
        .map(|t| {
            let r = s[(t, t)] / target[t] - 1.0;
            if w[t] > 0.0 { r.abs() } else { r.max(0.0) }
        })
        .fold(0.0, f64::max)
}

/// The lower-triangular U with a positive diagonal and Uᵀ U = Jᵀ J, from a QR of J with its
/// columns reversed: J E = Q R gives Jᵀ J = (E R E)ᵀ (E R E), and E R E is lower triangular.
fn reverse_factor(j: &DMatrix<f64>) -> DMatrix<f64> {
    let n = j.ncols();
    let je = DMatrix::from_fn(j.nrows(), n, |r, c| j[(r, n - 1 - c)]);
    let r = je.qr().r();
    let mut u = DMatrix::from_fn(n, n, |a, b| r[(n - 1 - a, n - 1 - b)]);
    for a in 0..n {
        if u[(a, a)] < 0.0 {
            u.row_mut(a).neg_mut();
        }
    }
    u
}

/// The lower-triangular factor C (C Cᵀ = the conditioned block in the prior's coordinates,
/// module header) for `sigma_target`, with the number of sweeps, the status and the number of
/// raised targets.
pub(super) fn condition_factor(block: Block, opts: &RefitOptions) -> Result<Factor> {
    let Block {
        b,
        noise,
        sigma_target,
        k,
    } = block;
    let (n_steps, n) = b.shape();
    let g = b * b.transpose();
    let mut raised = 0;
    let target: Vec<f64> = (0..n_steps)
        .map(|t| {
            // The same floors as the block fit, on the noise-free variance.
            let floor = (noise * opts.noise_margin).max(opts.max_shrink * g[(t, t)]);
            let s2 = sigma_target[t] * sigma_target[t] - noise;
            if s2 < floor {
                raised += 1;
                floor
            } else {
                s2
            }
        })
        .collect();
    let mut w = vec![0.0; n_steps];
    let mut s = g.clone();
    let mut sweeps = 0;
    let mut status = LbfgsStatus::MaxIters;
    while sweeps < CONDITION_MAX_SWEEPS {
        if violation(&s, &w, &target) <= CONDITION_TOL {
            status = LbfgsStatus::Converged;
            break;
        }
        sweeps += 1;
        for t in 0..n_steps {
            let v = s[(t, t)];
            if v.is_nan() || v <= 0.0 {
                continue;
            }
            let new = (w[t] + 1.0 / target[t] - 1.0 / v).max(0.0);
            let delta = new - w[t];
            if delta == 0.0 {
                continue;
            }
            w[t] = new;
            let col = s.column(t).into_owned();
            s.ger(-delta / (1.0 + delta * v), &col, &col, 1.0);
        }
        s = posterior(&g, &w);
    }
    let mut j = DMatrix::zeros(n + n_steps, n);
    for a in 0..n {
        j[(a, a)] = 1.0;
    }
    for t in 0..n_steps {
        let root = w[t].sqrt();
        for a in 0..n {
            j[(n + t, a)] = root * b[(t, a)];
        }
    }
    let u = reverse_factor(&j);
    let mut c = DMatrix::identity(n, n);
    if !u.solve_lower_triangular_mut(&mut c) {
        return Err(Error::NotPositiveDefinite {
            what: format!("the conditioned block {k} of the weight covariance Σ_w*"),
            reason: "its precision factor has a zero diagonal entry".into(),
        });
    }
    c.fill_upper_triangle(0.0, 1);
    Ok(Factor {
        c,
        iterations: sweeps,
        status,
        raised,
    })
}

#[cfg(test)]
mod tests {
    use super::super::block::fit_block;
    use super::*;

    #[test]
    fn conditioning_meets_lowered_targets_and_only_shrinks_the_rest() {
        let basis = DMatrix::from_fn(12, 14, |t, i| {
            (-(t as f64 / 11.0 - i as f64 / 13.0).powi(2) * 60.0).exp()
        });
        // A rank-3 prior plus a small floor, like a block learned from few demonstrations.
        let a = DMatrix::from_fn(14, 3, |i, j| ((i * (j + 2)) as f64 * 0.37).sin());
        let cov = &a * a.transpose() * 0.01 + DMatrix::identity(14, 14) * 1e-6;
        let l = cov.cholesky().unwrap().unpack();
        let noise = 1e-7;
        let b = &basis * &l;
        let prior: Vec<f64> = (0..12)
            .map(|t| (b.row(t).norm_squared() + noise).sqrt())
            .collect();
        // Steps 4–6 asked to shrink to 40 %, 70 %, 50 % of σ; the others keep theirs.
        let mut target = prior.clone();
        for (t, f) in [(4, 0.4), (5, 0.7), (6, 0.5)] {
            target[t] *= f;
        }
        let opts = RefitOptions {
            covariance: CovarianceFit::Conditioning,
            ..RefitOptions::default()
        };
        let r = fit_block(&basis, l.clone(), noise, &target, &opts, 0).unwrap();
        assert_eq!(r.status, LbfgsStatus::Converged, "{} sweeps", r.iterations);
        let cov = &r.lc * r.lc.transpose();
        let sigma =
            |t: usize| ((basis.row(t) * &cov * basis.row(t).transpose())[(0, 0)] + noise).sqrt();
        for (t, target_t) in target.iter().enumerate() {
            // At most the target everywhere (the unchanged steps: at most the prior).
            assert!(
                sigma(t) <= target_t * (1.0 + 1e-8),
                "step {t}: {} > {}",
                sigma(t),
                target[t]
            );
        }
        // The largest shrink is met exactly (no neighbour's observation pulls it further).
        assert!(
            (sigma(4) / target[4] - 1.0).abs() < 1e-7,
            "{} vs {}",
            sigma(4),
            target[4]
        );
        // The factor is lower triangular with a positive diagonal.
        for i in 0..14 {
            assert!(r.lc[(i, i)] > 0.0);
            assert!((i + 1..14).all(|j| r.lc[(i, j)].abs() == 0.0));
        }
        // Unchanged targets: the prior itself, without a sweep.
        let same = fit_block(&basis, l.clone(), noise, &prior, &opts, 0).unwrap();
        assert_eq!(same.iterations, 0);
        assert!((&same.lc - &l).amax() < 1e-12 * l.amax());
    }

    #[test]
    fn reverse_factor_is_lower_and_reproduces_the_gram_matrix() {
        let j = DMatrix::from_fn(9, 4, |r, c| ((r * 5 + c * 3) % 7) as f64 - 2.5);
        let u = reverse_factor(&j);
        for a in 0..4 {
            assert!(u[(a, a)] > 0.0);
            for c in a + 1..4 {
                assert!(u[(a, c)].abs() < 1e-12, "({a}, {c}): {}", u[(a, c)]);
            }
        }
        let gram = j.transpose() * &j;
        assert!((u.transpose() * &u - &gram).amax() < 1e-10 * gram.amax());
    }
}
