//! The first, straightforward evaluation of ref. \[22\]'s loss, kept as the oracle of the tests:
//! every constraint's map evaluated at every sigma point separately, Σ_t formed as a dense
//! product, and the chain rule into L applied step by step. [`super::CpLoss::evaluate`] computes
//! the same loss and gradient (up to rounding) much faster; the tests compare the two.

use super::UtKind;
use super::loss::{Loss, StepOut};
use super::unscented::{MarginalRoot, UtWeights, g_of_moments};
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use tcpromp::optimize::refit::{pack_cholesky_gradient, unpack_cholesky};

/// A step's UT result with its A_t = Ψ_t L and the root S_t of Σ_t (None: Σ_t not positive
/// definite).
type StepWork = (StepOut, DMatrix<f64>, MarginalRoot);

impl Loss<'_> {
    /// Marginal of step t: μ_t, A_t = Ψ_t L (d × n_w), Σ_t = A Aᵀ + Σ_n.
    fn marginal_reference(
        &self,
        t: usize,
        m: &DVector<f64>,
        l: &DMatrix<f64>,
    ) -> (DVector<f64>, DMatrix<f64>, DMatrix<f64>) {
        let k_b = self.problem.basis.ncols();
        let d = self.n_dofs();
        let phi = self.problem.basis.row(t);
        let mut mu = DVector::zeros(d);
        let mut a = DMatrix::zeros(d, self.n_w);
        for k in 0..d {
            mu[k] = phi.dot(&m.rows(k * k_b, k_b).transpose());
            let rows = l.rows(k * k_b, k_b);
            a.row_mut(k).copy_from(&(phi * rows));
        }
        let mut sigma = &a * a.transpose();
        for k in 0..d {
            sigma[(k, k)] += self.problem.noise_var[k];
        }
        (mu, a, sigma)
    }

    /// UT of every constraint at one step, for the multipliers `lambda_t`.
    fn step_reference(
        &self,
        t: usize,
        mu: &DVector<f64>,
        s: &DMatrix<f64>,
        lambda_t: &[f64],
        with_gradient: bool,
    ) -> StepOut {
        let cons = self.problem.steps[t];
        let d = mu.len();
        let mut out = StepOut {
            loss: 0.0,
            d_mu: DVector::zeros(d),
            d_s: DMatrix::zeros(d, d),
            g: vec![0.0; cons.n_constraints()],
        };
        let n_pts = 2 * d + 1;
        let mut y = vec![0.0; n_pts];
        let mut dy = vec![DVector::zeros(d); n_pts];
        let mut x = DVector::zeros(d);
        let mut grad = vec![0.0; d];
        for (j, &lambda_j) in lambda_t.iter().enumerate().take(cons.n_constraints()) {
            let kind = cons.kind(j);
            let kappa = match kind {
                UtKind::Wall => self.opts.ut_kappa,
                _ => self.opts.ut_kappa_distance,
            };
            let w = UtWeights::new(
                d,
                self.opts.ut_alpha,
                self.opts.ut_beta,
                kappa,
                self.opts.ut_scheme,
            );
            for i in 0..n_pts {
                x.copy_from(mu);
                if i > 0 {
                    let col = (i - 1) % d;
                    let sign = if i <= d { 1.0 } else { -1.0 };
                    x.axpy(sign * w.spread, &s.column(col), 1.0);
                }
                y[i] = cons.value(j, x.as_slice(), &mut grad);
                dy[i].copy_from_slice(&grad);
            }
            let wm = |i: usize| if i == 0 { w.wm0 } else { w.wi };
            let wc = |i: usize| if i == 0 { w.wc0 } else { w.wi };
            let e: f64 = (0..n_pts).map(|i| wm(i) * y[i]).sum();
            let v: f64 = (0..n_pts).map(|i| wc(i) * (y[i] - e).powi(2)).sum();
            let (g, dg_de, dg_dv) = g_of_moments(kind, cons.alpha_c(j), e, v);
            out.g[j] = g;
            out.loss += lambda_j * g;
            if with_gradient && (dg_de != 0.0 || dg_dv != 0.0) {
                // dV/dy_i = 2 W_c,i (y_i − E) − 2 (Σ_k W_c,k (y_k − E)) W_m,i
                let sum_wc: f64 = (0..n_pts).map(|i| wc(i) * (y[i] - e)).sum();
                for i in 0..n_pts {
                    let dv_dy = 2.0 * wc(i) * (y[i] - e) - 2.0 * sum_wc * wm(i);
                    let dl_dy = lambda_j * (dg_de * wm(i) + dg_dv * dv_dy);
                    out.d_mu.axpy(dl_dy, &dy[i], 1.0);
                    if i > 0 {
                        let col = (i - 1) % d;
                        let sign = if i <= d { 1.0 } else { -1.0 };
                        let mut c = out.d_s.column_mut(col);
                        c.axpy(dl_dy * sign * w.spread, &dy[i], 1.0);
                    }
                }
            }
        }
        out
    }

    pub(super) fn evaluate_reference(
        &self,
        x: &[f64],
        grad: Option<&mut [f64]>,
    ) -> (f64, Vec<Vec<f64>>) {
        let n_w = self.n_w;
        let k_b = self.problem.basis.ncols();
        let d = self.n_dofs();
        let m = DVector::from_column_slice(&x[..n_w]);
        let mut l = DMatrix::zeros(n_w, n_w);
        unpack_cholesky(&x[n_w..], n_w, &mut l);
        let with_gradient = grad.is_some();
        // KL(N(m, LLᵀ) ‖ N(m⁰, V⁰)).
        let diff = &m - self.problem.w_mean0;
        let inv_diff = &self.cov0_inv * &diff;
        let inv_l = &self.cov0_inv * &l;
        let trace: f64 = inv_l.component_mul(&l).sum();
        let log_det = 2.0 * l.diagonal().iter().map(|v| v.ln()).sum::<f64>();
        let kl = 0.5 * (trace + diff.dot(&inv_diff) - n_w as f64 + self.log_det0 - log_det);
        let n_steps = self.problem.steps.len();
        let outs: Vec<Option<StepWork>> = (0..n_steps)
            .into_par_iter()
            .map(|t| {
                let (mu, a, sigma) = self.marginal_reference(t, &m, &l);
                let root = MarginalRoot::new(&sigma, self.opts.ut_scheme)?;
                let out = self.step_reference(t, &mu, &root.s, &self.lambda[t], with_gradient);
                Some((out, a, root))
            })
            .collect();
        let mut loss = kl;
        let mut gs = Vec::with_capacity(n_steps);
        for o in &outs {
            match o {
                Some((out, _, _)) => {
                    loss += out.loss;
                    gs.push(out.g.clone());
                }
                None => return (f64::INFINITY, Vec::new()),
            }
        }
        if let Some(grad) = grad {
            let mut g_m = inv_diff;
            // ∂KL/∂L = V⁰⁻¹ L − diag(1/L_ii)
            let mut g_l = inv_l;
            for i in 0..n_w {
                g_l[(i, i)] -= 1.0 / l[(i, i)];
            }
            for (t, o) in outs.into_iter().enumerate() {
                let (out, a, root) = o.expect("checked above");
                let phi = self.problem.basis.row(t);
                for k in 0..d {
                    let mut rows = g_m.rows_mut(k * k_b, k_b);
                    rows.axpy(out.d_mu[k], &phi.transpose(), 1.0);
                }
                let sig_bar = root.backward(&out.d_s);
                let sym = (&sig_bar + sig_bar.transpose()) * 0.5;
                // Σ = A Aᵀ: ∂/∂A = 2 Σ̄_sym A; A = Ψ_t L: ∂/∂L[block k] += φᵀ (∂/∂A)[k, :]
                let g_a = sym * &a * 2.0;
                for k in 0..d {
                    let mut rows = g_l.rows_mut(k * k_b, k_b);
                    rows.ger(1.0, &phi.transpose(), &g_a.row(k).transpose(), 1.0);
                }
            }
            grad[..n_w].copy_from_slice(g_m.as_slice());
            pack_cholesky_gradient(&g_l, &l, &mut grad[n_w..]);
        }
        (loss, gs)
    }
}
