//! The checks every ProMP constructor runs on its parts (sizes, finiteness, symmetry, the
//! Cholesky factor, the number of weights).

use super::*;

/// The checks shared by [`ProMp::new`] and [`ProMp::from_factor`]; `w_cov` is Σ_w or its factor.
pub(super) fn validate_parts(
    basis: &Basis,
    dof_names: &[String],
    n_steps: usize,
    w_mean: &DVector<f64>,
    w_cov: &DMatrix<f64>,
    noise_var: &[f64],
) -> Result<()> {
    basis.validate()?;
    let n_dofs = dof_names.len();
    if n_dofs == 0 {
        return Err(Error::invalid(
            "dof_names",
            "a ProMP needs at least one joint",
        ));
    }
    if n_steps < 2 {
        return Err(Error::invalid("n_steps", format!("{n_steps} < 2")));
    }
    crate::trajectory::ensure_n_steps_bounded("n_steps", n_steps)?;
    ensure_n_weights_bounded(n_dofs, basis.n_basis)?;
    let n_w = n_dofs * basis.n_basis;
    if w_mean.len() != n_w {
        return Err(Error::DimensionMismatch {
            what: "w_mean".into(),
            expected: n_w,
            found: w_mean.len(),
        });
    }
    if w_cov.nrows() != n_w || w_cov.ncols() != n_w {
        return Err(Error::DimensionMismatch {
            what: "w_cov (rows × columns)".into(),
            expected: n_w * n_w,
            found: w_cov.nrows() * w_cov.ncols(),
        });
    }
    if noise_var.len() != n_dofs {
        return Err(Error::DimensionMismatch {
            what: "noise_var".into(),
            expected: n_dofs,
            found: noise_var.len(),
        });
    }
    crate::error::ensure_finite("w_mean", w_mean.as_slice())?;
    crate::error::ensure_finite("w_cov", w_cov.as_slice())?;
    crate::error::ensure_finite("noise_var", noise_var)?;
    if let Some(i) = noise_var.iter().position(|v| *v < 0.0) {
        return Err(Error::invalid(
            "noise_var",
            format!("entry {i} is negative ({})", noise_var[i]),
        ));
    }
    Ok(())
}

/// L must be lower-triangular with a positive diagonal (then L Lᵀ is positive definite).
pub(super) fn validate_factor(l: &DMatrix<f64>) -> Result<()> {
    let n = l.nrows();
    for j in 0..n {
        for i in 0..j {
            if l[(i, j)] != 0.0 {
                return Err(Error::invalid(
                    "w_cov factor",
                    format!(
                        "entry ({i}, {j}) above the diagonal is {} but must be 0",
                        l[(i, j)]
                    ),
                ));
            }
        }
        if l[(j, j)].is_nan() || l[(j, j)] <= 0.0 {
            return Err(Error::NotPositiveDefinite {
                what: "w_cov factor".into(),
                reason: format!("diagonal entry {j} is {} but must be > 0", l[(j, j)]),
            });
        }
    }
    Ok(())
}

/// The most weights n_dofs · K a ProMP may have (Σ_w then takes 800 MB); it keeps a mistyped K or
/// a file with thousands of columns from asking for terabytes.
pub const MAX_N_WEIGHTS: usize = 10_000;

pub(super) fn ensure_n_weights_bounded(n_dofs: usize, n_basis: usize) -> Result<()> {
    let n_w = n_dofs.saturating_mul(n_basis);
    if n_w > MAX_N_WEIGHTS {
        return Err(Error::invalid(
            "number of weights",
            format!(
                "{n_dofs} joints × {n_basis} basis functions = {n_w}, above the supported \
                 {MAX_N_WEIGHTS}; use fewer basis functions"
            ),
        ));
    }
    Ok(())
}
