//! Ref. \[22\]'s loss and its analytic gradient for fixed multipliers: KL to the prior plus
//! Σ λ g through the unscented transform of every step's marginal (the fast path of [`super`]'s
//! header; `reference.rs` is its oracle).

use super::unscented::{MarginalRoot, UtWeights, g_of_moments};
use super::{CpOptions, CpProblem, UtConstraints, UtKind, prior, validate};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use tcpromp::optimize::lbfgs::Objective;
use tcpromp::optimize::refit::{pack_cholesky, pack_cholesky_gradient, unpack_cholesky};

/// What the loss needs of one step's constraints, read once: each constraint's kind, α_c and
/// UT group (0: κ, walls and limits; 1: κ_distance, repellers and waypoints).
pub(super) struct StepInfo {
    pub(super) kinds: Vec<UtKind>,
    pub(super) alpha_c: Vec<f64>,
    pub(super) group: Vec<usize>,
    /// `wanted[g][j]`: constraint j belongs to group g.
    pub(super) wanted: [Vec<bool>; 2],
    /// Every constraint (the shared centre sigma point).
    pub(super) all: Vec<bool>,
}

impl StepInfo {
    pub(super) fn new(cons: &dyn UtConstraints) -> Self {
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
pub(super) struct Loss<'a> {
    pub(super) problem: &'a CpProblem<'a>,
    /// The options (the UT scheme; the reference path reads them all).
    pub(super) opts: &'a CpOptions,
    pub(super) lambda: &'a [Vec<f64>],
    /// V⁰⁻¹ and ln det V⁰.
    pub(super) cov0_inv: DMatrix<f64>,
    pub(super) log_det0: f64,
    pub(super) n_w: usize,
    /// The constraints' kinds and groups, per step.
    pub(super) info: Vec<StepInfo>,
    /// UT weights of the two groups (κ, κ_distance).
    pub(super) weights: [UtWeights; 2],
    /// n_w × n_w buffers (L, V⁰⁻¹ L) kept from one evaluation to the next: fresh ones cost
    /// page faults every time (≈ 10 % of an evaluation).
    pub(super) pool: std::sync::Mutex<Vec<DMatrix<f64>>>,
}

/// Per-step result of the UT: loss contribution, ∂/∂μ_t, ∂/∂S_t (d × d), and the g values.
pub(super) struct StepOut {
    pub(super) loss: f64,
    pub(super) d_mu: DVector<f64>,
    pub(super) d_s: DMatrix<f64>,
    pub(super) g: Vec<f64>,
}

/// A step's UT result with the stacked rows of ∂loss/∂A_t (None without gradient).
pub(super) type StepResult = (StepOut, Option<DVector<f64>>);

impl<'a> Loss<'a> {
    pub(super) fn new(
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
            weights: kappas
                .map(|k| UtWeights::new(d, opts.ut_alpha, opts.ut_beta, k, opts.ut_scheme)),
            pool: std::sync::Mutex::new(Vec::new()),
        }
    }

    pub(super) fn n_dofs(&self) -> usize {
        self.n_w / self.problem.basis.ncols()
    }

    /// The lower block triangle of V⁰⁻¹ L (blocks of the dofs; the rest is left 0): all that
    /// tr(V⁰⁻¹ L Lᵀ) = Σ (V⁰⁻¹ L) ∘ L and the packed gradient read, since L is lower
    /// triangular. Column block b of V⁰⁻¹ L only needs rows b·K.. of L: 140 of the dense
    /// product's 343 block products for 7 dofs.
    /// An n_w × n_w buffer from the pool (contents unspecified) or a new one.
    pub(super) fn take_buffer(&self) -> DMatrix<f64> {
        let mut pool = self.pool.lock().unwrap_or_else(|p| p.into_inner());
        pool.pop()
            .unwrap_or_else(|| DMatrix::zeros(self.n_w, self.n_w))
    }

    pub(super) fn return_buffer(&self, m: DMatrix<f64>) {
        let mut pool = self.pool.lock().unwrap_or_else(|p| p.into_inner());
        pool.push(m);
    }

    pub(super) fn prior_inverse_times_factor(&self, l: &DMatrix<f64>) -> DMatrix<f64> {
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
    pub(super) fn step(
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
    pub(super) fn stack_offsets(&self) -> Vec<usize> {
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
    pub(super) fn step_with_marginal(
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
        let root = MarginalRoot::new(&sigma, self.opts.ut_scheme)?;
        let out = self.step(t, &mu, &root.s, &self.lambda[t], with_gradient);
        if !with_gradient {
            return Some((out, None));
        }
        let sig_bar = root.backward(&out.d_s);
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

    pub(super) fn evaluate(&self, x: &[f64], grad: Option<&mut [f64]>) -> (f64, Vec<Vec<f64>>) {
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
    /// As [`super::optimize`]: inconsistent sizes or a prior covariance without Cholesky factor; also a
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

    /// The starting point of [`super::optimize`]: (m⁰, packed chol V⁰).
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
    /// rule): the oracle [`CpLoss::evaluate`] is tested against. Much slower. Only in this
    /// crate's tests and with the `oracle` feature.
    #[cfg(any(test, feature = "oracle"))]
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
