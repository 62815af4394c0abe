//! Kullback–Leibler divergences of Gaussians: the univariate one of Optimisation 1 (paper Eq. (4))
//! with its gradient in (μ, log σ), and the full one between weight distributions that reports
//! how far an optimised ProMP moved from its prior.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | μ, σ | `mu`, `sigma` | the optimised univariate Gaussian |
//! | μ⁰, σ⁰ | `mu0`, `sigma0` | the prior (initial marginal) |
//! | s = log σ | `log_sigma` | the parametrisation the optimiser sees |
//! | m, V | `mean`, `cov` | full Gaussian (weights) |

use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};

/// KL(N(μ, σ²) ‖ N(μ⁰, σ⁰²)) = ln(σ⁰/σ) + (σ² + (μ − μ⁰)²)/(2σ⁰²) − ½.
pub fn kl_univariate(mu: f64, sigma: f64, mu0: f64, sigma0: f64) -> f64 {
    let var0 = sigma0 * sigma0;
    let d = mu - mu0;
    (sigma0 / sigma).ln() + (sigma * sigma + d * d) / (2.0 * var0) - 0.5
}

/// Gradient of [`kl_univariate`] in (μ, s = log σ): (∂/∂μ, ∂/∂s) = ((μ − μ⁰)/σ⁰², σ²/σ⁰² − 1).
pub fn kl_univariate_gradient(mu: f64, sigma: f64, mu0: f64, sigma0: f64) -> (f64, f64) {
    let var0 = sigma0 * sigma0;
    ((mu - mu0) / var0, sigma * sigma / var0 - 1.0)
}

/// KL(N(m, V) ‖ N(m⁰, V⁰)) = ½ [tr(V⁰⁻¹V) + (m⁰ − m)ᵀV⁰⁻¹(m⁰ − m) − n + ln det V⁰ − ln det V],
/// computed through Cholesky factors.
///
/// # Errors
/// [`Error::DimensionMismatch`] when the sizes differ, [`Error::NotPositiveDefinite`] when either
/// covariance has no Cholesky factor.
pub fn kl_gaussian(
    mean: &DVector<f64>,
    cov: &DMatrix<f64>,
    mean0: &DVector<f64>,
    cov0: &DMatrix<f64>,
) -> Result<f64> {
    let n = mean0.len();
    for (what, found) in [
        ("mean", mean.len()),
        ("covariance rows", cov.nrows()),
        ("covariance columns", cov.ncols()),
        ("prior covariance rows", cov0.nrows()),
        ("prior covariance columns", cov0.ncols()),
    ] {
        if found != n {
            return Err(Error::DimensionMismatch {
                what: what.to_string(),
                expected: n,
                found,
            });
        }
    }
    let not_pd = |what: &str| Error::NotPositiveDefinite {
        what: what.to_string(),
        reason: "no Cholesky factor; regularise it (add a small multiple of the identity)".into(),
    };
    let chol = cov.clone().cholesky().ok_or_else(|| not_pd("covariance"))?;
    let chol0 = cov0
        .clone()
        .cholesky()
        .ok_or_else(|| not_pd("prior covariance"))?;
    let log_det = |l: &DMatrix<f64>| 2.0 * l.diagonal().iter().map(|d| d.ln()).sum::<f64>();
    let trace = chol0.solve(cov).trace();
    let diff = mean0 - mean;
    let maha = diff.dot(&chol0.solve(&diff));
    Ok(0.5 * (trace + maha - n as f64 + log_det(&chol0.l()) - log_det(&chol.l())))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn full_kl_of_diagonal_gaussians_is_the_sum_of_univariate_ones() {
        let m = DVector::from_vec(vec![0.3, -1.0]);
        let m0 = DVector::from_vec(vec![0.0, 0.5]);
        let v = DMatrix::from_diagonal(&DVector::from_vec(vec![0.04, 0.2]));
        let v0 = DMatrix::from_diagonal(&DVector::from_vec(vec![0.09, 0.5]));
        let full = kl_gaussian(&m, &v, &m0, &v0).unwrap();
        let sum = kl_univariate(0.3, 0.2, 0.0, 0.3)
            + kl_univariate(-1.0, 0.2f64.sqrt(), 0.5, 0.5f64.sqrt());
        assert!((full - sum).abs() < 1e-12, "{full} vs {sum}");
    }

    #[test]
    fn full_kl_rejects_mismatched_sizes() {
        let m = DVector::zeros(2);
        let v = DMatrix::identity(3, 3);
        assert!(kl_gaussian(&m, &v, &m, &DMatrix::identity(2, 2)).is_err());
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_216),
            ..ProptestConfig::default()
        })]
        #[test]
        fn kl_is_nonnegative_and_zero_at_the_prior(
            mu in -3.0f64..3.0, s in 0.05f64..2.0, mu0 in -3.0f64..3.0, s0 in 0.05f64..2.0
        ) {
            prop_assert!(kl_univariate(mu, s, mu0, s0) >= -1e-15);
            prop_assert!(kl_univariate(mu0, s0, mu0, s0).abs() < 1e-15);
        }

        #[test]
        fn kl_gradient_matches_central_differences(
            mu in -3.0f64..3.0, s in 0.05f64..2.0, mu0 in -3.0f64..3.0, s0 in 0.05f64..2.0
        ) {
            let h = 1e-6;
            let ls = s.ln();
            let f = |m: f64, l: f64| kl_univariate(m, l.exp(), mu0, s0);
            let (gm, gs) = kl_univariate_gradient(mu, s, mu0, s0);
            let fm = (f(mu + h, ls) - f(mu - h, ls)) / (2.0 * h);
            let fs = (f(mu, ls + h) - f(mu, ls - h)) / (2.0 * h);
            prop_assert!((gm - fm).abs() < 1e-5 * (1.0 + gm.abs()), "{gm} vs {fm}");
            prop_assert!((gs - fs).abs() < 1e-5 * (1.0 + gs.abs()), "{gs} vs {fs}");
        }
    }
}
