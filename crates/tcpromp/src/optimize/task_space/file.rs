//! The problem file of a task-space problem: its JSON layout and its validation into a
//! [`TaskSpaceProblem`] (format in the module header of [`super`]).

use super::*;

/// A circular obstacle as written in the file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RepellerSpec {
    /// Centre, `n_dims` values.
    pub center: Vec<f64>,
    /// Radius (> 0).
    pub radius: f64,
}

/// A wall as written in the file: allowed side `normal·x ≤ offset`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// Normal, `n_dims` values, not zero.
    pub normal: Vec<f64>,
    /// Offset b.
    pub offset: f64,
}

/// A waypoint as written in the file.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WaypointSpec {
    /// Step index, 0-based.
    pub step: usize,
    /// The point, `n_dims` values.
    pub point: Vec<f64>,
    /// Tolerance d (> 0).
    pub tolerance: f64,
}

/// The problem file, as parsed.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemFile {
    /// Optional name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Number of task dimensions.
    pub n_dims: usize,
    /// Basis matrix, `n_steps` rows of `n_basis` values.
    pub basis: Vec<Vec<f64>>,
    /// Weight mean, dimension-major, `n_dims · n_basis` values.
    pub w_mean: Vec<f64>,
    /// Weight covariance, square of the same size.
    pub w_cov: Vec<Vec<f64>>,
    /// Obstacles.
    #[serde(default)]
    pub repellers: Vec<RepellerSpec>,
    /// Walls.
    #[serde(default)]
    pub walls: Vec<WallSpec>,
    /// Waypoints.
    #[serde(default)]
    pub waypoints: Vec<WaypointSpec>,
    /// Largest allowed probability of being inside an obstacle, per step (ref. \[22\]: 1e-3).
    pub violation_probability_max: f64,
}

/// Largest magnitude a problem number or a prior marginal may have: its square (distances,
/// variances, KL terms) must stay finite, with room for sums of many such terms.
pub const MAX_MAGNITUDE: f64 = 1e150;

/// [`crate::error::ensure_finite`], and every value within ±[`MAX_MAGNITUDE`].
fn ensure_carried(what: &str, values: &[f64]) -> Result<()> {
    crate::error::ensure_finite(what, values)?;
    match values.iter().position(|v| v.abs() > MAX_MAGNITUDE) {
        None => Ok(()),
        Some(i) => Err(Error::invalid(
            format!("{what} index {i}"),
            format!(
                "{:e} is beyond ±{MAX_MAGNITUDE:e} (its square overflows); rescale the problem",
                values[i]
            ),
        )),
    }
}

fn rows_to_matrix(what: &str, rows: &[Vec<f64>], ncols: Option<usize>) -> Result<DMatrix<f64>> {
    let nrows = rows.len();
    if nrows == 0 {
        return Err(Error::invalid(what, "has no rows"));
    }
    let ncols = ncols.unwrap_or(rows[0].len());
    for (i, r) in rows.iter().enumerate() {
        if r.len() != ncols {
            return Err(Error::DimensionMismatch {
                what: format!("{what} row {i}"),
                expected: ncols,
                found: r.len(),
            });
        }
        ensure_carried(&format!("{what} row {i}"), r)?;
    }
    Ok(DMatrix::from_fn(nrows, ncols, |i, j| rows[i][j]))
}

impl TaskSpaceProblem {
    /// Parses and validates a problem file's text; `source_name` names it in errors.
    ///
    /// # Errors
    /// [`Error::Parse`] for malformed JSON (with the line), [`Error::DimensionMismatch`],
    /// [`Error::NotFinite`], [`Error::InvalidInput`] or [`Error::NotPositiveDefinite`] for
    /// inconsistent content.
    pub fn parse(text: &str, source_name: &str) -> Result<Self> {
        let file: ProblemFile = serde_json::from_str(text)
            .map_err(|e| Error::parse(source_name, e.line(), e.to_string()))?;
        Self::new(file)
    }

    /// Validates a parsed problem.
    ///
    /// # Errors
    /// As [`TaskSpaceProblem::parse`], without the parse errors.
    pub fn new(file: ProblemFile) -> Result<Self> {
        let n = file.n_dims;
        if n == 0 || n > 10 {
            return Err(Error::invalid(
                "n_dims",
                format!("{n}: expected 1 to 10 dimensions"),
            ));
        }
        let basis = rows_to_matrix("basis", &file.basis, None)?;
        let n_basis = basis.ncols();
        if n_basis == 0 {
            return Err(Error::invalid("basis", "rows are empty"));
        }
        let n_w = n * n_basis;
        if file.w_mean.len() != n_w {
            return Err(Error::DimensionMismatch {
                what: "w_mean (n_dims · n_basis)".into(),
                expected: n_w,
                found: file.w_mean.len(),
            });
        }
        ensure_carried("w_mean", &file.w_mean)?;
        if file.w_cov.len() != n_w {
            return Err(Error::DimensionMismatch {
                what: "w_cov rows".into(),
                expected: n_w,
                found: file.w_cov.len(),
            });
        }
        let w_cov = rows_to_matrix("w_cov", &file.w_cov, Some(n_w))?;
        if (&w_cov - w_cov.transpose()).amax() > 1e-9 * w_cov.amax().max(1.0) {
            return Err(Error::invalid("w_cov", "is not symmetric"));
        }
        if w_cov.clone().cholesky().is_none() {
            return Err(Error::NotPositiveDefinite {
                what: "w_cov".into(),
                reason: "no Cholesky factor; add a small multiple of the identity".into(),
            });
        }
        let p = file.violation_probability_max;
        if !(p > 0.0 && p < 1.0) {
            return Err(Error::invalid(
                "violation_probability_max",
                format!("{p}: expected a probability in (0, 1), e.g. 1e-3"),
            ));
        }
        for (i, r) in file.repellers.iter().enumerate() {
            if r.center.len() != n {
                return Err(Error::DimensionMismatch {
                    what: format!("repellers[{i}].center"),
                    expected: n,
                    found: r.center.len(),
                });
            }
            ensure_carried(&format!("repellers[{i}].center"), &r.center)?;
            if !(r.radius > 0.0 && r.radius <= MAX_MAGNITUDE) {
                return Err(Error::invalid(
                    format!("repellers[{i}].radius"),
                    format!("{}: expected a positive radius", r.radius),
                ));
            }
        }
        for (i, w) in file.walls.iter().enumerate() {
            if w.normal.len() != n {
                return Err(Error::DimensionMismatch {
                    what: format!("walls[{i}].normal"),
                    expected: n,
                    found: w.normal.len(),
                });
            }
            ensure_carried(&format!("walls[{i}].normal"), &w.normal)?;
            ensure_carried(&format!("walls[{i}].offset"), &[w.offset])?;
            if w.normal.iter().all(|v| v.abs() < 1e-12) {
                return Err(Error::invalid(format!("walls[{i}].normal"), "is zero"));
            }
        }
        for (i, w) in file.waypoints.iter().enumerate() {
            if w.step >= basis.nrows() {
                return Err(Error::invalid(
                    format!("waypoints[{i}].step"),
                    format!("{} is not below n_steps = {}", w.step, basis.nrows()),
                ));
            }
            if w.point.len() != n {
                return Err(Error::DimensionMismatch {
                    what: format!("waypoints[{i}].point"),
                    expected: n,
                    found: w.point.len(),
                });
            }
            ensure_carried(&format!("waypoints[{i}].point"), &w.point)?;
            if !(w.tolerance > 0.0 && w.tolerance <= MAX_MAGNITUDE) {
                return Err(Error::invalid(
                    format!("waypoints[{i}].tolerance"),
                    format!("{}: expected a positive distance", w.tolerance),
                ));
            }
        }
        let w_mean = DVector::from_vec(file.w_mean.clone());
        // The prior's marginals are what every later stage starts from (ranges, feature steps,
        // obstacle sides): finite entries can still overflow in Ψ Σ_w Ψᵀ.
        let prior = Self::marginals_from(&basis, n, &w_mean, &w_cov).map_err(|e| {
            Error::invalid(
                "basis and w_cov",
                format!("the prior's per-step marginals cannot be computed ({e})"),
            )
        })?;
        for (what, m) in [("mean", &prior.mu), ("standard deviation", &prior.sigma)] {
            if let Some(i) = m.iter().position(|v| v.abs() > MAX_MAGNITUDE) {
                return Err(Error::invalid(
                    "basis, w_mean and w_cov",
                    format!(
                        "the prior's marginal {what} at step {}, dimension {} is {:e}, beyond \
                         ±{MAX_MAGNITUDE:e} (its square overflows); rescale the problem",
                        i % m.nrows(),
                        i / m.nrows(),
                        m[i]
                    ),
                ));
            }
        }
        Ok(Self {
            file,
            basis,
            w_mean,
            w_cov,
            moment_set: TaskMoments::Tangent,
            range_constraints: true,
            redetect_rounds: DEFAULT_REDETECT_ROUNDS,
            refit: task_space_refit(),
            redetect_overrelaxation: 2.0,
            target_margins: DEFAULT_TARGET_MARGINS,
            reach_extrapolation_max: DEFAULT_REACH_EXTRAPOLATION_MAX,
            choose_sides: true,
            step_tolerances: Some(DEFAULT_STEP_TOLERANCES),
        })
    }
}
