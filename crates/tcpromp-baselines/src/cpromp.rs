//! Constrained ProMPs of the paper's ref. \[22\] (Frank, Paraschos, van der Smagt, Cseke, T-RO
//! 2021): the whole weight distribution optimised at once, unscented transform, every step
//! constrained (`../shared/notes/baselines.md`).
//!
//! Decision variables: the weight mean m and the Cholesky factor L of the weight covariance
//! V = L Lᵀ (log-diagonal plus strict lower triangle). Loss:
//! KL(N(m, V) ‖ N(m⁰, V⁰)) + Σ_t Σ_c λ_ct g_ct(m, L), minimised by L-BFGS (≤ 500 iterations),
//! then λ_ct ← λ_ct · exp(lr · g_ct), for at most 10 rounds (λ⁰ = 20, lr = 1). Each step's marginal
//! N(Ψ_t m, Ψ_t V Ψ_tᵀ + Σ_n) passes through the constraint's map by the unscented transform
//! (2n+1 sigma points, α = 0.1, β = 2, κ = −1; κ = 0 for distances). Gradients are analytic,
//! through the UT, the Cholesky factor of each marginal (Murray 2016's backward rule) and the
//! Gamma/normal CDFs; they are checked against central differences in the tests.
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

mod reference;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use tcpromp::constraints::cdf::{normal_cdf, normal_pdf};
use tcpromp::optimize::kl::kl_gaussian;
use tcpromp::optimize::lbfgs::{self, LbfgsOptions, LbfgsStatus, Objective};
use tcpromp::optimize::refit::{pack_cholesky, pack_cholesky_gradient, unpack_cholesky};
use tcpromp::optimize::task_space::constraints::gamma_p_with_derivatives;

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

/// UT weights and spread for dimension `n` and κ.
#[derive(Debug, Clone, Copy)]
struct UtWeights {
    /// √(n + λ)
    spread: f64,
    wm0: f64,
    wc0: f64,
    wi: f64,
}

impl UtWeights {
    fn new(n: usize, alpha: f64, beta: f64, kappa: f64) -> Self {
        let n = n as f64;
        let c = alpha * alpha * (n + kappa);
        let lambda = c - n;
        Self {
            spread: c.sqrt(),
            wm0: lambda / c,
            wc0: lambda / c + 1.0 - alpha * alpha + beta,
            wi: 1.0 / (2.0 * c),
        }
    }
}

/// g and (∂g/∂E, ∂g/∂V) from the UT moments.
fn g_of_moments(kind: UtKind, alpha_c: f64, e: f64, v: f64) -> (f64, f64, f64) {
    const DEGENERATE: f64 = 1e-300;
    match kind {
        UtKind::Wall => {
            if v <= DEGENERATE {
                return (f64::from(u8::from(e > 0.0)) - alpha_c, 0.0, 0.0);
            }
            let sd = v.sqrt();
            let z = e / sd;
            let p = normal_pdf(z);
            (normal_cdf(z) - alpha_c, p / sd, -p * z / (2.0 * v))
        }
        UtKind::Repeller { radius_sq }
        | UtKind::Waypoint {
            tolerance_sq: radius_sq,
        } => {
            let sign = if matches!(kind, UtKind::Repeller { .. }) {
                1.0
            } else {
                -1.0
            };
            let offset = if sign > 0.0 { 0.0 } else { 1.0 };
            if v <= DEGENERATE || e <= 0.0 {
                let cdf = f64::from(u8::from(e <= radius_sq));
                return (offset + sign * cdf - alpha_c, 0.0, 0.0);
            }
            let shape = e * e / v;
            let rate = e / v;
            let (p, dp_da, dp_dx) = gamma_p_with_derivatives(shape, rate * radius_sq);
            let de = dp_da * 2.0 * e / v + dp_dx * radius_sq / v;
            let dv = dp_da * (-e * e / (v * v)) + dp_dx * (-e * radius_sq / (v * v));
            (offset + sign * p - alpha_c, sign * de, sign * dv)
        }
    }
}

/// What the loss needs of one step's constraints, read once: each constraint's kind, α_c and
/// UT group (0: κ, walls and limits; 1: κ_distance, repellers and waypoints).
struct StepInfo {
    kinds: Vec<UtKind>,
    alpha_c: Vec<f64>,
    group: Vec<usize>,
    /// `wanted[g][j]`: constraint j belongs to group g.
    wanted: [Vec<bool>; 2],
    /// Every constraint (the shared centre sigma point).
    all: Vec<bool>,
}

impl StepInfo {
    fn new(cons: &dyn UtConstraints) -> Self {
        let m = cons.n_constraints();
        let kinds: Vec<UtKind> = (0..m).map(|j| cons.kind(j)).collect();
        let group: Vec<usize> = kinds
            .iter()
            .map(|k| usize::from(!matches!(k, UtKind::Wall)))
            .collect();
        let wanted = [0, 1].map(|g| group.iter().map(|&h| h == g).collect());
        StepInfo {
            alpha_c: (0..m).map(|j| cons.alpha_c(j)).collect(),
            kinds,
            group,
            wanted,
            all: vec![true; m],
        }
    }
}

/// The loss of ref. \[22\] over x = (m, packed L) for fixed multipliers.
struct Loss<'a> {
    problem: &'a CpProblem<'a>,
    opts: &'a CpOptions,
    lambda: &'a [Vec<f64>],
    /// V⁰⁻¹ and ln det V⁰.
    cov0_inv: DMatrix<f64>,
    log_det0: f64,
    n_w: usize,
    /// The constraints' kinds and groups, per step.
    info: Vec<StepInfo>,
    /// UT weights of the two groups (κ, κ_distance).
    weights: [UtWeights; 2],
    /// n_w × n_w buffers (L, V⁰⁻¹ L) kept from one evaluation to the next: fresh ones cost
    /// page faults every time (≈ 10 % of an evaluation).
    pool: std::sync::Mutex<Vec<DMatrix<f64>>>,
}

/// Per-step result of the UT: loss contribution, ∂/∂μ_t, ∂/∂S_t (d × d), and the g values.
struct StepOut {
    loss: f64,
    d_mu: DVector<f64>,
    d_s: DMatrix<f64>,
    g: Vec<f64>,
}

/// A step's UT result with the stacked rows of ∂loss/∂A_t (None without gradient).
type StepResult = (StepOut, Option<DVector<f64>>);

impl<'a> Loss<'a> {
    fn new(
        problem: &'a CpProblem<'a>,
        opts: &'a CpOptions,
        lambda: &'a [Vec<f64>],
        cov0_inv: DMatrix<f64>,
        log_det0: f64,
    ) -> Self {
        let n_w = problem.w_mean0.len();
        let d = n_w / problem.basis.ncols();
        let kappas = [opts.ut_kappa, opts.ut_kappa_distance];
        Loss {
            problem,
            opts,
            lambda,
            cov0_inv,
            log_det0,
            n_w,
            info: problem.steps.iter().map(|c| StepInfo::new(*c)).collect(),
            weights: kappas.map(|k| UtWeights::new(d, opts.ut_alpha, opts.ut_beta, k)),
            pool: std::sync::Mutex::new(Vec::new()),
        }
    }

    fn n_dofs(&self) -> usize {
        self.n_w / self.problem.basis.ncols()
    }

    /// The lower block triangle of V⁰⁻¹ L (blocks of the dofs; the rest is left 0): all that
    /// tr(V⁰⁻¹ L Lᵀ) = Σ (V⁰⁻¹ L) ∘ L and the packed gradient read, since L is lower
    /// triangular. Column block b of V⁰⁻¹ L only needs rows b·K.. of L: 140 of the dense
    /// product's 343 block products for 7 dofs.
    /// An n_w × n_w buffer from the pool (contents unspecified) or a new one.
    fn take_buffer(&self) -> DMatrix<f64> {
        let mut pool = self.pool.lock().unwrap_or_else(|p| p.into_inner());
        pool.pop()
            .unwrap_or_else(|| DMatrix::zeros(self.n_w, self.n_w))
    }

    fn return_buffer(&self, m: DMatrix<f64>) {
        let mut pool = self.pool.lock().unwrap_or_else(|p| p.into_inner());
        pool.push(m);
    }

    fn prior_inverse_times_factor(&self, l: &DMatrix<f64>) -> DMatrix<f64> {
        let n = self.n_w;
        let k_b = self.problem.basis.ncols();
        let d = self.n_dofs();
        // Block (row r ≥ column c) = V⁰⁻¹[block r, c·K..] · L[c·K.., block c], in parallel.
        let pairs: Vec<(usize, usize)> = (0..d).flat_map(|c| (c..d).map(move |r| (r, c))).collect();
        let blocks: Vec<DMatrix<f64>> = pairs
            .par_iter()
            .map(|&(r, c)| {
                let c0 = c * k_b;
                self.cov0_inv.view((r * k_b, c0), (k_b, n - c0)) * l.view((c0, c0), (n - c0, k_b))
            })
            .collect();
        let mut out = self.take_buffer();
        out.fill(0.0);
        for (&(r, c), b) in pairs.iter().zip(&blocks) {
            out.view_mut((r * k_b, c * k_b), (k_b, k_b)).copy_from(b);
        }
        out
    }

    /// UT of every constraint at one step, for the multipliers `lambda_t`. The sigma points of
    /// the two κ groups are evaluated once each, for all of the group's constraints together
    /// ([`UtConstraints::values`]), the shared centre once for all constraints.
    fn step(
        &self,
        t: usize,
        mu: &DVector<f64>,
        s: &DMatrix<f64>,
        lambda_t: &[f64],
        with_gradient: bool,
    ) -> StepOut {
        let cons = self.problem.steps[t];
        let info = &self.info[t];
        let d = mu.len();
        let m_c = info.kinds.len();
        let mut out = StepOut {
            loss: 0.0,
            d_mu: DVector::zeros(d),
            d_s: DMatrix::zeros(d, d),
            g: vec![0.0; m_c],
        };
        let n_pts = 2 * d + 1;
        // Slot of sigma point i of group g: the centre is slot 0 for both groups.
        let slot = |g: usize, i: usize| if i == 0 { 0 } else { 1 + g * 2 * d + (i - 1) };
        let n_slots = 1 + 4 * d;
        let mut y = vec![0.0; n_slots * m_c];
        let mut dy = vec![0.0; n_slots * m_c * d];
        let mut x = DVector::zeros(d);
        cons.values(mu.as_slice(), &info.all, &mut y[..m_c], &mut dy[..m_c * d]);
        for g in 0..2 {
            if !info.wanted[g].iter().any(|w| *w) {
                continue;
            }
            let w = self.weights[g];
            for i in 1..n_pts {
                x.copy_from(mu);
                let col = (i - 1) % d;
                let sign = if i <= d { 1.0 } else { -1.0 };
                x.axpy(sign * w.spread, &s.column(col), 1.0);
                let k = slot(g, i);
                cons.values(
                    x.as_slice(),
                    &info.wanted[g],
                    &mut y[k * m_c..(k + 1) * m_c],
                    &mut dy[k * m_c * d..(k + 1) * m_c * d],
                );
            }
        }
        let mut yj = vec![0.0; n_pts];
        for (j, &lambda_j) in lambda_t.iter().enumerate().take(m_c) {
            let g_idx = info.group[j];
            let w = self.weights[g_idx];
            for (i, v) in yj.iter_mut().enumerate() {
                *v = y[slot(g_idx, i) * m_c + j];
            }
            let wm = |i: usize| if i == 0 { w.wm0 } else { w.wi };
            let wc = |i: usize| if i == 0 { w.wc0 } else { w.wi };
            let e: f64 = (0..n_pts).map(|i| wm(i) * yj[i]).sum();
            let v: f64 = (0..n_pts).map(|i| wc(i) * (yj[i] - e).powi(2)).sum();
            let (g, dg_de, dg_dv) = g_of_moments(info.kinds[j], info.alpha_c[j], e, v);
            out.g[j] = g;
            out.loss += lambda_j * g;
            if with_gradient && (dg_de != 0.0 || dg_dv != 0.0) {
                // dV/dy_i = 2 W_c,i (y_i − E) − 2 (Σ_k W_c,k (y_k − E)) W_m,i
                let sum_wc: f64 = (0..n_pts).map(|i| wc(i) * (yj[i] - e)).sum();
                for (i, &yi) in yj.iter().enumerate() {
                    let dv_dy = 2.0 * wc(i) * (yi - e) - 2.0 * sum_wc * wm(i);
                    let dl_dy = lambda_j * (dg_de * wm(i) + dg_dv * dv_dy);
                    let k = slot(g_idx, i);
                    let dyi = &dy[(k * m_c + j) * d..(k * m_c + j + 1) * d];
                    for (a, b) in out.d_mu.iter_mut().zip(dyi) {
                        *a += dl_dy * b;
                    }
                    if i > 0 {
                        let col = (i - 1) % d;
                        let sign = if i <= d { 1.0 } else { -1.0 };
                        let c = dl_dy * sign * w.spread;
                        for (a, b) in out.d_s.column_mut(col).iter_mut().zip(dyi) {
                            *a += c * b;
                        }
                    }
                }
            }
        }
        out
    }

    /// Offsets of the dof blocks in the stacked layout: dof k's part of row k of A_t = Ψ_t L is
    /// its first (k+1)·K entries (L is lower triangular), stored at rows `off[k]..off[k+1]`.
    fn stack_offsets(&self) -> Vec<usize> {
        let k_b = self.problem.basis.ncols();
        let mut off = vec![0];
        for k in 0..self.n_dofs() {
            off.push(off[k] + (k + 1) * k_b);
        }
        off
    }

    /// One step: its marginal from A_tᵀ (column t of `p_stack`, the stacked rows of A_t), the
    /// UT, and with the gradient the stacked rows of ∂loss/∂A_t = 2 Σ̄_t A_t through the
    /// Cholesky backward rule. A_t is kept transposed (n_w × d, a dof per contiguous column).
    fn step_with_marginal(
        &self,
        t: usize,
        mu_all: &DMatrix<f64>,
        p_stack: &DMatrix<f64>,
        off: &[usize],
        with_gradient: bool,
    ) -> Option<StepResult> {
        let d = self.n_dofs();
        let mu = mu_all.row(t).transpose();
        let col = p_stack.column(t);
        let mut at = DMatrix::zeros(self.n_w, d);
        for k in 0..d {
            let len = off[k + 1] - off[k];
            at.view_mut((0, k), (len, 1))
                .copy_from(&col.rows(off[k], len));
        }
        // Σ_t = A Aᵀ + Σ_n; entry (k, l) only over the first (min(k, l)+1)·K weights.
        let mut sigma = DMatrix::zeros(d, d);
        for k in 0..d {
            for l in 0..=k {
                let len = off[l + 1] - off[l];
                let v = at.column(k).rows(0, len).dot(&at.column(l).rows(0, len));
                sigma[(k, l)] = v;
                sigma[(l, k)] = v;
            }
            sigma[(k, k)] += self.problem.noise_var[k];
        }
        let s = sigma.cholesky()?.l();
        let out = self.step(t, &mu, &s, &self.lambda[t], with_gradient);
        if !with_gradient {
            return Some((out, None));
        }
        // Cholesky backward: Σ̄ = S⁻ᵀ Φ(Sᵀ S̄) S⁻¹, Φ = lower triangle with half diagonal.
        let mut p = s.transpose() * &out.d_s;
        for i in 0..d {
            for j in (i + 1)..d {
                p[(i, j)] = 0.0;
            }
            p[(i, i)] *= 0.5;
        }
        let s_inv = s
            .solve_lower_triangular(&DMatrix::identity(d, d))
            .unwrap_or_else(|| DMatrix::zeros(d, d));
        let sig_bar = s_inv.transpose() * p * &s_inv;
        let sym = (&sig_bar + sig_bar.transpose()) * 0.5;
        // Σ = A Aᵀ: ∂/∂A = 2 Σ̄_sym A, i.e. column k of (∂/∂A)ᵀ = 2 Σ_l Aᵀ[:, l] Σ̄_lk, of which
        // only the first (k+1)·K entries are kept (the rest meet L's zero upper triangle).
        let mut g_stack = DVector::zeros(off[d]);
        for k in 0..d {
            let len = off[k + 1] - off[k];
            let mut g = g_stack.rows_mut(off[k], len);
            for l in 0..d {
                let c = 2.0 * sym[(l, k)];
                let n = len.min(off[l + 1] - off[l]);
                g.rows_mut(0, n).axpy(c, &at.column(l).rows(0, n), 1.0);
            }
        }
        Some((out, Some(g_stack)))
    }

    fn evaluate(&self, x: &[f64], grad: Option<&mut [f64]>) -> (f64, Vec<Vec<f64>>) {
        let n_w = self.n_w;
        let basis = self.problem.basis;
        let (n_steps, k_b) = basis.shape();
        let d = self.n_dofs();
        let m = DVector::from_column_slice(&x[..n_w]);
        let mut l = self.take_buffer();
        unpack_cholesky(&x[n_w..], n_w, &mut l);
        let with_gradient = grad.is_some();
        let diff = &m - self.problem.w_mean0;
        let inv_diff = &self.cov0_inv * &diff;
        // Every step's marginal at once: μ_t,k = Ψ_t m_k, and the stacked rows of every A_t as
        // one product P = L_stackᵀ Ψᵀ, L_stack = [L[block 0, ..K] | L[block 1, ..2K] | …].
        let off = self.stack_offsets();
        let mu_all = basis * DMatrix::from_column_slice(k_b, d, &x[..n_w]);
        let mut l_stack_t = DMatrix::zeros(off[d], k_b);
        for k in 0..d {
            let len = off[k + 1] - off[k];
            l_stack_t
                .view_mut((off[k], 0), (len, k_b))
                .tr_copy_from(&l.view((k * k_b, 0), (k_b, len)));
        }
        let p_stack = &l_stack_t * basis.transpose();
        // The prior's V⁰⁻¹ L and the steps' UTs are independent: both cores work on both.
        let (inv_l, outs) = rayon::join(
            || self.prior_inverse_times_factor(&l),
            || {
                (0..n_steps)
                    .into_par_iter()
                    .map(|t| self.step_with_marginal(t, &mu_all, &p_stack, &off, with_gradient))
                    .collect::<Vec<Option<StepResult>>>()
            },
        );
        // KL(N(m, LLᵀ) ‖ N(m⁰, V⁰)); tr(V⁰⁻¹ L Lᵀ) = Σ (V⁰⁻¹ L) ∘ L over L's lower triangle.
        let trace: f64 = (0..n_w)
            .map(|j| {
                let (a, b) = (inv_l.column(j), l.column(j));
                a.rows(j, n_w - j).dot(&b.rows(j, n_w - j))
            })
            .sum();
        let log_det = 2.0 * l.diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let kl = 0.5 * (trace + diff.dot(&inv_diff) - n_w as f64 + self.log_det0 - log_det);
        let mut loss = kl;
        let mut gs = Vec::with_capacity(n_steps);
        for o in &outs {
            match o {
                Some((out, _)) => {
                    loss += out.loss;
                    gs.push(out.g.clone());
                }
                None => {
                    self.return_buffer(l);
                    self.return_buffer(inv_l);
                    return (f64::INFINITY, Vec::new());
                }
            }
        }
        if let Some(grad) = grad {
            let outs: Vec<StepResult> = outs
                .into_iter()
                .map(|o| o.expect("checked above"))
                .collect();
            // ∂/∂m_k = V⁰⁻¹(m − m⁰)_k + Σ_t Ψ_tᵀ ∂/∂μ_t,k = … + Ψᵀ D[:, k]
            let d_mu = DMatrix::from_fn(n_steps, d, |t, k| outs[t].0.d_mu[k]);
            let mut g_m = inv_diff;
            let g_m_mat = basis.transpose() * d_mu;
            for k in 0..d {
                let mut rows = g_m.rows_mut(k * k_b, k_b);
                rows += g_m_mat.column(k);
            }
            // ∂KL/∂L = V⁰⁻¹ L − diag(1/L_ii) (lower block triangle); A_t = Ψ_t L:
            // ∂/∂L[block k, c] += Σ_t Ψ_t (∂/∂A_t)[k, c], all steps at once as Q = G_stack Ψ.
            let mut g_stack = DMatrix::zeros(off[d], n_steps);
            for (t, (_, g)) in outs.iter().enumerate() {
                if let Some(g) = g {
                    g_stack.column_mut(t).copy_from(g);
                }
            }
            let q = g_stack * basis;
            let mut g_l = inv_l;
            for i in 0..n_w {
                g_l[(i, i)] -= 1.0 / l[(i, i)];
            }
            for k in 0..d {
                let len = off[k + 1] - off[k];
                let mut block = g_l.view_mut((k * k_b, 0), (k_b, len));
                block += q.view((off[k], 0), (len, k_b)).transpose();
            }
            grad[..n_w].copy_from_slice(g_m.as_slice());
            pack_cholesky_gradient(&g_l, &l, &mut grad[n_w..]);
            self.return_buffer(g_l);
        } else {
            self.return_buffer(inv_l);
        }
        self.return_buffer(l);
        (loss, gs)
    }
}

impl Objective for Loss<'_> {
    fn dim(&self) -> usize {
        self.n_w + self.n_w * (self.n_w + 1) / 2
    }

    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.evaluate(x, Some(grad)).0
    }
}

/// Ref. \[22\]'s loss for fixed multipliers as a stand-alone objective over x = (m, packed L):
/// the entry point of the benchmarks and of the tests that compare evaluation paths.
pub struct CpLoss<'a> {
    loss: Loss<'a>,
}

impl<'a> CpLoss<'a> {
    /// The loss of `problem` under multipliers `lambda` (one vector per step).
    ///
    /// # Errors
    /// As [`optimize`]: inconsistent sizes or a prior covariance without Cholesky factor; also a
    /// `lambda` whose shape differs from the constraint sets'.
    pub fn new(
        problem: &'a CpProblem<'a>,
        opts: &'a CpOptions,
        lambda: &'a [Vec<f64>],
    ) -> crate::Result<Self> {
        validate(problem)?;
        let bad_lambda = lambda.len() != problem.steps.len()
            || lambda
                .iter()
                .zip(&problem.steps)
                .any(|(l, s)| l.len() != s.n_constraints());
        if bad_lambda {
            return Err(crate::Error::InvalidInput {
                what: "lambda".into(),
                reason: "needs one multiplier per constraint at every step".into(),
            });
        }
        let (cov0_inv, log_det0, _) = prior(problem)?;
        Ok(CpLoss {
            loss: Loss::new(problem, opts, lambda, cov0_inv, log_det0),
        })
    }

    /// The starting point of [`optimize`]: (m⁰, packed chol V⁰).
    ///
    /// # Errors
    /// A prior covariance without Cholesky factor.
    pub fn initial_point(&self) -> crate::Result<Vec<f64>> {
        let (_, _, l0) = prior(self.loss.problem)?;
        Ok(self
            .loss
            .problem
            .w_mean0
            .iter()
            .copied()
            .chain(pack_cholesky(&l0))
            .collect())
    }

    /// The loss at `x` and, when `grad` is given, its gradient; also every step's g values.
    pub fn evaluate(&self, x: &[f64], grad: Option<&mut [f64]>) -> (f64, Vec<Vec<f64>>) {
        self.loss.evaluate(x, grad)
    }

    /// The same loss, gradient and g values by the first, straightforward path (every
    /// constraint's map at every sigma point separately, dense products, step-by-step chain
    /// rule): the oracle [`CpLoss::evaluate`] is tested against. Much slower.
    pub fn evaluate_reference(&self, x: &[f64], grad: Option<&mut [f64]>) -> (f64, Vec<Vec<f64>>) {
        self.loss.evaluate_reference(x, grad)
    }
}

impl Objective for CpLoss<'_> {
    fn dim(&self) -> usize {
        self.loss.dim()
    }

    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        self.loss.value_and_gradient(x, grad)
    }
}

/// V⁰⁻¹, ln det V⁰ and chol V⁰ of the prior.
fn prior(problem: &CpProblem<'_>) -> crate::Result<(DMatrix<f64>, f64, DMatrix<f64>)> {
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

fn validate(problem: &CpProblem<'_>) -> crate::Result<(usize, usize)> {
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
        for (lt, gt) in lambda.iter_mut().zip(&g) {
            for (l, gv) in lt.iter_mut().zip(gt) {
                *l *= (opts.lr * gv).exp();
            }
        }
        if g.iter().flatten().all(|v| *v <= 0.0) {
            status = CpStatus::Feasible;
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

/// Ref. \[22\]'s view of a task-space problem (identity kinematics): repellers and waypoints as
/// squared distances, walls as nᵀx − b.
pub mod task_space {
    use super::{UtConstraints, UtKind};
    use tcpromp::optimize::ALPHA;
    use tcpromp::optimize::task_space::TaskSpaceProblem;

    /// The constraints of one step.
    #[derive(Debug, Clone)]
    pub struct TaskSpaceUt {
        n_dims: usize,
        items: Vec<Item>,
    }

    #[derive(Debug, Clone)]
    enum Item {
        Repeller {
            center: Vec<f64>,
            radius_sq: f64,
            alpha_c: f64,
            index: usize,
        },
        Wall {
            normal: Vec<f64>,
            offset: f64,
            index: usize,
        },
        Waypoint {
            point: Vec<f64>,
            tolerance_sq: f64,
            index: usize,
        },
        Limit {
            normal: Vec<f64>,
            offset: f64,
            label: String,
        },
    }

    /// One [`TaskSpaceUt`] per step: every repeller and wall at every step, waypoints at their
    /// step. α_c = `violation_probability_max` for repellers, 1 − 0.95 for walls and waypoints.
    /// With `problem.range_constraints`, the prior range μ⁰ ± 2σ⁰ of each dimension as two
    /// one-sided joint-limit constraints of ref. \[22\] with α_c = (1 − 0.95)/2 each, so that both
    /// methods ask for the same 95 % range probability.
    pub fn step_constraints(problem: &TaskSpaceProblem) -> Vec<TaskSpaceUt> {
        let f = &problem.file;
        let ranges = problem.prior_ranges();
        (0..problem.n_steps())
            .map(|t| {
                let mut items = Vec::new();
                if problem.range_constraints {
                    for (k, &(lo, hi)) in ranges[t].iter().enumerate() {
                        let mut e = vec![0.0; f.n_dims];
                        e[k] = 1.0;
                        items.push(Item::Limit {
                            normal: e.clone(),
                            offset: hi,
                            label: format!("range x{k} upper"),
                        });
                        e[k] = -1.0;
                        items.push(Item::Limit {
                            normal: e,
                            offset: -lo,
                            label: format!("range x{k} lower"),
                        });
                    }
                }
                for (i, r) in f.repellers.iter().enumerate() {
                    items.push(Item::Repeller {
                        center: r.center.clone(),
                        radius_sq: r.radius * r.radius,
                        alpha_c: f.violation_probability_max,
                        index: i,
                    });
                }
                for (i, w) in f.walls.iter().enumerate() {
                    items.push(Item::Wall {
                        normal: w.normal.clone(),
                        offset: w.offset,
                        index: i,
                    });
                }
                for (i, w) in f.waypoints.iter().enumerate() {
                    if w.step == t {
                        items.push(Item::Waypoint {
                            point: w.point.clone(),
                            tolerance_sq: w.tolerance * w.tolerance,
                            index: i,
                        });
                    }
                }
                TaskSpaceUt {
                    n_dims: f.n_dims,
                    items,
                }
            })
            .collect()
    }

    /// Runs ref. \[22\] on a task-space problem and builds the same report as Algorithm 1's.
    ///
    /// # Errors
    /// As [`super::optimize`] and [`TaskSpaceProblem::report`].
    pub fn run(
        problem: &TaskSpaceProblem,
        opts: &super::CpOptions,
        n_samples: usize,
        seed: u64,
    ) -> crate::Result<tcpromp::optimize::task_space::TaskSpaceReport> {
        let start = std::time::Instant::now();
        let sets = step_constraints(problem);
        let noise = vec![0.0; problem.n_dims()];
        let cp = super::CpProblem {
            basis: &problem.basis,
            w_mean0: &problem.w_mean,
            w_cov0: &problem.w_cov,
            noise_var: &noise,
            steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
        };
        let r = super::optimize(&cp, opts)?;
        let time_s = start.elapsed().as_secs_f64();
        let steps: Vec<serde_json::Value> = r
            .g
            .iter()
            .zip(&r.lambda)
            .enumerate()
            .map(|(t, (g, l))| {
                serde_json::json!({
                    "step": t,
                    "labels": (0..sets[t].n_constraints()).map(|j| sets[t].label(j)).collect::<Vec<_>>(),
                    "g": g,
                    "lambda": l,
                })
            })
            .collect();
        let details = serde_json::json!({
            "status": r.status,
            "rounds": r.rounds,
            "iterations": r.iterations,
            "evaluations": r.evaluations,
            "lbfgs_status": r.lbfgs_status,
            "optimized_parameters": r.optimized_parameters,
            "options": opts,
        });
        Ok(problem.report(
            "cpromp",
            &r.w_mean,
            &r.w_cov,
            time_s,
            r.optimized_parameters,
            r.status == super::CpStatus::Feasible,
            serde_json::Value::Array(steps),
            details,
            n_samples,
            seed,
        )?)
    }

    impl UtConstraints for TaskSpaceUt {
        fn dim(&self) -> usize {
            self.n_dims
        }
        fn n_constraints(&self) -> usize {
            self.items.len()
        }
        fn kind(&self, j: usize) -> UtKind {
            match &self.items[j] {
                Item::Repeller { radius_sq, .. } => UtKind::Repeller {
                    radius_sq: *radius_sq,
                },
                Item::Wall { .. } | Item::Limit { .. } => UtKind::Wall,
                Item::Waypoint { tolerance_sq, .. } => UtKind::Waypoint {
                    tolerance_sq: *tolerance_sq,
                },
            }
        }
        fn alpha_c(&self, j: usize) -> f64 {
            match &self.items[j] {
                Item::Repeller { alpha_c, .. } => *alpha_c,
                Item::Limit { .. } => 0.5 * (1.0 - ALPHA),
                _ => 1.0 - ALPHA,
            }
        }
        fn label(&self, j: usize) -> String {
            match &self.items[j] {
                Item::Repeller { index, .. } => format!("repeller {index}"),
                Item::Wall { index, .. } => format!("wall {index}"),
                Item::Waypoint { index, .. } => format!("waypoint {index}"),
                Item::Limit { label, .. } => label.clone(),
            }
        }
        fn value(&self, j: usize, x: &[f64], grad: &mut [f64]) -> f64 {
            match &self.items[j] {
                Item::Repeller { center: p, .. } | Item::Waypoint { point: p, .. } => {
                    let mut s = 0.0;
                    for k in 0..x.len() {
                        let e = x[k] - p[k];
                        grad[k] = 2.0 * e;
                        s += e * e;
                    }
                    s
                }
                Item::Wall { normal, offset, .. } | Item::Limit { normal, offset, .. } => {
                    grad.copy_from_slice(normal);
                    x.iter().zip(normal).map(|(a, b)| a * b).sum::<f64>() - offset
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Constraints of the gradient check: a repeller, a wall and a waypoint in 2-D.
    struct Mixed;

    impl UtConstraints for Mixed {
        fn dim(&self) -> usize {
            2
        }
        fn n_constraints(&self) -> usize {
            3
        }
        fn kind(&self, j: usize) -> UtKind {
            [
                UtKind::Repeller { radius_sq: 0.09 },
                UtKind::Wall,
                UtKind::Waypoint { tolerance_sq: 0.25 },
            ][j]
        }
        fn alpha_c(&self, j: usize) -> f64 {
            [1e-3, 0.05, 0.05][j]
        }
        fn label(&self, j: usize) -> String {
            format!("c{j}")
        }
        fn value(&self, j: usize, x: &[f64], g: &mut [f64]) -> f64 {
            match j {
                1 => {
                    g.copy_from_slice(&[0.6, 0.8]);
                    0.6 * x[0] + 0.8 * x[1] - 0.2
                }
                _ => {
                    let p = if j == 0 { [0.3, 0.1] } else { [0.0, 0.4] };
                    g[0] = 2.0 * (x[0] - p[0]);
                    g[1] = 2.0 * (x[1] - p[1]);
                    (x[0] - p[0]).powi(2) + (x[1] - p[1]).powi(2)
                }
            }
        }
    }

    #[test]
    fn loss_gradient_matches_central_differences() {
        let basis = DMatrix::from_fn(5, 3, |t, i| {
            let z = t as f64 / 4.0 - i as f64 / 2.0;
            (-4.0 * z * z).exp()
        });
        let m0 = DVector::from_fn(6, |i, _| 0.1 * i as f64 - 0.2);
        let v0 = DMatrix::from_fn(6, 6, |i, j| {
            if i == j {
                0.3
            } else {
                0.05 / (1.0 + (i + j) as f64)
            }
        });
        let steps: Vec<&dyn UtConstraints> = vec![&Mixed; 5];
        let problem = CpProblem {
            basis: &basis,
            w_mean0: &m0,
            w_cov0: &v0,
            noise_var: &[1e-3, 2e-3],
            steps,
        };
        let opts = CpOptions::default();
        let lambda: Vec<Vec<f64>> = (0..5).map(|t| vec![20.0 + t as f64, 3.0, 7.0]).collect();
        let chol0 = v0.clone().cholesky().unwrap();
        let loss = Loss::new(
            &problem,
            &opts,
            &lambda,
            chol0.inverse(),
            2.0 * chol0.l().diagonal().iter().map(|v| v.ln()).sum::<f64>(),
        );
        let mut l = chol0.l() * 0.8;
        l[(3, 1)] += 0.1;
        let x: Vec<f64> = m0
            .iter()
            .map(|v| v + 0.05)
            .chain(pack_cholesky(&l))
            .collect();
        let mut g = vec![0.0; x.len()];
        loss.value_and_gradient(&x, &mut g);
        let mut tmp = vec![0.0; x.len()];
        let h = 1e-6;
        for i in 0..x.len() {
            let mut xp = x.clone();
            xp[i] += h;
            let fp = loss.value_and_gradient(&xp, &mut tmp);
            xp[i] -= 2.0 * h;
            let fm = loss.value_and_gradient(&xp, &mut tmp);
            let fd = (fp - fm) / (2.0 * h);
            assert!(
                (fd - g[i]).abs() < 1e-5 * (1.0 + g[i].abs()),
                "x_{i}: {} vs {fd}",
                g[i]
            );
        }
    }

    /// Largest |a − b| / (1 + |b|) over two vectors.
    fn max_rel(a: &[f64], b: &[f64]) -> f64 {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs() / (1.0 + y.abs()))
            .fold(0.0, f64::max)
    }

    /// The fast evaluation reproduces the reference path (loss, g values, gradient) on three dofs
    /// with every constraint kind, at a point away from the prior, and without gradient.
    #[test]
    fn fast_loss_matches_the_reference_path() {
        /// Mixed in 3-D with the third coordinate in the wall and the repeller.
        struct Mixed3;
        impl UtConstraints for Mixed3 {
            fn dim(&self) -> usize {
                3
            }
            fn n_constraints(&self) -> usize {
                4
            }
            fn kind(&self, j: usize) -> UtKind {
                [
                    UtKind::Wall,
                    UtKind::Repeller { radius_sq: 0.04 },
                    UtKind::Waypoint { tolerance_sq: 0.3 },
                    UtKind::Wall,
                ][j]
            }
            fn alpha_c(&self, j: usize) -> f64 {
                [0.05, 1e-3, 0.05, 0.025][j]
            }
            fn label(&self, j: usize) -> String {
                format!("c{j}")
            }
            fn value(&self, j: usize, x: &[f64], g: &mut [f64]) -> f64 {
                match j {
                    0 => {
                        g.copy_from_slice(&[0.6, 0.0, 0.8]);
                        0.6 * x[0] + 0.8 * x[2] - 0.1
                    }
                    3 => {
                        g.copy_from_slice(&[0.0, -1.0, 0.0]);
                        -x[1] - 0.5
                    }
                    _ => {
                        let p = if j == 1 {
                            [0.2, 0.1, 0.0]
                        } else {
                            [0.0, 0.4, 0.1]
                        };
                        let mut v = 0.0;
                        for k in 0..3 {
                            g[k] = 2.0 * (x[k] - p[k]);
                            v += (x[k] - p[k]).powi(2);
                        }
                        v
                    }
                }
            }
        }
        let (n_steps, k_b) = (9, 4);
        let basis = DMatrix::from_fn(n_steps, k_b, |t, i| {
            let z = t as f64 / (n_steps - 1) as f64 - i as f64 / (k_b - 1) as f64;
            (-6.0 * z * z).exp()
        });
        let n_w = 3 * k_b;
        let m0 = DVector::from_fn(n_w, |i, _| 0.07 * i as f64 - 0.3);
        let v0 = DMatrix::from_fn(n_w, n_w, |i, j| {
            if i == j {
                0.2 + 0.01 * i as f64
            } else {
                0.03 / (1.0 + (i as f64 - j as f64).abs())
            }
        });
        let problem = CpProblem {
            basis: &basis,
            w_mean0: &m0,
            w_cov0: &v0,
            noise_var: &[1e-3, 2e-3, 5e-4],
            steps: vec![&Mixed3; n_steps],
        };
        let opts = CpOptions::default();
        let lambda: Vec<Vec<f64>> = (0..n_steps)
            .map(|t| vec![20.0, 5.0 + t as f64, 7.0, 0.5])
            .collect();
        let loss = CpLoss::new(&problem, &opts, &lambda).unwrap();
        let mut x = loss.initial_point().unwrap();
        for (i, v) in x.iter_mut().enumerate() {
            *v += 0.03 * ((i * 7 % 11) as f64 - 5.0) / 5.0;
        }
        let mut g_fast = vec![0.0; x.len()];
        let mut g_ref = vec![0.0; x.len()];
        let (f_fast, gs_fast) = loss.evaluate(&x, Some(&mut g_fast));
        let (f_ref, gs_ref) = loss.evaluate_reference(&x, Some(&mut g_ref));
        assert!(f_ref.is_finite());
        assert!(
            (f_fast - f_ref).abs() <= 1e-12 * (1.0 + f_ref.abs()),
            "{f_fast} vs {f_ref}"
        );
        assert!(
            g_ref.iter().any(|v| v.abs() > 1e-3),
            "the gradient must not vanish"
        );
        let gs = |v: &Vec<Vec<f64>>| v.iter().flatten().copied().collect::<Vec<_>>();
        assert!(max_rel(&gs(&gs_fast), &gs(&gs_ref)) < 1e-12);
        assert!(
            max_rel(&g_fast, &g_ref) < 1e-10,
            "{}",
            max_rel(&g_fast, &g_ref)
        );
        let (f_only, gs_only) = loss.evaluate(&x, None);
        assert!((f_only - f_ref).abs() <= 1e-12 * (1.0 + f_ref.abs()));
        assert!(max_rel(&gs(&gs_only), &gs(&gs_ref)) < 1e-12);
    }

    #[test]
    fn ut_weights_sum_to_one_and_reproduce_a_linear_map() {
        for (n, kappa) in [(2, -1.0), (2, 0.0), (7, -1.0)] {
            let w = UtWeights::new(n, 0.1, 2.0, kappa);
            let total = w.wm0 + 2.0 * n as f64 * w.wi;
            assert!((total - 1.0).abs() < 1e-9, "n {n}: {total}");
            // Variance of a linear map y = x_0 with S = I: Σ W_c (±spread)² = 2 W_i spread² = 1.
            assert!((2.0 * w.wi * w.spread * w.spread - 1.0).abs() < 1e-9);
        }
    }
}
