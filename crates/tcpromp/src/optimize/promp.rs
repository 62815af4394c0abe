//! The thin adapter between Algorithm 1 and the [`ProMp`] type: initial marginals from a ProMP,
//! and Optimisation 2 (the refit) back into a ProMP.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (μ_w⁰, Σ_w⁰) | `promp` | the initial ProMP |
//! | (μ_t⁰, σ_t⁰) | [`initial_marginals`] | its per-step marginals at its own T steps |
//! | (μ_w*, Σ_w*) | [`refit_promp`] | the optimised ProMP |

use super::Marginals;
use super::refit::{RefitOptions, RefitProblem, RefitResult, refit_with_factor};
use crate::Result;
use crate::promp::{ProMp, ProMpParts};
use nalgebra::DMatrix;

/// The per-step marginals (μ_t⁰, σ_t⁰) of `promp` at its own T steps, `n_steps × n_dofs`.
///
/// # Errors
/// [`crate::Error::InvalidInput`] when some σ_t is zero (a ProMP without variance).
pub fn initial_marginals(promp: &ProMp) -> Result<Marginals> {
    let m = promp.marginals();
    let (t_n, n) = (m.n_steps(), promp.n_dofs());
    Marginals::new(
        DMatrix::from_fn(t_n, n, |t, k| m.mu[t][k]),
        DMatrix::from_fn(t_n, n, |t, k| m.sigma[t][k]),
    )
}

/// Optimisation 2 on a ProMP: refits (μ_w, Σ_w) to `targets` (the ProMP's observation noise is
/// kept and accounted for) and returns the optimised ProMP with the fit's residuals.
///
/// # Errors
/// As [`super::refit::refit`], and [`crate::Error::DimensionMismatch`] when `targets` does not have the
/// ProMP's steps and dofs.
pub fn refit_promp(
    promp: &ProMp,
    targets: &Marginals,
    opts: &RefitOptions,
) -> Result<(ProMp, RefitResult)> {
    let basis = promp.basis().matrix(promp.n_steps());
    // The ProMP's own factor: a refitted ProMP (the re-detection passes' next prior) need not
    // survive a new Cholesky of its Σ_w in rounding.
    let r = refit_with_factor(
        &RefitProblem {
            basis: &basis,
            w_mean0: promp.w_mean(),
            w_cov0: promp.w_cov(),
            noise_var: promp.noise_var(),
            targets,
        },
        Some(promp.w_cov_factor()),
        opts,
    )?;
    // Built from the refit's Cholesky factor: positive definite by construction, no
    // refactorisation (the refit module notes).
    let parts = ProMpParts {
        w_mean: r.w_mean.clone(),
        ..promp.parts()
    };
    let out = ProMp::from_factor(parts, r.w_cov_factor.clone())?;
    Ok((out, r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::promp::Basis;
    use nalgebra::DVector;

    #[test]
    fn refit_of_the_prior_marginals_returns_the_prior_marginals() {
        let basis = Basis::new(6, 0.7).unwrap();
        let n_w = 12;
        let w_cov = DMatrix::from_fn(n_w, n_w, |i, j| {
            if i == j {
                0.02
            } else {
                0.004 / (1.0 + (i as f64 - j as f64).abs())
            }
        });
        let parts = ProMpParts {
            basis,
            dof_names: vec!["a".into(), "b".into()],
            n_steps: 20,
            w_mean: DVector::from_fn(n_w, |i, _| (i as f64 * 0.4).sin()),
            noise_var: vec![1e-5, 2e-5],
            n_demos: 0,
        };
        let promp = ProMp::new(parts, w_cov).unwrap();
        let m0 = initial_marginals(&promp).unwrap();
        let (out, r) = refit_promp(&promp, &m0, &RefitOptions::default()).unwrap();
        assert!(r.mean_residual_max < 1e-9, "{r:?}");
        assert!(r.sigma_residual_rel_max < 1e-6, "{r:?}");
        let m1 = initial_marginals(&out).unwrap();
        assert!((m1.sigma - m0.sigma).amax() < 1e-6);
    }
}
