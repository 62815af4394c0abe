//! The optimiser loop of ref. \[22\]: L-BFGS on the loss for fixed multipliers, then the
//! multiplicative multiplier update, for at most the configured rounds.

use super::loss::Loss;
use super::{
    CpOptions, CpProblem, CpResult, CpStatus, CpStopRule, OFFICIAL_CONST_TOL,
    OFFICIAL_F_IMPROVED_TOL, prior, validate,
};
use nalgebra::{DMatrix, DVector};
use tcpromp::optimize::kl::kl_gaussian;
use tcpromp::optimize::lbfgs::{self, LbfgsStatus};
use tcpromp::optimize::refit::{pack_cholesky, unpack_cholesky};

/// Runs ref. \[22\]'s constrained-ProMP optimisation from the initial ProMP.
///
/// # Errors
/// Inconsistent sizes, or a prior covariance without Cholesky factor. Not reaching
/// feasibility is reported in [`CpResult::status`].
pub fn optimize(problem: &CpProblem<'_>, opts: &CpOptions) -> crate::Result<CpResult> {
    let (n_w, _) = validate(problem)?;
    let (cov0_inv, log_det0, l0) = prior(problem)?;
    let mut x: Vec<f64> = problem
        .w_mean0
        .iter()
        .copied()
        .chain(pack_cholesky(&l0))
        .collect();
    let mut lambda: Vec<Vec<f64>> = problem
        .steps
        .iter()
        .map(|s| vec![opts.lambda0; s.n_constraints()])
        .collect();
    let (mut rounds, mut iterations, mut evaluations) = (0, 0, 0);
    let mut lbfgs_status = Vec::new();
    let mut g = Vec::new();
    let mut status = CpStatus::Infeasible;
    for _ in 0..opts.max_rounds {
        rounds += 1;
        let loss = Loss::new(problem, opts, &lambda, cov0_inv.clone(), log_det0);
        let res = lbfgs::minimize(&loss, &x, &opts.lbfgs);
        iterations += res.iterations;
        evaluations += res.evaluations;
        lbfgs_status.push(res.status);
        if res.value.is_finite() {
            x = res.x;
        }
        let (_, gs) = loss.evaluate(&x, None);
        evaluations += 1;
        g = gs;
        // The loss's rise by the update, Σ (λ′ − λ) g, and Σ λ′ g (the official stop rule).
        let (mut rise, mut weighted) = (0.0, 0.0);
        for (lt, gt) in lambda.iter_mut().zip(&g) {
            for (l, gv) in lt.iter_mut().zip(gt) {
                let new = *l * (opts.lr * gv).exp();
                rise += (new - *l) * gv;
                weighted += new * gv;
                *l = new;
            }
        }
        let feasible = g.iter().flatten().all(|v| *v <= 0.0);
        status = if feasible {
            CpStatus::Feasible
        } else {
            CpStatus::Infeasible
        };
        let stop = match opts.stop {
            CpStopRule::AllFeasible => feasible,
            CpStopRule::OfficialCode => {
                res.status == LbfgsStatus::Converged
                    && rise < OFFICIAL_F_IMPROVED_TOL
                    && weighted < OFFICIAL_CONST_TOL
            }
        };
        if stop {
            break;
        }
    }
    let w_mean = DVector::from_column_slice(&x[..n_w]);
    let mut l = DMatrix::zeros(n_w, n_w);
    unpack_cholesky(&x[n_w..], n_w, &mut l);
    let w_cov = &l * l.transpose();
    let kl = kl_gaussian(&w_mean, &w_cov, problem.w_mean0, problem.w_cov0)?;
    Ok(CpResult {
        w_mean,
        w_cov,
        w_cov_factor: l,
        status,
        rounds,
        iterations,
        evaluations,
        lbfgs_status,
        g,
        lambda,
        kl,
        optimized_parameters: n_w + n_w * (n_w + 1) / 2,
    })
}
