//! Learning a ProMP from demonstrations: ridge regression per trajectory and joint, then the
//! Gaussian over the weights (paper §2.1.2, method.md §4), and its options.

use super::*;

/// Default ridge coefficient λ of the per-trajectory regression (dimensionless; Φ has entries in
/// [0, 1]). With K = 35 > T = 30 the normal matrix ΦᵀΦ is singular, so λ picks the minimum-norm
/// weights; 1e-8 keeps the Cholesky factor well conditioned (κ ≈ 1e8) and biases the fit by less
/// than 1e-8 rad.
pub const DEFAULT_RIDGE: f64 = 1e-8;

/// Default ε (rad²) of the weight-covariance regulariser Σ_w = S + ε I.
///
/// The sample covariance S of N weight vectors in R^(D·K) has rank ≤ N − 1 (≤ 99 < 245 for
/// N = 100, and 0 for N = 1), so it is never positive definite by itself. ε I is the smallest
/// isotropic prior that makes the Cholesky factor exist for every N ≥ 1 (S's entries are
/// O(1e-2…1) rad², so the condition number stays ≤ ~1e8); it adds ε |ψ(z)|² ≤ ε (about 0.5 ε for
/// K = 35) to every per-step variance, a floor of about 0.07 mrad on σ_t. It must stay this
/// small: where the demonstrations agree (their common start and end) σ_t is this floor, and the
/// corner set turns a 0.7 mrad floor (ε = 1e-6) into millimetres at the tool — enough to fail
/// the paper's 1 mm waypoints although every demonstration meets them exactly.
pub const DEFAULT_COV_REGULARIZATION: f64 = 1e-8;

/// Default floor (rad²) of the observation-noise variance Σ_n (see [`FitOptions::noise_floor`]).
pub const DEFAULT_NOISE_FLOOR: f64 = 1e-8;

/// Options of [`ProMp::fit`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// The basis (K and width rule).
    pub basis: Basis,
    /// Ridge coefficient λ of the per-trajectory regression.
    pub ridge: f64,
    /// ε added to the diagonal of Σ_w (rad²).
    pub cov_regularization: f64,
    /// Σ_n = diag of the per-joint mean squared residual of the ridge fits (the maximum-likelihood
    /// observation noise), floored at this value (rad²); with K ≥ T the fits interpolate and the
    /// floor is what remains.
    pub noise_floor: f64,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            basis: Basis::default(),
            ridge: DEFAULT_RIDGE,
            cov_regularization: DEFAULT_COV_REGULARIZATION,
            noise_floor: DEFAULT_NOISE_FLOOR,
        }
    }
}

impl ProMp {
    /// Learns a ProMP from N ≥ 1 joint trajectories (paper §2.1.2, method.md §4).
    ///
    /// Each trajectory is `n_steps × n_dofs` (rows are steps at phases zₜ = t/(T−1)); all must
    /// have the same shape. Per trajectory and joint, ridge regression gives the weights
    /// w = (ΦᵀΦ + λI)⁻¹ Φᵀ q; μ_w is their mean and Σ_w their maximum-likelihood covariance
    /// (divided by N) plus ε I (see [`DEFAULT_COV_REGULARIZATION`]).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for no trajectories, fewer than 2 steps, or bad options;
    /// [`Error::DimensionMismatch`] for inconsistent shapes; [`Error::NotFinite`] naming the
    /// trajectory, step and joint of a NaN/∞; [`Error::NotPositiveDefinite`] when the options
    /// leave Σ_w singular (ε ≤ 0).
    pub fn fit(
        trajectories: &[DMatrix<f64>],
        dof_names: Vec<String>,
        options: &FitOptions,
    ) -> Result<Self> {
        options.basis.validate()?;
        if !(options.ridge > 0.0 && options.ridge.is_finite()) {
            return Err(Error::invalid(
                "ridge",
                format!("{} must be > 0", options.ridge),
            ));
        }
        if !(options.cov_regularization >= 0.0 && options.cov_regularization.is_finite()) {
            return Err(Error::invalid(
                "cov_regularization",
                format!("{} must be ≥ 0", options.cov_regularization),
            ));
        }
        let first = trajectories.first().ok_or_else(|| {
            Error::invalid("trajectories", "none given; a ProMP needs at least one")
        })?;
        let (n_steps, n_dofs) = first.shape();
        if n_steps < 2 {
            return Err(Error::invalid(
                "trajectories",
                format!("{n_steps} steps; at least 2 are needed"),
            ));
        }
        if dof_names.len() != n_dofs {
            return Err(Error::DimensionMismatch {
                what: "dof_names".into(),
                expected: n_dofs,
                found: dof_names.len(),
            });
        }
        ensure_n_weights_bounded(n_dofs, options.basis.n_basis)?;
        for (i, tr) in trajectories.iter().enumerate() {
            if tr.shape() != (n_steps, n_dofs) {
                return Err(Error::invalid(
                    format!("trajectory {i}"),
                    format!(
                        "is {}×{}, trajectory 0 is {n_steps}×{n_dofs} (steps × joints); resample all to the same T",
                        tr.nrows(),
                        tr.ncols()
                    ),
                ));
            }
            if let Some(k) = tr.iter().position(|v| !v.is_finite()) {
                // Column-major storage: index k = step + n_steps · joint.
                return Err(Error::NotFinite {
                    what: format!("trajectory {i}"),
                    location: format!("step {}, joint {}", k % n_steps, k / n_steps),
                });
            }
        }
        let k = options.basis.n_basis;
        let n = trajectories.len();
        let phi = options.basis.matrix(n_steps);
        let mut normal = phi.transpose() * &phi;
        for j in 0..k {
            normal[(j, j)] += options.ridge;
        }
        let chol = normal
            .cholesky()
            .ok_or_else(|| Error::NotPositiveDefinite {
                what: "ridge normal matrix ΦᵀΦ + λI".into(),
                reason: "increase the ridge coefficient".into(),
            })?;
        // Projector P = (ΦᵀΦ + λI)⁻¹ Φᵀ (K × T), shared by every trajectory and joint.
        let projector = chol.solve(&phi.transpose());
        // All joints of all trajectories side by side: column n·D + d.
        let mut q_all = DMatrix::zeros(n_steps, n * n_dofs);
        for (i, tr) in trajectories.iter().enumerate() {
            q_all.columns_mut(i * n_dofs, n_dofs).copy_from(tr);
        }
        let w_all = &projector * &q_all; // K × (N·D)
        let residual = &q_all - &phi * &w_all;
        let mut noise_var = vec![0.0; n_dofs];
        for (c, col) in residual.column_iter().enumerate() {
            noise_var[c % n_dofs] += col.norm_squared();
        }
        for v in noise_var.iter_mut() {
            *v = (*v / (n * n_steps) as f64).max(options.noise_floor);
        }
        // Weight vectors as columns of a (D·K) × N matrix, dof-major within a column.
        let n_w = n_dofs * k;
        let mut weights = DMatrix::zeros(n_w, n);
        for i in 0..n {
            for d in 0..n_dofs {
                weights
                    .view_mut((d * k, i), (k, 1))
                    .copy_from(&w_all.column(i * n_dofs + d));
            }
        }
        let w_mean = weights.column_mean();
        for mut col in weights.column_iter_mut() {
            col -= &w_mean;
        }
        let mut w_cov = &weights * weights.transpose() / n as f64;
        for j in 0..n_w {
            w_cov[(j, j)] += options.cov_regularization;
        }
        let parts = ProMpParts {
            basis: options.basis.clone(),
            dof_names,
            n_steps,
            w_mean,
            noise_var,
            n_demos: n,
        };
        ProMp::new(parts, w_cov)
    }
}
