//! Optimisation 2 of Algorithm 1: the weight distribution (μ_w*, Σ_w*) refitted to the optimised
//! per-step marginals (μ_t*, σ_t*) (paper §2.2.1 end, §2.3; method.md §6).
//!
//! **Means**: per dof, the least-squares solution closest to the prior,
//! μ_w,k* = μ_w,k⁰ + Ψ⁺ (μ_k* − Ψ μ_w,k⁰) (Ψ⁺ the pseudo-inverse). With K ≥ T basis functions and
//! Ψ of full row rank (K = 35, T = 30: singular values 0.39…0.93) the fit is exact at every step,
//! so the steps Optimisation 1 did not touch keep their means.
//!
//! **Covariance**: only the dof-diagonal blocks Σ_kk (K × K) determine the marginal variances
//! σ_{t,k}² = ψ_tᵀ Σ_kk ψ_t + σ_n,k². Each block is fitted on its own (the dofs in parallel):
//! Σ_kk = L_k C_k C_kᵀ L_kᵀ with L_k the Cholesky factor of the prior block and C_k lower
//! triangular (log-diagonal; C_k = I is the prior, so every parameter starts at scale 1),
//! minimising ½ Σ_t w_t r_t² + β KL(N(0, Σ_kk) ‖ N(0, Σ_kk⁰)) by L-BFGS, with log-σ residuals
//! r_t = ½ ln((ψ_tᵀ Σ_kk ψ_t + σ_n²) / σ_t*²) — relative, so the 10⁻¹⁰…10⁻³ rad² spread of the
//! targets does not condition the fit — and KL = ½ [|C_k|²_F − K − 2 Σ ln C_k,ii]. The weight
//! w_t is w₊ = [`RefitOptions::above_weight`] where the fitted variance is above its target
//! (r_t > 0) and 1 below (C¹ at r_t = 0): a variance below its target is safe for the chance
//! constraints and costs range, one above leaves an optimised step short or pushes an
//! unchanged one towards its constraints and into the next pass. w₊ = 1.5 (the default; the
//! task-space problems keep 1) cut Table 4's passes from 7.02 to 5.08 per problem at 0.003–0.006
//! less range kept per scenario ([`DEFAULT_ABOVE_WEIGHT`]); weighting the changed steps only
//! ([`RefitOptions::above_changed_only`]) loses the same range for fewer saved passes.
//! Why a compromise and not an exact fit: with N demonstrations a prior block has rank N − 1
//! plus the ε I floor; 30 independently changed variances are reachable only by inflating
//! variance along directions no demonstration moved in (measured on the robot segment problem:
//! the KL-closest exact fit has KL ≈ 10⁴ per dof). β sets the compromise.
//! Every stationary point of this objective is the prior block conditioned on one virtual
//! observation per step, of either sign (X⁻¹ = I + Bᵀ D B in the prior's coordinates;
//! `stationary.rs`), and [`CovarianceFit::Stationary`] solves over that T-parameter family by
//! Newton. On Table 4's blocks the optimum lies far out along an ill-conditioned valley that
//! neither solver reaches in its budget; the default L-BFGS at 100 iterations is the lower
//! objective at the cost, and 2000 iterations change the range kept by ≤ 0.001 on 7 of 8 probed
//! problems: the cap is not why a refit reaches about half of a step's change (BENCHMARKS.md,
//! session 9, `t4refit`). [`RefitResult::covariance_objective`] reports the objective reached.
//!
//! The cross-dof blocks are the prior's carried over by the block-diagonal map
//! A = diag(A_k), A_k = L_k C_k L_k⁻¹ (A_k Σ_kk⁰ A_kᵀ = Σ_kk*): Σ_w* = A Σ_w⁰ Aᵀ, assembled as the
//! Gram matrix M Mᵀ of M = A L⁰ (L⁰ the Cholesky factor of Σ_w⁰). M is itself a Cholesky factor
//! of Σ_w*: block row k of L⁰ is L_k Q_k, so M_k = (L_k C_k) Q_k with Q_k = L_k⁻¹ L⁰_k, a product
//! of lower-triangular matrices with positive diagonals; its diagonal, L_k,ii C_k,ii (L⁰_ii /
//! L_k,ii), is a product of positive numbers, exactly in rounding. The result returns M
//! ([`RefitResult::w_cov_factor`]) and the ProMP is built from it ([`crate::promp::ProMp::from_factor`]),
//! so Σ_w* is positive definite by construction and never factorised again, however badly it
//! is conditioned (a Cholesky of M Mᵀ can fail in rounding when a block shrinks by 10⁻⁶). The prior's whitened cross-dof coherence
//! L_k⁻¹ Σ_kj⁰ L_j⁻ᵀ is kept exactly (with the fitted blocks' factors L_k C_k): the correlations
//! of a redundant arm's joints survive the refit.
//!
//! Unreachable targets: no ProMP has σ_t < σ_n, so a target below √(1 + κ) σ_n is raised to it
//! (κ = [`RefitOptions::noise_margin`]), and no marginal variance is asked to shrink below
//! [`RefitOptions::max_shrink`] times the prior's. The raised targets are counted and the
//! residuals over the others reported separately.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | Ψ | `basis` | `n_steps × n_basis`, the same for every dof; block-diagonal over dofs |
//! | μ_w, Σ_w | `w_mean`, `w_cov` | weight mean (dof-major) and covariance |
//! | Σ_kk, Σ_kj | blocks of `w_cov` | dof-diagonal and cross-dof blocks |
//! | L_k | `chol` | Cholesky factor of the prior block Σ_kk⁰ |
//! | B_k = Ψ L_k | `b` | whitened basis of dof k |
//! | C_k | `c` | fitted lower-triangular factor in the prior block's coordinates |
//! | β | `kl_weight` | weight of the KL term of the block fit |
//! | w₊ | `above_weight` | weight of a residual whose variance is above its target |
//! | A_k | `lc` = L_k C_k | block map A_k = L_k C_k L_k⁻¹ carrying Σ_w⁰ to Σ_w* |
//! | L⁰, M = A L⁰ | `l0`, `m` | Cholesky factor of Σ_w⁰; Σ_w* = M Mᵀ |
//! | σ_n² | `noise_var` | observation-noise variance per dof, added to every marginal |
//! | μ_t*, σ_t* | `targets` | optimised marginals (Optimisation 1) |
//! | κ | `noise_margin` | targets are at least (1 + κ) σ_n² |
//! | d_t, X⁻¹ = I + Bᵀ D B | `stationary.rs` | the stationary family of the block fit |

use super::Marginals;
use super::lbfgs::{self, LbfgsMemory, LbfgsOptions, LbfgsStatus, LbfgsWorkspace, Objective};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

mod block;
mod condition;
mod stationary;

use block::{Block, Factor, fit_block, lower_factor, n_tri};
pub use block::{PROGRESS_WINDOW, pack_cholesky, pack_cholesky_gradient, unpack_cholesky};
pub use condition::{CONDITION_MAX_SWEEPS, CONDITION_TOL};
pub use stationary::STATIONARY_TOL;

/// The data of one refit.
pub struct RefitProblem<'a> {
    /// Basis matrix Ψ, `n_steps × n_basis`, shared by all dofs.
    pub basis: &'a DMatrix<f64>,
    /// Prior weight mean μ_w⁰, dof-major, length `n_dofs · n_basis`.
    pub w_mean0: &'a DVector<f64>,
    /// Prior weight covariance Σ_w⁰, square of the same size.
    pub w_cov0: &'a DMatrix<f64>,
    /// σ_n² per dof (zeros when the marginals carry no observation noise).
    pub noise_var: &'a [f64],
    /// The marginals to reproduce, `n_steps × n_dofs`.
    pub targets: &'a Marginals,
}

/// How each dof's covariance block is fitted to the target variances.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CovarianceFit {
    /// The block factor fit by L-BFGS (module header, "Covariance"): squared log-σ residuals
    /// plus β·KL, a compromise that reaches about half of a single step's change (the
    /// objective's, not the iteration cap's: module header).
    #[default]
    BlockLbfgs,
    /// The KL-closest block whose marginal variances are at most the targets: the prior block
    /// conditioned on one virtual observation per step whose target lowers its variance
    /// (`condition.rs`). Exact at those steps; every other step's variance can only shrink.
    Conditioning,
    /// The block fit's objective (as [`CovarianceFit::BlockLbfgs`]) solved to its optimum by
    /// Newton over the T-parameter family that holds every stationary point of it, the prior
    /// block conditioned on one virtual observation per step of either sign (`stationary.rs`);
    /// at most [`RefitOptions::newton_max_iters`] iterations.
    Stationary,
}

/// Budgets and weights of the covariance fit.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RefitOptions {
    /// Which covariance fit ([`CovarianceFit::BlockLbfgs`] by default).
    #[serde(default)]
    pub covariance: CovarianceFit,
    /// L-BFGS settings of each dof block's factor fit. On the robot segment problem (same
    /// targets) 100 iterations keep 0.7820 of the ranges, 300 keep 0.7831 (at 3× the time).
    pub lbfgs: LbfgsOptions,
    /// β of the term β·KL(N(0, Σ_kk) ‖ N(0, Σ_kk⁰)) beside the squared log-σ residuals. The
    /// targets are not reachable near the prior (see the module notes): the prior blocks have
    /// rank ≤ N − 1 plus a 1e-8 floor, and an exact fit inflates variance along directions no
    /// demonstration moved in (KL ≈ 10⁴); β picks the compromise. Range kept on the robot
    /// segment problem with the paper's multiplier loop as Optimisation 1 (0.8015 before the
    /// refit): β = 1e-2: 0.734, 1e-3: 0.751, 1e-4: 0.783,
    /// 1e-5: 0.791 with 300 L-BFGS iterations; below 1e-4 the fit converges more slowly
    /// (3e-5 with 100 iterations: 0.770).
    pub kl_weight: f64,
    /// κ: a target below √(1 + κ) σ_n (no ProMP reaches σ_n) is raised to it.
    pub noise_margin: f64,
    /// δ: no fitted (noise-free) marginal variance is asked below δ times the prior's, and each
    /// fitted block satisfies Σ_kk* ⪰ δ Σ_kk⁰ (its eigenvalues in the prior's coordinates are
    /// floored at δ); bounds the condition number of Σ_w*.
    pub max_shrink: f64,
    /// γ of the mean fit. 0 (the default): the minimum-change least squares of the module
    /// header. γ > 0: per dof, the residuals weighted by the targets' precisions 1/σ_t*² plus γ
    /// times the prior's Mahalanobis term, min Σ_t (ψ_tᵀw − μ_t*)²/σ_t*² +
    /// γ (w − w⁰)ᵀ(Σ_kk⁰)⁻¹(w − w⁰). With more steps than basis functions (the task-space
    /// problems: 101 steps, 10 functions) the plain fit follows a kinked target with large,
    /// oscillating weights far from the prior; the weighted fit keeps the weights near the prior
    /// and the narrow (constrained) steps near their targets.
    #[serde(default)]
    pub mean_prior_weight: f64,
    /// w₊ of the block fit (module header, "Covariance"): the weight of a squared log-σ residual
    /// whose fitted variance is above its target, 1 for one below. A variance below its target
    /// is safe for the chance constraints (it costs range), one above is not: at a changed step
    /// it leaves the optimised step short, at an unchanged one it can push the step out of its
    /// constraints and into the next pass. 1: the symmetric fit. [`CovarianceFit::Stationary`]
    /// solves the symmetric fit whatever this is.
    #[serde(default = "default_above_weight")]
    pub above_weight: f64,
    /// w₊ at the changed steps only (targets that differ from the prior's marginals), the
    /// unchanged ones symmetric.
    #[serde(default)]
    pub above_changed_only: bool,
    /// Bound on the Newton iterations of [`CovarianceFit::Stationary`] (each one a K × K and a
    /// T × T factorisation plus a line search).
    #[serde(default = "default_newton_max_iters")]
    pub newton_max_iters: usize,
    /// ρ of the block fit's progress rule ([`CovarianceFit::BlockLbfgs`]): every
    /// [`PROGRESS_WINDOW`] L-BFGS iterations a block's fit stops (`Converged`) when the last
    /// window lowered its objective by at most ρ times its whole decrease from the prior;
    /// otherwise it runs to [`LbfgsOptions::max_iters`]. 0 (the default): off. Off because
    /// stopping sooner costs passes and range: with the fit capped at 20 or 40 iterations
    /// instead of 100, 8 Table 4 problems (seed 7, configurations 0–1 of each scenario) took
    /// 6.50 or 6.12 passes instead of 5.12 and kept 0.019 or 0.007 less range (BENCHMARKS.md,
    /// session 11 `t4refit`); the rule itself was not run on Table 4.
    #[serde(default)]
    pub progress_tol: f64,
}

/// [`RefitOptions::newton_max_iters`]'s default.
pub const DEFAULT_NEWTON_MAX_ITERS: usize = 50;

/// [`RefitOptions::above_weight`]'s default (the robot path's; the task-space problems'
/// `task_space_refit` keeps the symmetric 1). On Table 4 (seed 7, all 120 problems) w₊ = 1.5
/// took 5.08 passes per problem instead of 7.02 and 982 evaluations instead of 1066 at the same
/// 119/120 verified, the range kept 0.0033–0.0059 lower per scenario; chosen on 32 of them
/// (8 per scenario) among 1, 1.5, 2 and 4 (2: 4.19 passes, range −0.012 on segment_1; 4: 3.06
/// passes, range −0.016). BENCHMARKS.md, session 10 `t4pass`.
pub const DEFAULT_ABOVE_WEIGHT: f64 = 1.5;

fn default_above_weight() -> f64 {
    DEFAULT_ABOVE_WEIGHT
}

fn default_newton_max_iters() -> usize {
    DEFAULT_NEWTON_MAX_ITERS
}

impl Default for RefitOptions {
    fn default() -> Self {
        Self {
            covariance: CovarianceFit::BlockLbfgs,
            lbfgs: LbfgsOptions {
                max_iters: 100,
                memory: 10,
                grad_tol: 1e-10,
                cost_tol: 1e-12,
            },
            kl_weight: 1e-4,
            noise_margin: 0.01,
            max_shrink: 1e-6,
            mean_prior_weight: 0.0,
            above_weight: DEFAULT_ABOVE_WEIGHT,
            above_changed_only: false,
            newton_max_iters: DEFAULT_NEWTON_MAX_ITERS,
            progress_tol: 0.0,
        }
    }
}

/// The refitted weight distribution and how well it reproduces its targets.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RefitResult {
    /// μ_w*, dof-major.
    pub w_mean: DVector<f64>,
    /// Σ_w* = A Σ_w⁰ Aᵀ = M Mᵀ (positive definite when Σ_w⁰ is).
    pub w_cov: DMatrix<f64>,
    /// M: the lower-triangular Cholesky factor of Σ_w* with a positive diagonal (module notes).
    /// Not written to reports (`w_cov` is).
    #[serde(skip)]
    pub w_cov_factor: DMatrix<f64>,
    /// max_{t,k} |ψ_tᵀ μ_w,k* − μ_{t,k}*|.
    pub mean_residual_max: f64,
    /// Root mean square of the same.
    pub mean_residual_rms: f64,
    /// max_{t,k} |σ_{t,k}(Σ_w*) − σ_{t,k}*|, over every target (raised ones included).
    pub sigma_residual_max: f64,
    /// max_{t,k} |σ_{t,k}(Σ_w*) − σ_{t,k}*| / σ_{t,k}*, over every target.
    pub sigma_residual_rel_max: f64,
    /// The same over the reachable targets only (those not raised to the noise floor).
    pub sigma_residual_rel_max_reachable: f64,
    /// Targets σ_{t,k}* below √(1 + κ) σ_n,k (or below the `max_shrink` bound), raised to it.
    pub targets_raised: usize,
    /// Iterations of the covariance fit (the most over the dofs): L-BFGS iterations
    /// ([`CovarianceFit::BlockLbfgs`]), sweeps ([`CovarianceFit::Conditioning`]) or Newton
    /// iterations ([`CovarianceFit::Stationary`]).
    pub iterations: usize,
    /// How the covariance fit ended (the worst over the dofs: MaxIters, then LineSearchFailed).
    pub status: LbfgsStatus,
    /// Σ over the dofs of the block objective ½ Σ_t w_t r_t² + β KL(N(0, Σ_kk*) ‖ N(0, Σ_kk⁰))
    /// (weighted by [`RefitOptions::above_weight`] whichever fit ran; the stationary fit
    /// minimises the symmetric one) at
    /// the fitted blocks (eigenvalue floor applied), whichever fit made them: what the
    /// covariance fits minimise ([`CovarianceFit::Conditioning`] aside), comparable between them.
    #[serde(default)]
    pub covariance_objective: f64,
}

/// Parameter counts of Algorithm 1, as the paper counts them (method.md §6) and in full.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ParameterCount {
    /// The paper's count: n_basis + n_basis(n_basis+1)/2 (a mean and a Cholesky factor over one
    /// dof's weights, 665 for 35 basis functions) + 2·n_dofs per feature step.
    pub paper_way: usize,
    /// Per-step parameters of Optimisation 1: 2·n_dofs per feature step.
    pub per_step: usize,
    /// Parameters Optimisation 2 fits: per dof a mean and a covariance block over its weights,
    /// n_dofs·(n_basis + n_basis(n_basis+1)/2) (4655 for 7 × 35). The means are solved in closed
    /// form, each block's Cholesky factor by L-BFGS; the cross-dof blocks are the prior's
    /// carried over, not fitted.
    pub refit: usize,
}

impl ParameterCount {
    /// The counts for `n_feature_steps` feature steps.
    pub fn new(n_dofs: usize, n_basis: usize, n_feature_steps: usize) -> Self {
        let per_dof = n_basis + n_tri(n_basis);
        let per_step = 2 * n_dofs * n_feature_steps;
        Self {
            paper_way: per_dof + per_step,
            per_step,
            refit: n_dofs * per_dof,
        }
    }
}

fn not_positive_definite(which: &str) -> Error {
    Error::NotPositiveDefinite {
        what: format!("{which} the prior weight covariance Σ_w⁰"),
        reason: "no Cholesky factor; regularise it (add a small multiple of the identity)".into(),
    }
}

/// Optimisation 2: refits (μ_w, Σ_w) to the optimised marginals.
///
/// # Errors
/// [`Error::DimensionMismatch`] for inconsistent sizes, [`Error::NotPositiveDefinite`] when a
/// Σ_w⁰ (or one of its dof blocks) has no Cholesky factor, [`Error::InvalidInput`] when the basis has no
/// pseudo-inverse. A covariance fit that does not converge is reported in the result's `status`
/// and residuals, not as an error.
pub fn refit(problem: &RefitProblem<'_>, opts: &RefitOptions) -> Result<RefitResult> {
    refit_with_factor(problem, None, opts)
}

/// [`refit`] with the lower-triangular Cholesky factor L⁰ of Σ_w⁰ given (L⁰ L⁰ᵀ = Σ_w⁰, positive
/// diagonal), so Σ_w⁰ is not factorised again: a refitted ProMP, built from its factor M, can be
/// the next refit's prior however badly conditioned M Mᵀ is (its Cholesky can fail in rounding;
/// the re-detection passes refit refitted ProMPs). `None` factorises Σ_w⁰ as [`refit`] does.
///
/// # Errors
/// As [`refit`]; [`Error::DimensionMismatch`] for a factor of another size.
pub fn refit_with_factor(
    problem: &RefitProblem<'_>,
    w_cov0_factor: Option<&DMatrix<f64>>,
    opts: &RefitOptions,
) -> Result<RefitResult> {
    if let Some(f) = w_cov0_factor {
        if f.shape() != problem.w_cov0.shape() {
            return Err(Error::DimensionMismatch {
                what: "Cholesky factor of Σ_w⁰".into(),
                expected: problem.w_cov0.len(),
                found: f.len(),
            });
        }
    }
    let basis = problem.basis;
    let (n_steps, n_basis) = basis.shape();
    let n_dofs = problem.targets.n_dofs();
    let n_w = n_dofs * n_basis;
    let checks = [
        ("targets n_steps", n_steps, problem.targets.n_steps()),
        ("w_mean0", n_w, problem.w_mean0.len()),
        ("w_cov0 rows", n_w, problem.w_cov0.nrows()),
        ("w_cov0 columns", n_w, problem.w_cov0.ncols()),
        ("noise_var", n_dofs, problem.noise_var.len()),
    ];
    for (what, expected, found) in checks {
        if expected != found {
            return Err(Error::DimensionMismatch {
                what: what.into(),
                expected,
                found,
            });
        }
    }
    // L⁰ (L⁰ L⁰ᵀ = Σ_w⁰) and from it each prior block's factor L_k (L_k L_kᵀ = Σ_kk⁰ =
    // L⁰_k L⁰_kᵀ for block row L⁰_k): a refitted ProMP's blocks are never factorised again.
    let cov0 = problem.w_cov0;
    let l0 = match w_cov0_factor {
        Some(f) => f.clone(),
        None => cov0
            .clone()
            .cholesky()
            .ok_or_else(|| not_positive_definite("the whole of"))?
            .unpack(),
    };
    let block_factors = (0..n_dofs)
        .into_par_iter()
        .map(|k| {
            let rows = l0
                .view((k * n_basis, 0), (n_basis, (k + 1) * n_basis))
                .into_owned();
            lower_factor(
                &rows,
                &format!("dof block {k} of the prior weight covariance Σ_w⁰"),
            )
        })
        .collect::<Result<Vec<_>>>()?;
    // Means: minimum-change least squares per dof.
    let svd = basis.clone().svd(true, true);
    let mut w_mean = problem.w_mean0.clone();
    for (k, l) in block_factors.iter().enumerate() {
        let w0 = problem.w_mean0.rows(k * n_basis, n_basis).into_owned();
        let target = problem.targets.mu.column(k).into_owned();
        let resid = target - basis * &w0;
        if opts.mean_prior_weight > 0.0 {
            // Whitened by the prior block's factor L (w = w⁰ + L z), the normal equations
            // (BᵀWB + γ I) z = BᵀW r with B = Ψ L are positive definite by the γ I term,
            // however small the targets' σ (large W) or ill-conditioned the block.
            let b = basis * l;
            let prec = DVector::from_fn(n_steps, |t, _| {
                let s = problem.targets.sigma[(t, k)] * problem.targets.sigma[(t, k)]
                    + problem.noise_var[k];
                // Relative to the prior step's variance, bounded so W stays finite.
                let s0 = b.row(t).norm_squared() + problem.noise_var[k];
                (s0 / s.max(1e-300)).min(1e12) / s0.max(1e-300)
            });
            let mut bw = b.transpose();
            for t in 0..n_steps {
                bw.column_mut(t).scale_mut(prec[t]);
            }
            let lhs =
                &bw * &b + DMatrix::<f64>::identity(n_basis, n_basis) * opts.mean_prior_weight;
            let rhs = &bw * &resid;
            let z = lhs
                .cholesky()
                .ok_or_else(|| {
                    Error::invalid(
                        format!("refit mean of dof {k}"),
                        "the precision-weighted normal equations are not finite",
                    )
                })?
                .solve(&rhs);
            w_mean
                .rows_mut(k * n_basis, n_basis)
                .copy_from(&(w0 + l * z));
            continue;
        }
        let delta = svd
            .solve(&resid, 1e-12 * svd.singular_values.max())
            .map_err(|e| Error::invalid("basis", format!("pseudo-inverse failed: {e}")))?;
        w_mean
            .rows_mut(k * n_basis, n_basis)
            .copy_from(&(w0 + delta));
    }
    // Covariance blocks, one dof per task.
    let blocks = block_factors
        .into_par_iter()
        .enumerate()
        .map(|(k, l)| {
            let sigma: Vec<f64> = problem.targets.sigma.column(k).iter().copied().collect();
            fit_block(basis, l, problem.noise_var[k], &sigma, opts, k)
        })
        .collect::<Result<Vec<_>>>()?;
    // Σ_w* = A Σ_w⁰ Aᵀ = M Mᵀ with M = A L⁰ (L⁰ = chol Σ_w⁰), a Gram matrix, so rounding keeps it
    // positive definite. Block row k of L⁰ is L_k Q_k with orthonormal rows Q_k, so
    // M_k = (L_k C_k) Q_k; like L⁰_k it is zero beyond column (k + 1)·K, and lower-triangular.
    let m: Vec<DMatrix<f64>> = blocks
        .par_iter()
        .enumerate()
        .map(|(k, blk)| {
            let rows = l0.view((k * n_basis, 0), (n_basis, (k + 1) * n_basis));
            let mut q = rows.into_owned();
            blk.l.solve_lower_triangular_mut(&mut q);
            &blk.lc * q
        })
        .collect();
    let mut w_cov_factor = DMatrix::zeros(n_w, n_w);
    for (k, mk) in m.iter().enumerate() {
        w_cov_factor
            .view_mut((k * n_basis, 0), (n_basis, mk.ncols()))
            .copy_from(mk);
    }
    // Exact zeros above the diagonal already (products of lower-triangular factors); made
    // explicit so the factor's shape never depends on rounding.
    w_cov_factor.fill_upper_triangle(0.0, 1);
    if let Some(i) =
        (0..n_w).find(|&i| w_cov_factor[(i, i)].is_nan() || w_cov_factor[(i, i)] <= 0.0)
    {
        return Err(Error::NotPositiveDefinite {
            what: "the refitted weight covariance Σ_w*".into(),
            reason: format!(
                "its factor's diagonal entry {i} is {} (underflow); raise max_shrink",
                w_cov_factor[(i, i)]
            ),
        });
    }
    let pairs: Vec<(usize, usize)> = (0..n_dofs)
        .flat_map(|k| (k..n_dofs).map(move |j| (k, j)))
        .collect();
    let products: Vec<DMatrix<f64>> = pairs
        .par_iter()
        .map(|&(k, j)| {
            let mj = m[j].columns(0, m[k].ncols());
            let p = &m[k] * mj.transpose();
            if j == k {
                (&p + p.transpose()) * 0.5
            } else {
                p
            }
        })
        .collect();
    let mut w_cov = DMatrix::zeros(n_w, n_w);
    for (&(k, j), block) in pairs.iter().zip(&products) {
        w_cov
            .view_mut((k * n_basis, j * n_basis), (n_basis, n_basis))
            .copy_from(block);
        if j != k {
            w_cov
                .view_mut((j * n_basis, k * n_basis), (n_basis, n_basis))
                .copy_from(&block.transpose());
        }
    }
    // Residuals, recomputed from (μ_w*, Σ_w*).
    let (mut m_max, mut m_sq, mut s_max, mut s_rel, mut s_rel_reach) =
        (0.0f64, 0.0, 0.0f64, 0.0f64, 0.0f64);
    for k in 0..n_dofs {
        let mean_k = basis * w_mean.rows(k * n_basis, n_basis);
        let cov_k = w_cov.view((k * n_basis, k * n_basis), (n_basis, n_basis));
        let psi_cov = basis * cov_k;
        let noise = problem.noise_var[k];
        for t in 0..n_steps {
            let e = (mean_k[t] - problem.targets.mu[(t, k)]).abs();
            m_max = m_max.max(e);
            m_sq += e * e;
            let var = psi_cov.row(t).dot(&basis.row(t));
            let sigma_model = (var + noise).max(0.0).sqrt();
            let target = problem.targets.sigma[(t, k)];
            let es = (sigma_model - target).abs();
            s_max = s_max.max(es);
            s_rel = s_rel.max(es / target);
            if target * target >= noise * (1.0 + opts.noise_margin) {
                s_rel_reach = s_rel_reach.max(es / target);
            }
        }
    }
    Ok(RefitResult {
        w_mean,
        w_cov,
        w_cov_factor,
        mean_residual_max: m_max,
        mean_residual_rms: (m_sq / (n_steps * n_dofs) as f64).sqrt(),
        sigma_residual_max: s_max,
        sigma_residual_rel_max: s_rel,
        sigma_residual_rel_max_reachable: s_rel_reach,
        targets_raised: blocks.iter().map(|b| b.raised).sum(),
        iterations: blocks.iter().map(|b| b.iterations).max().unwrap_or(0),
        covariance_objective: blocks.iter().map(|b| b.objective).sum(),
        status: [LbfgsStatus::MaxIters, LbfgsStatus::LineSearchFailed]
            .into_iter()
            .find(|s| blocks.iter().any(|b| b.status == *s))
            .unwrap_or(LbfgsStatus::Converged),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packing_round_trips() {
        let l = DMatrix::from_row_slice(3, 3, &[1.5, 0.0, 0.0, -0.2, 0.7, 0.0, 0.3, 0.1, 2.0]);
        let x = pack_cholesky(&l);
        let mut back = DMatrix::zeros(3, 3);
        unpack_cholesky(&x, 3, &mut back);
        assert!((back - l).norm() < 1e-14);
    }

    #[test]
    fn parameter_counts_match_the_papers_665() {
        let c = ParameterCount::new(7, 35, 0);
        assert_eq!(c.paper_way, 665);
        assert_eq!(c.refit, 7 * 665);
        assert_eq!(ParameterCount::new(7, 35, 10).paper_way, 665 + 140);
    }
}
