//! The versioned JSON file of a ProMP.
//!
//! ```json
//! { "format": "tcpromp-promp", "version": 1,
//!   "dof_names": ["joint1", …], "n_steps": 30, "n_demos": 12,
//!   "basis": { "n_basis": 35, "overlap": 0.7 },
//!   "w_mean": [… D·K values, dof-major …],
//!   "w_cov": [[… row 0 …], …],            // (D·K) × (D·K), rad²
//!   "noise_var": [… D values …],          // diagonal of Σ_n, rad²
//!   "w_cov_cholesky": [[l00], [l10, l11], …] }  // optional: Σ_w's lower Cholesky factor
//! ```
//! Numbers are written in shortest round-trip form, so save → load is exact. The factor rows
//! (row i has i + 1 entries) are written by every save; when a file has them, the ProMP is built
//! from the factor ([`ProMp::from_factor`]) and `w_cov` must equal L Lᵀ to rounding, so a
//! positive definite but badly conditioned Σ_w (an optimised ProMP) loads without being
//! factorised again. Files without the field (written by hand, or by older builds) are factorised.

use super::basis::Basis;
use super::model::{ProMp, ProMpParts};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The `format` tag of a ProMP file.
pub const FORMAT_TAG: &str = "tcpromp-promp";

/// The current file version.
pub const FORMAT_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ProMpFile {
    format: String,
    version: u32,
    dof_names: Vec<String>,
    n_steps: usize,
    #[serde(default)]
    n_demos: usize,
    basis: Basis,
    w_mean: Vec<f64>,
    w_cov: Vec<Vec<f64>>,
    noise_var: Vec<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    w_cov_cholesky: Option<Vec<Vec<f64>>>,
}

impl ProMp {
    /// The ProMP as versioned JSON text.
    pub fn to_json(&self) -> String {
        let n_w = self.w_mean().len();
        let file = ProMpFile {
            format: FORMAT_TAG.into(),
            version: FORMAT_VERSION,
            dof_names: self.dof_names().to_vec(),
            n_steps: self.n_steps(),
            n_demos: self.n_demos(),
            basis: self.basis().clone(),
            w_mean: self.w_mean().as_slice().to_vec(),
            w_cov: (0..n_w)
                .map(|i| self.w_cov().row(i).iter().copied().collect())
                .collect(),
            noise_var: self.noise_var().to_vec(),
            w_cov_cholesky: Some(
                (0..n_w)
                    .map(|i| {
                        self.w_cov_factor()
                            .row(i)
                            .iter()
                            .take(i + 1)
                            .copied()
                            .collect()
                    })
                    .collect(),
            ),
        };
        serde_json::to_string_pretty(&file).expect("a ProMP always serialises")
    }

    /// Reads a ProMP from JSON text; `source_name` names the input in errors.
    ///
    /// # Errors
    /// [`Error::Parse`] for malformed JSON, a wrong `format` tag or an unsupported `version`;
    /// every validation error of [`ProMp::new`].
    pub fn from_json(text: &str, source_name: &str) -> Result<ProMp> {
        let file: ProMpFile = serde_json::from_str(text)
            .map_err(|e| Error::parse(source_name, e.line(), e.to_string()))?;
        if file.format != FORMAT_TAG {
            return Err(Error::parse(
                source_name,
                0,
                format!(
                    "format is {:?}, expected {FORMAT_TAG:?} (is this a ProMP file?)",
                    file.format
                ),
            ));
        }
        if file.version != FORMAT_VERSION {
            return Err(Error::parse(
                source_name,
                0,
                format!(
                    "version {} is not supported (this build reads version {FORMAT_VERSION})",
                    file.version
                ),
            ));
        }
        let n_w = file.w_mean.len();
        if file.w_cov.len() != n_w {
            return Err(Error::DimensionMismatch {
                what: format!("{source_name}: w_cov rows"),
                expected: n_w,
                found: file.w_cov.len(),
            });
        }
        if let Some(i) = file.w_cov.iter().position(|r| r.len() != n_w) {
            return Err(Error::DimensionMismatch {
                what: format!("{source_name}: w_cov row {i}"),
                expected: n_w,
                found: file.w_cov[i].len(),
            });
        }
        let w_cov = DMatrix::from_fn(n_w, n_w, |i, j| file.w_cov[i][j]);
        let in_file = |e: Error| match e {
            Error::InvalidInput { what, reason } => Error::InvalidInput {
                what: format!("{what} in {source_name}"),
                reason,
            },
            Error::NotPositiveDefinite { what, reason } => Error::NotPositiveDefinite {
                what: format!("{what} in {source_name}"),
                reason,
            },
            Error::NotFinite { what, location } => Error::NotFinite {
                what: format!("{what} in {source_name}"),
                location,
            },
            other => other,
        };
        let parts = ProMpParts {
            basis: file.basis,
            dof_names: file.dof_names,
            n_steps: file.n_steps,
            w_mean: DVector::from_vec(file.w_mean),
            noise_var: file.noise_var,
            n_demos: file.n_demos,
        };
        let Some(rows) = file.w_cov_cholesky else {
            return ProMp::new(parts, w_cov).map_err(in_file);
        };
        if rows.len() != n_w {
            return Err(Error::DimensionMismatch {
                what: format!("{source_name}: w_cov_cholesky rows"),
                expected: n_w,
                found: rows.len(),
            });
        }
        if let Some(i) = (0..n_w).find(|&i| rows[i].len() != i + 1) {
            return Err(Error::DimensionMismatch {
                what: format!("{source_name}: w_cov_cholesky row {i} (lower triangle)"),
                expected: i + 1,
                found: rows[i].len(),
            });
        }
        let factor = DMatrix::from_fn(n_w, n_w, |i, j| if j <= i { rows[i][j] } else { 0.0 });
        ProMp::from_factor(parts, factor)
            .and_then(|promp| promp.with_stored_cov(w_cov))
            .map_err(in_file)
    }

    /// Writes the ProMP's JSON to `path` atomically.
    ///
    /// # Errors
    /// [`Error::Io`] when the file cannot be written.
    pub fn save(&self, path: &Path) -> Result<()> {
        crate::io::write_atomic(path, self.to_json().as_bytes())
    }

    /// Reads a ProMP JSON file.
    ///
    /// # Errors
    /// [`Error::Io`], and every error of [`ProMp::from_json`].
    pub fn load(path: &Path) -> Result<ProMp> {
        let text = crate::io::read_text(path)?;
        ProMp::from_json(&text, &path.display().to_string())
    }
}
