//! Constrained ProMPs of the paper's ref. \[22\] (Frank, Paraschos, van der Smagt, Cseke, T-RO
//! 2021): the whole weight distribution optimised at once, unscented transform, every step
//! constrained (`../shared/notes/baselines.md`).
//!
//! Decision variables: the weight mean m and the Cholesky factor L of the weight covariance
//! V = L Lᵀ (log-diagonal plus strict lower triangle). Loss:
//! KL(N(m, V) ‖ N(m⁰, V⁰)) + Σ_t Σ_c λ_ct g_ct(m, L), minimised by L-BFGS (≤ 500 iterations),
//! then λ_ct ← λ_ct · exp(lr · g_ct), for at most 10 rounds (λ⁰ = 20, lr = 1). Each step's marginal
//! N(Ψ_t m, Ψ_t V Ψ_tᵀ + Σ_n) passes through the constraint's map by the unscented transform
//! (2n+1 sigma points, α = 0.1, β = 2, κ = −1; κ = 0 for distances), by default the textbook
//! scaled UT over each marginal's Cholesky factor; [`CpOptions::official_code`] instead places
//! and weighs the points as the official code does ([`UtScheme`]). Gradients are analytic,
//! through the UT, the square root of each marginal (Murray 2016's backward rule for the
//! Cholesky factor; the Sylvester equation for the symmetric root) and the Gamma/normal CDFs;
//! they are checked against central differences in the tests.
//!
//! One loss evaluation, as computed (the first, straightforward path is kept in `reference.rs`
//! as the tests' oracle; both give the same loss and gradient up to rounding): every sigma point
//! of a step is mapped once for all of its constraints ([`UtConstraints::values`]; a robot's
//! forward kinematics and clearances once per point), the rows of all A_t = Ψ_t L and the chain
//! rule back into L are each one product over all steps, using that L is lower triangular and
//! Ψ block-diagonal over dofs, and V⁰⁻¹ L is formed only on its lower block triangle; the steps
//! run in parallel (rayon), beside V⁰⁻¹ L. On a Table 4 segment problem (245 weights, 30 380
//! parameters, 1 262 constraints over 30 steps) this is ≈ 15× less CPU time than the first path
//! (`cargo bench -p tcpromp-baselines --bench cpromp -- segment_cpu`).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | m, L | `w_mean`, packed factor | decision variables, n_w + n_w(n_w+1)/2 values |
//! | Ψ_t | `basis` row t, block-diagonal over dofs | maps weights to step t |
//! | μ_t, Σ_t = S_t S_tᵀ | marginal | per-step Gaussian of the dofs |
//! | χ_i | sigma points | μ_t, μ_t ± √(n+λ_ut) S_t e_i |
//! | y_i = c(χ_i) | constraint map | r² for repellers and waypoints, nᵀx − b for walls |
//! | E, V | UT moments | Σ W_m y, Σ W_c (y − E)² |
//! | g_ct ≤ 0 | feasible | repeller GammaCDF(R²) − α_c, waypoint 1 − GammaCDF(d²) − α_c, wall Φ(E/√V) − α_c |
//! | α_c | `alpha_c` | largest allowed violation probability |
//! | λ_ct | `lambda` | multipliers, λ⁰ = 20 |

#[cfg(any(test, feature = "oracle"))]
pub mod fixtures;
mod loss;
#[cfg(any(test, feature = "oracle"))]
mod reference;
mod solve;
pub mod task_space;
#[cfg(test)]
mod tests;
mod unscented;

pub use loss::CpLoss;
pub use solve::optimize;

use nalgebra::{DMatrix, DVector};
use tcpromp::optimize::lbfgs::{LbfgsOptions, LbfgsStatus};

/// How a constraint's value g is formed from the UT moments of its map y = c(x).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UtKind {
    /// y = squared distance to an obstacle; g = GammaCDF(R²; E²/V, E/V) − α_c (κ = 0).
    Repeller {
        /// R², the squared obstacle radius (or safety distance).
        radius_sq: f64,
    },
    /// y = squared distance to a waypoint; g = 1 − GammaCDF(d²; E²/V, E/V) − α_c (κ = 0).
    Waypoint {
        /// d², the squared tolerance.
        tolerance_sq: f64,
    },
    /// y = nᵀx − b (violated when > 0); g = Φ(E/√V) − α_c (κ = −1). Joint limits are walls in
    /// joint space (y = ±(q_k − b)).
    Wall,
}

/// The constraints of one step as ref. \[22\] sees them: maps of the step's dofs through which
/// the unscented transform propagates the marginal.
pub trait UtConstraints: Sync {
    /// Dimension of the step's marginal (number of dofs).
    fn dim(&self) -> usize;
    /// Number of constraints.
    fn n_constraints(&self) -> usize;
    /// How g is formed for constraint `j`.
    fn kind(&self, j: usize) -> UtKind;
    /// Largest allowed violation probability α_c of constraint `j`.
    fn alpha_c(&self, j: usize) -> f64;
    /// A label of constraint `j`.
    fn label(&self, j: usize) -> String;
    /// y = c_j(x) at one sigma point, with ∂y/∂x written into `grad` (length [`UtConstraints::dim`]).
    fn value(&self, j: usize, x: &[f64], grad: &mut [f64]) -> f64;
    /// y_j = c_j(x) into `y[j]` and ∂y_j/∂x into `grad[j·dim..(j+1)·dim]` for every constraint j
    /// with `wanted[j]`; the other entries are left as they are. The default calls
    /// [`UtConstraints::value`] per constraint; implement it when the maps share work (the
    /// forward kinematics of a sigma point), so that each sigma point is evaluated once.
    fn values(&self, x: &[f64], wanted: &[bool], y: &mut [f64], grad: &mut [f64]) {
        let d = self.dim();
        for (j, _) in wanted.iter().enumerate().filter(|(_, w)| **w) {
            y[j] = self.value(j, x, &mut grad[j * d..(j + 1) * d]);
        }
    }
}

/// How the unscented transform places and weighs its 2n+1 sigma points (module table of
/// `unscented.rs`). Both reproduce the mean and covariance of a linear map exactly; for the
/// squared distances of repellers and waypoints they give different variances, hence different
/// Gamma fits, constraint values and optima.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum UtScheme {
    /// The scaled UT as usually written (Wan and van der Merwe):
    /// λ_ut = α²(n + κ) − n, points along the Cholesky factor's columns. With α = 0.1, κ = 0,
    /// n = 2 the points sit at ±0.14 σ with weights 25 and −99 at the centre.
    #[default]
    Textbook,
    /// What ref. \[22\]'s published code computes (`opt_pmp_utils/unscented_transform.py`,
    /// commit 410a915): λ_ut = (α² + κ)·n and points along the columns of the symmetric
    /// square root (`tf.linalg.sqrtm`). With α = 0.1, κ = 0, n = 2 the points sit at
    /// ±1.42 σ with positive weights; for walls (κ = −1) its weights are the textbook ones at
    /// κ = 0.
    OfficialCode,
}

/// When ref. \[22\]'s rounds (L-BFGS, then the multiplier update) stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
pub enum CpStopRule {
    /// After the first round whose constraint values g_ct are all ≤ 0, or after
    /// [`CpOptions::max_rounds`] rounds.
    #[default]
    AllFeasible,
    /// As the official code's `CProMP.fit`: after a round whose L-BFGS converged, when the
    /// multiplier update raised the loss by less than [`OFFICIAL_F_IMPROVED_TOL`]
    /// (Σ (λ′ − λ) g) and Σ λ′ g < [`OFFICIAL_CONST_TOL`]; otherwise after
    /// [`CpOptions::max_rounds`] rounds. Feasible steps lower λ by e^g, which raises the loss by
    /// ≈ λ g² each: with obstacles alone (α_c = 10⁻³) that is ~10⁻⁵ per step and the first
    /// round ends it; walls and waypoints (α_c = 0.05) add ~0.05 per step, and every round runs.
    OfficialCode,
}

/// The official code's `f_improved_tolerance` (`2d_env_vipmp_obsAv.py`).
pub const OFFICIAL_F_IMPROVED_TOL: f64 = 1e-2;
/// The official code's `const_tolerance` (`CProMP.fit`'s default).
pub const OFFICIAL_CONST_TOL: f64 = 1e-6;

/// Settings of ref. \[22\]'s optimisation (its published defaults).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct CpOptions {
    /// Initial multiplier of every constraint at every step (20).
    pub lambda0: f64,
    /// Multiplier learning rate (1).
    pub lr: f64,
    /// Rounds of L-BFGS + multiplier update (≤ 10).
    pub max_rounds: usize,
    /// L-BFGS budgets per round (≤ 500 iterations). A round also ends when ‖∇‖∞ ≤ 10⁻⁹·max(1, |f|)
    /// or the relative decrease of f is ≤ 10⁻¹² (ref. \[22\]'s own implementation stops its
    /// inner L-BFGS at ‖∇‖∞ ≤ 10⁻⁶ with the loss at |f| ~ 10³, about the same test); on Table 4's
    /// segment problems neither holds within 500 iterations, so the budget is spent.
    pub lbfgs: LbfgsOptions,
    /// UT spread α (0.1).
    pub ut_alpha: f64,
    /// UT β (2).
    pub ut_beta: f64,
    /// UT κ for non-distance maps (−1).
    pub ut_kappa: f64,
    /// UT κ for distances (0).
    pub ut_kappa_distance: f64,
    /// Sigma-point placement and weights ([`UtScheme::Textbook`]).
    #[serde(default)]
    pub ut_scheme: UtScheme,
    /// When the rounds stop ([`CpStopRule::AllFeasible`]).
    #[serde(default)]
    pub stop: CpStopRule,
}

impl CpOptions {
    /// Ref. \[22\] as its published code runs it (`quant_experiment/2d_env_vipmp_obsAv.py` on
    /// `opt_pmp_utils/cpmp.py`): the defaults (λ⁰ = 20, lr = 1, ≤ 500 L-BFGS iterations a
    /// round) with the code's unscented transform ([`UtScheme::OfficialCode`]). Used with the range constraint dropped (`--no-range`),
    /// the setting that matches the official code's optimum (`problems/official_comparison.md`).
    /// Its loop runs up to 11 rounds (`lam_iters > max_iters` is tested after the 10th update)
    /// and stops by [`CpStopRule::OfficialCode`].
    pub fn official_code() -> Self {
        Self {
            max_rounds: 11,
            ut_scheme: UtScheme::OfficialCode,
            stop: CpStopRule::OfficialCode,
            ..Self::default()
        }
    }
}

impl Default for CpOptions {
    fn default() -> Self {
        Self {
            lambda0: 20.0,
            lr: 1.0,
            max_rounds: 10,
            lbfgs: LbfgsOptions {
                max_iters: 500,
                memory: 10,
                grad_tol: 1e-9,
                cost_tol: 1e-12,
            },
            ut_alpha: 0.1,
            ut_beta: 2.0,
            ut_kappa: -1.0,
            ut_kappa_distance: 0.0,
            ut_scheme: UtScheme::Textbook,
            stop: CpStopRule::AllFeasible,
        }
    }
}

/// The whole problem: the initial ProMP and every step's constraints.
pub struct CpProblem<'a> {
    /// Basis Ψ, `n_steps × n_basis`, shared by every dof (block-diagonal over dofs).
    pub basis: &'a DMatrix<f64>,
    /// m⁰, dof-major.
    pub w_mean0: &'a DVector<f64>,
    /// V⁰.
    pub w_cov0: &'a DMatrix<f64>,
    /// Observation-noise variance per dof added to every marginal (zeros for none).
    pub noise_var: &'a [f64],
    /// Constraints of each step, `n_steps` entries.
    pub steps: Vec<&'a dyn UtConstraints>,
}

/// How the baseline ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum CpStatus {
    /// Every g_ct ≤ 0 after a round.
    Feasible,
    /// Some g_ct > 0 after the last round.
    Infeasible,
}

/// Result of ref. \[22\]'s optimisation.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct CpResult {
    /// Optimised m.
    pub w_mean: DVector<f64>,
    /// Optimised V = L Lᵀ.
    pub w_cov: DMatrix<f64>,
    /// L: the optimised lower-triangular factor (log-diagonal parameters, so its diagonal is
    /// positive); build ProMPs from it (`ProMp::from_factor`), not by factorising V again.
    pub w_cov_factor: DMatrix<f64>,
    /// How it ended.
    pub status: CpStatus,
    /// Rounds done.
    pub rounds: usize,
    /// L-BFGS iterations over all rounds.
    pub iterations: usize,
    /// Loss evaluations over all rounds.
    pub evaluations: usize,
    /// How each round's L-BFGS ended.
    pub lbfgs_status: Vec<LbfgsStatus>,
    /// Final g_ct, per step.
    pub g: Vec<Vec<f64>>,
    /// Final multipliers, per step.
    pub lambda: Vec<Vec<f64>>,
    /// KL(N(m, V) ‖ N(m⁰, V⁰)) at the end.
    pub kl: f64,
    /// Optimised parameters: n_w + n_w(n_w+1)/2.
    pub optimized_parameters: usize,
}

/// V⁰⁻¹, ln det V⁰ and chol V⁰ of the prior.
pub(super) fn prior(problem: &CpProblem<'_>) -> crate::Result<(DMatrix<f64>, f64, DMatrix<f64>)> {
    let chol0 = problem.w_cov0.clone().cholesky().ok_or_else(|| {
        crate::Error::Core(tcpromp::Error::NotPositiveDefinite {
            what: "prior weight covariance".into(),
            reason: "no Cholesky factor; add a small multiple of the identity".into(),
        })
    })?;
    let l0 = chol0.l();
    let log_det0 = 2.0 * l0.diagonal().iter().map(|v| v.ln()).sum::<f64>();
    Ok((chol0.inverse(), log_det0, l0))
}

pub(super) fn validate(problem: &CpProblem<'_>) -> crate::Result<(usize, usize)> {
    let (n_steps, k_b) = problem.basis.shape();
    let n_w = problem.w_mean0.len();
    if k_b == 0 || n_w % k_b != 0 {
        return Err(crate::Error::InvalidInput {
            what: "w_mean0".into(),
            reason: format!("length {n_w} is not a multiple of n_basis = {k_b}"),
        });
    }
    let d = n_w / k_b;
    let bad = |what: &str, expected: usize, found: usize| {
        crate::Error::Core(tcpromp::Error::DimensionMismatch {
            what: what.into(),
            expected,
            found,
        })
    };
    if problem.w_cov0.shape() != (n_w, n_w) {
        return Err(bad("w_cov0 rows", n_w, problem.w_cov0.nrows()));
    }
    if problem.steps.len() != n_steps {
        return Err(bad(
            "constraint sets (one per step)",
            n_steps,
            problem.steps.len(),
        ));
    }
    if problem.noise_var.len() != d {
        return Err(bad("noise_var", d, problem.noise_var.len()));
    }
    if let Some(t) = problem.steps.iter().position(|s| s.dim() != d) {
        return Err(bad(
            &format!("constraint dimension at step {t}"),
            d,
            problem.steps[t].dim(),
        ));
    }
    Ok((n_w, d))
}
