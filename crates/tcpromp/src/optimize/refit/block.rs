//! One dof's covariance block fit of the refit (module header of [`super`], "Covariance"):
//! the packed lower-triangular factor C, its objective and L-BFGS fit, and the QR-based
//! factors that keep every block positive definite by construction.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | C | packed `x` | log-diagonal and strict lower triangle, C = I at the prior |
//! | B = Ψ L | `BlockFit::b` | whitened basis of the dof |
//! | r_t | residual | ½ ln((\|Cᵀ b_t\|² + σ_n²) / τ_t) |
//! | w₊ | `above_weight` | weight of r_t² where r_t > 0 (1 where r_t ≤ 0) |
//! | L Lᵀ = A Aᵀ | [`lower_factor`] | lower-triangular factor from a QR of Aᵀ |

use super::*;

/// Number of free entries of an n × n lower-triangular factor.
pub(super) fn n_tri(n: usize) -> usize {
    n * (n + 1) / 2
}

/// Packs L (lower-triangular, positive diagonal) into (log-diagonal, strict lower row-major).
pub fn pack_cholesky(l: &DMatrix<f64>) -> Vec<f64> {
    let n = l.nrows();
    let mut x = Vec::with_capacity(n_tri(n));
    for i in 0..n {
        x.push(l[(i, i)].ln());
    }
    for i in 0..n {
        for j in 0..i {
            x.push(l[(i, j)]);
        }
    }
    x
}

/// Inverse of [`pack_cholesky`].
pub fn unpack_cholesky(x: &[f64], n: usize, l: &mut DMatrix<f64>) {
    l.fill(0.0);
    for i in 0..n {
        l[(i, i)] = x[i].exp();
    }
    let mut p = n;
    for i in 0..n {
        for j in 0..i {
            l[(i, j)] = x[p];
            p += 1;
        }
    }
}

/// Chain rule from ∂f/∂L (dense, only the lower triangle used) to the packed parameters.
pub fn pack_cholesky_gradient(g_l: &DMatrix<f64>, l: &DMatrix<f64>, out: &mut [f64]) {
    let n = l.nrows();
    for i in 0..n {
        out[i] = g_l[(i, i)] * l[(i, i)];
    }
    let mut p = n;
    for i in 0..n {
        for j in 0..i {
            out[p] = g_l[(i, j)];
            p += 1;
        }
    }
}

/// One dof's covariance block fit over the packed lower-triangular factor C (log-diagonal):
/// Σ_kk = L C Cᵀ Lᵀ, C = I at the prior. f(C) = ½ Σ_t w_t r_t² + β KL(N(0, Σ_kk) ‖ N(0, Σ_kk⁰))
/// (w_t = w₊ where r_t > 0, else 1) with
/// r_t = ½ ln((|Cᵀ b_t|² + σ_n²) / τ_t) (b_t row t of B = Ψ L, τ_t the target variance) and
/// KL = ½ [|C|²_F − K − 2 Σ ln C_ii].
struct BlockFit {
    /// B = Ψ L, `n_steps × n_basis`.
    b: DMatrix<f64>,
    /// Bᵀ, column-major (`bt[t * n_basis + i]` = B_ti): the gradient's products run along
    /// B's rows.
    bt: Vec<f64>,
    /// σ_n² of the dof.
    noise: f64,
    /// Target total variances τ_t (raised where unreachable), length `n_steps`.
    target: DVector<f64>,
    /// β.
    kl_weight: f64,
    /// w₊ per step: the weight of a residual whose variance is above its target (r_t > 0).
    above_weight: Vec<f64>,
}

impl BlockFit {
    fn new(
        b: DMatrix<f64>,
        noise: f64,
        target: DVector<f64>,
        kl_weight: f64,
        above_weight: Vec<f64>,
    ) -> Self {
        let bt = b.transpose().as_slice().to_vec();
        Self {
            b,
            bt,
            noise,
            target,
            kl_weight,
            above_weight,
        }
    }

    fn n(&self) -> usize {
        self.b.ncols()
    }
}

impl Objective for BlockFit {
    fn dim(&self) -> usize {
        n_tri(self.n())
    }

    /// The products use C's triangle only (V = B C: column j sums B's columns i ≥ j; ∂f/∂C
    /// is needed on the lower triangle only), half the work of dense products.
    fn value_and_gradient(&self, x: &[f64], grad: &mut [f64]) -> f64 {
        let n = self.n();
        let nt = self.b.nrows();
        let b = self.b.as_slice();
        // Unpacked C, column-major (only the lower triangle is read).
        let mut c = vec![0.0; n * n];
        for i in 0..n {
            c[i * n + i] = x[i].exp();
        }
        let mut p = n;
        for i in 0..n {
            for j in 0..i {
                c[j * n + i] = x[p];
                p += 1;
            }
        }
        // V = B C, column by column.
        let mut v = vec![0.0; nt * n];
        for j in 0..n {
            let vj = &mut v[j * nt..(j + 1) * nt];
            for i in j..n {
                let cij = c[j * n + i];
                let bi = &b[i * nt..(i + 1) * nt];
                for (vt, bt) in vj.iter_mut().zip(bi) {
                    *vt += cij * bt;
                }
            }
        }
        // s_t, r_t and the row weights r_t / s_t.
        let mut s = vec![self.noise; nt];
        for j in 0..n {
            for (st, vt) in s.iter_mut().zip(&v[j * nt..(j + 1) * nt]) {
                *st += vt * vt;
            }
        }
        let mut value = 0.0;
        for ((st, tau), wa) in s.iter_mut().zip(self.target.iter()).zip(&self.above_weight) {
            let r = 0.5 * (*st / tau).ln();
            let w = if r > 0.0 { *wa } else { 1.0 };
            value += 0.5 * w * r * r;
            *st = w * r / *st;
        }
        // ∂(½ Σ r_t²)/∂C = Bᵀ diag(r/s) V, lower triangle; then the KL term.
        let beta = self.kl_weight;
        let mut kl = -(n as f64);
        for j in 0..n {
            let vj = &mut v[j * nt..(j + 1) * nt];
            for (vt, wt) in vj.iter_mut().zip(&s) {
                *vt *= wt;
            }
        }
        // Column j of ∂/∂C (rows i ≥ j) as Σ_t v_tj (B_t,j.., one row of B): the same sums as
        // the dot products b_iᵀ v_j, term by term in the same order, but along contiguous rows,
        // so they vectorise (a dot product's running sum does not).
        let bt = self.bt.as_slice();
        let mut g = vec![0.0; n * n];
        for j in 0..n {
            let vj = &v[j * nt..(j + 1) * nt];
            let gj = &mut g[j * n + j..(j + 1) * n];
            for (t, vt) in vj.iter().enumerate() {
                let row = &bt[t * n + j..(t + 1) * n];
                for (gi, bti) in gj.iter_mut().zip(row) {
                    *gi += bti * vt;
                }
            }
            for i in j..n {
                let cij = c[j * n + i];
                kl += cij * cij;
                g[j * n + i] += beta * cij;
            }
        }
        for i in 0..n {
            let cii = c[i * n + i];
            kl -= 2.0 * cii.ln();
            g[i * n + i] -= beta / cii;
            grad[i] = g[i * n + i] * cii;
        }
        value += 0.5 * beta * kl;
        let mut p = n;
        for i in 0..n {
            for j in 0..i {
                grad[p] = g[j * n + i];
                p += 1;
            }
        }
        value
    }
}

/// One dof's block fit as its factor fits see it: the whitened basis B = Ψ L_k, σ_n², the
/// target σ_t* per step, and k (for error messages).
#[derive(Clone, Copy)]
pub(super) struct Block<'a> {
    pub(super) b: &'a DMatrix<f64>,
    pub(super) noise: f64,
    pub(super) sigma_target: &'a [f64],
    pub(super) k: usize,
}

/// What a factor fit returns: the lower-triangular C (before the eigenvalue floor), its
/// iterations (or sweeps), how it ended, and how many targets were raised.
pub(super) struct Factor {
    pub(super) c: DMatrix<f64>,
    pub(super) iterations: usize,
    pub(super) status: LbfgsStatus,
    pub(super) raised: usize,
}

/// One dof's fitted block: L_k, L_k C_k, and the solver's outcome.
pub(super) struct BlockResult {
    pub(super) l: DMatrix<f64>,
    pub(super) lc: DMatrix<f64>,
    pub(super) iterations: usize,
    pub(super) status: LbfgsStatus,
    pub(super) raised: usize,
    /// The block objective ½ Σ_t r_t² + β KL at the fitted (floored) block.
    pub(super) objective: f64,
}

/// The lower-triangular factor L with a positive diagonal of L Lᵀ = A Aᵀ, for A with at least as
/// many columns as rows, from the QR decomposition Aᵀ = Q R (L = Rᵀ, columns' signs fixed). It
/// never forms A Aᵀ, so it does not fail in rounding where a Cholesky of a badly conditioned
/// A Aᵀ can (a block shrunk by 10⁻⁶ in one pass and again in the next); only a row of A that is
/// zero or underflows leaves no factor.
pub(super) fn lower_factor(a: &DMatrix<f64>, what: &str) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let r = a.transpose().qr().r();
    let mut l = r.transpose();
    for j in 0..n {
        let d = l[(j, j)];
        if !(d.is_finite() && d != 0.0) {
            return Err(Error::NotPositiveDefinite {
                what: what.into(),
                reason: format!(
                    "its factor's diagonal entry {j} is {d} (a direction without variance); raise max_shrink"
                ),
            });
        }
        if d < 0.0 {
            l.column_mut(j).neg_mut();
        }
    }
    Ok(l)
}

/// The residuals do not see every direction of C: floors the eigenvalues of C Cᵀ (the block in
/// the prior's coordinates) at `max_shrink`, so Σ_kk* ⪰ max_shrink · Σ_kk⁰; returns C unchanged
/// when none is below.
pub(super) fn floor_eigenvalues(
    c: DMatrix<f64>,
    opts: &RefitOptions,
    k: usize,
) -> Result<DMatrix<f64>> {
    let x = &c * c.transpose();
    // X − δ I with a Cholesky factor: every eigenvalue is above δ, nothing to floor (the
    // eigendecomposition below costs ≈ 10× the fit's own factorisations).
    let mut shifted = x.clone();
    for i in 0..shifted.nrows() {
        shifted[(i, i)] -= opts.max_shrink;
    }
    if shifted.cholesky().is_some() {
        return Ok(c);
    }
    let eig = nalgebra::SymmetricEigen::new((&x + x.transpose()) * 0.5);
    // NaN eigenvalues leave C as it is (as `min ≥ δ` does).
    if eig.eigenvalues.min() >= opts.max_shrink || eig.eigenvalues.min().is_nan() {
        return Ok(c);
    }
    let mut vs = eig.eigenvectors.clone();
    for (mut col, lam) in vs.column_iter_mut().zip(eig.eigenvalues.iter()) {
        col *= lam.max(opts.max_shrink).sqrt();
    }
    // The factor of V Vᵀ from V itself (QR), not from a Cholesky of the product.
    lower_factor(
        &vs,
        &format!("the refitted block {k} of the weight covariance Σ_w*"),
    )
}

/// Fits dof k's covariance block, given the lower-triangular factor `l` of its prior block, by
/// the fit `opts.covariance` names: the L-BFGS factor fit ([`lbfgs_factor`]), the
/// conditioning ([`super::condition::condition_factor`]) or the stationary family's Newton fit
/// ([`super::stationary::stationary_factor`]); then the eigenvalue floor.
pub(super) fn fit_block(
    basis: &DMatrix<f64>,
    l: DMatrix<f64>,
    noise: f64,
    sigma_target: &[f64],
    opts: &RefitOptions,
    k: usize,
) -> Result<BlockResult> {
    let b = basis * &l;
    let block = Block {
        b: &b,
        noise,
        sigma_target,
        k,
    };
    let Factor {
        c,
        iterations,
        status,
        raised,
    } = match opts.covariance {
        CovarianceFit::BlockLbfgs => lbfgs_factor(block, opts),
        CovarianceFit::Conditioning => super::condition::condition_factor(block, opts)?,
        CovarianceFit::Stationary => super::stationary::stationary_factor(block, opts)?,
    };
    let c = floor_eigenvalues(c, opts, k)?;
    let objective = block_objective(&b, noise, sigma_target, opts, &c);
    Ok(BlockResult {
        lc: &l * c,
        l,
        iterations,
        status,
        raised,
        objective,
    })
}

/// The target total variances τ_t of a block fit on the whitened basis `b`, each raised to
/// max((1 + κ) σ_n², σ_n² + δ · prior variance) where it is below (module header of [`super`],
/// "Unreachable targets"), and how many were raised.
pub(super) fn raised_targets(
    b: &DMatrix<f64>,
    noise: f64,
    sigma_target: &[f64],
    opts: &RefitOptions,
) -> (DVector<f64>, usize) {
    let mut raised = 0;
    let target = DVector::from_fn(sigma_target.len(), |t, _| {
        let prior_var = b.row(t).norm_squared();
        let floor = (noise * (1.0 + opts.noise_margin)).max(noise + opts.max_shrink * prior_var);
        let s2 = sigma_target[t] * sigma_target[t];
        if s2 < floor {
            raised += 1;
            floor
        } else {
            s2
        }
    });
    (target, raised)
}

/// A step's target counts as changed ([`RefitOptions::above_changed_only`]) when
/// |ln(τ_t / v_t⁰)| is above this (v_t⁰ the prior block's variance at t; the unchanged steps'
/// targets are the prior's marginals, equal to rounding).
pub(super) const CHANGED_TOL: f64 = 1e-9;

/// w₊ per step ([`RefitOptions::above_weight`]): at every step, or with
/// [`RefitOptions::above_changed_only`] at the changed steps only (1 elsewhere).
pub(super) fn above_weights(
    b: &DMatrix<f64>,
    noise: f64,
    target: &DVector<f64>,
    opts: &RefitOptions,
) -> Vec<f64> {
    (0..target.len())
        .map(|t| {
            let changed = ((b.row(t).norm_squared() + noise) / target[t]).ln().abs() > CHANGED_TOL;
            if changed || !opts.above_changed_only {
                opts.above_weight
            } else {
                1.0
            }
        })
        .collect()
}

/// The block objective ½ Σ_t r_t² + β KL (whatever fit made C) at the lower-triangular factor
/// `c` with a positive diagonal.
pub(super) fn block_objective(
    b: &DMatrix<f64>,
    noise: f64,
    sigma_target: &[f64],
    opts: &RefitOptions,
    c: &DMatrix<f64>,
) -> f64 {
    let (target, _) = raised_targets(b, noise, sigma_target, opts);
    let above = above_weights(b, noise, &target, opts);
    let fit = BlockFit::new(b.clone(), noise, target, opts.kl_weight, above);
    let x = pack_cholesky(c);
    let mut g = vec![0.0; x.len()];
    fit.value_and_gradient(&x, &mut g)
}

/// The factor C of the L-BFGS block fit (module header of [`super`], "Covariance") on the
/// whitened basis `b`, with its iterations, status and number of raised targets.
fn lbfgs_factor(block: Block, opts: &RefitOptions) -> Factor {
    let Block {
        b,
        noise,
        sigma_target,
        ..
    } = block;
    let (target, raised) = raised_targets(b, noise, sigma_target, opts);
    let n = b.ncols();
    let above = above_weights(b, noise, &target, opts);
    let fit = BlockFit::new(b.clone(), noise, target, opts.kl_weight, above);
    let x0 = pack_cholesky(&DMatrix::identity(n, n));
    let (x, iterations, status) = minimize_block(&fit, x0, opts);
    let mut c = DMatrix::zeros(n, n);
    unpack_cholesky(&x, n, &mut c);
    Factor {
        c,
        iterations,
        status,
        raised,
    }
}

/// How often the block fit's progress rule ([`RefitOptions::progress_tol`]) looks: every this
/// many L-BFGS iterations.
pub const PROGRESS_WINDOW: usize = 10;

/// L-BFGS on the block objective from `x0`: one run to the iteration cap, or with
/// [`RefitOptions::progress_tol`] ρ > 0 runs of [`PROGRESS_WINDOW`] iterations that share their
/// curvature pairs (the same iterates as one run, one evaluation more per window), stopped
/// (`Converged`) once a window lowers f by at most ρ (f₀ − f), f₀ the prior's. Returns the point,
/// the iterations and the status.
fn minimize_block(
    fit: &BlockFit,
    x0: Vec<f64>,
    opts: &RefitOptions,
) -> (Vec<f64>, usize, LbfgsStatus) {
    let rho = opts.progress_tol;
    if rho.is_nan() || rho <= 0.0 {
        let res = lbfgs::minimize(fit, &x0, &opts.lbfgs);
        return (res.x, res.iterations, res.status);
    }
    let mut x = x0;
    let mut g = vec![0.0; x.len()];
    let f0 = fit.value_and_gradient(&x, &mut g);
    let (mut memory, mut ws) = (LbfgsMemory::default(), LbfgsWorkspace::default());
    let (mut f_prev, mut iterations) = (f0, 0);
    let max_iters = opts.lbfgs.max_iters;
    while iterations < max_iters {
        let window = LbfgsOptions {
            max_iters: PROGRESS_WINDOW.min(max_iters - iterations),
            ..opts.lbfgs.clone()
        };
        let s = lbfgs::minimize_warm_in(
            fit,
            &x,
            &window,
            &mut memory,
            lbfgs::LINE_SEARCH_EVALUATIONS,
            &mut ws,
        );
        x.copy_from_slice(ws.x());
        iterations += s.iterations;
        if s.status != LbfgsStatus::MaxIters {
            return (x, iterations, s.status);
        }
        if f_prev - s.value <= rho * (f0 - s.value) {
            return (x, iterations, LbfgsStatus::Converged);
        }
        f_prev = s.value;
    }
    (x, iterations, LbfgsStatus::MaxIters)
}

#[cfg(test)]
mod tests;
