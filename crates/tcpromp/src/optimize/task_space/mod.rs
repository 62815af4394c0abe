//! Task-space problems: ProMPs whose dimensions are Cartesian coordinates (identity kinematics),
//! the setting of the 2-D obstacle-avoidance experiments of the paper's ref. \[22\] (Frank et al.
//! 2021). Both Algorithm 1 and the ref. \[22\] baseline solve the same [`TaskSpaceProblem`], so
//! they can be held against each other on that paper's own ground.
//!
//! File format (JSON; weights dimension-major, all basis weights of dimension 0 first):
//! `{"n_dims":2,"basis":[[..n_basis]..n_steps rows],"w_mean":[..],"w_cov":[[..]..],
//!   "repellers":[{"center":[x,y],"radius":r}],"walls":[{"normal":[..],"offset":b}],
//!   "waypoints":[{"step":t,"point":[..],"tolerance":d}],"violation_probability_max":1e-3}`
//! (`walls`, `waypoints` optional; an optional `"name"`). Walls allow `normal·x ≤ offset`.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | Ψ | `basis` | `n_steps × n_basis`, shared by every dimension |
//! | μ_w, Σ_w | `w_mean`, `w_cov` | weight distribution, dimension-major |
//! | x_t = Ψ_t w | trajectory point | identity kinematics: the task point itself |
//! | α_rep = 1 − p_max | repeller confidence | from `violation_probability_max` |
//! | α = 0.95 | wall and waypoint confidence | the paper's α |
//!
//! What the moment matching does on these problems (measured on `problems/`, see its README):
//! the paper's corner set {μ_k ± 2σ_k} of a 2-D point is four points that never include the
//! mean. Far from an obstacle it overstates the clearance's variance about 4×, so with
//! α_rep = 0.999 nearly every step becomes a feature step (corner F = 0.994 at 3 m from the
//! obstacle, where the exact probability of entering it is 3·10⁻⁶); near one it is blind, and
//! Optimisation 1 finds the blind spots: a mean at the obstacle's centre with the four corners
//! symmetric about it gives V ≈ 0 and F = 1 while 97 % of the step's mass lies inside. The 2D+1
//! sigma points ([`TaskMoments::AxisPoints`]) contain the mean and close that hole.

pub mod constraints;

/// Default bound on re-detection passes ([`TaskSpaceProblem::redetect_rounds`]); the passes stop
/// as soon as no step violates, which on `problems/` takes 6–40 passes ([`super::passes`]).
pub use super::passes::DEFAULT_REDETECT_ROUNDS;
pub use super::passes::PassStop;

/// The refit settings of task-space problems: β = 1 (the block fit's KL to the prior weighs as
/// much as the squared log-σ residuals) and the precision-weighted mean fit with γ = 10
/// ([`RefitOptions::mean_prior_weight`]). With 101 steps over 10 basis functions per dimension
/// the robot's settings (β = 10⁻⁴, minimum-change mean) follow every per-step target and pay for
/// it with weight-space KLs of 20–200 on `problems/`; with these, 1.5–14 (see `problems/README.md`).
pub fn task_space_refit() -> RefitOptions {
    RefitOptions {
        kl_weight: 1.0,
        mean_prior_weight: 10.0,
        ..RefitOptions::default()
    }
}

pub use constraints::{TaskConstraint, TaskMoments, TaskSpaceSet};

use super::passes::{PassOptions, PassProblem, run_passes};
use super::refit::{ParameterCount, RefitOptions, RefitProblem, RefitResult, refit};
use super::verify::{self, ConstraintKind, KindRates, Verification, VerifyOptions};
use super::{ALPHA, Algorithm1Options, Marginals, StepReport, StepStatus, optimize_step};
use crate::constraints::{ConstraintSet, Evaluation};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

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

/// A validated task-space problem.
#[derive(Debug, Clone)]
pub struct TaskSpaceProblem {
    /// The file's content.
    pub file: ProblemFile,
    /// Ψ, `n_steps × n_basis`.
    pub basis: DMatrix<f64>,
    /// μ_w⁰.
    pub w_mean: DVector<f64>,
    /// Σ_w⁰.
    pub w_cov: DMatrix<f64>,
    /// The moment-matching point set of Algorithm 1's constraints (default: the paper's corners).
    pub moment_set: TaskMoments,
    /// Keep each dimension within the prior's μ⁰_t ± 2σ⁰_t at every step with probability α,
    /// the joint-range constraint that Algorithm 1 always carries (paper §2.2.2 (1): "retaining
    /// the original joint ranges"; with identity kinematics the dimensions are the dofs).
    /// Default true; both methods get it.
    pub range_constraints: bool,
    /// Further passes of Algorithm 1 on its own refitted result (0: the paper's single pass).
    /// The refit changes the marginals of every step, so steps can violate their constraints in
    /// the refitted ProMP; each pass re-detects the feature steps there, optimises them and
    /// refits. Stops early when no step violates. See [`TaskSpaceProblem::solve_ours`].
    pub redetect_rounds: usize,
    /// Settings of Algorithm 1's refit (Optimisation 2); see [`task_space_refit`] for the
    /// task-space defaults.
    pub refit: RefitOptions,
    /// ω of the re-detection passes (after the first): a re-optimised step's refit target is
    /// its pass-initial marginal moved ω times the way to its optimum (μ linearly, σ in log
    /// scale). The refit reaches only about half of a single step's change (its neighbours keep
    /// their marginals and the fit is tied to the prior), so with ω = 1 the passes close the
    /// remaining shortfall geometrically (6–60 passes on `problems/`); ω = 2 (the default)
    /// needs 2–11, at 3–11 % more KL and a lower union violation. 1 in the paper's reading.
    pub redetect_overrelaxation: f64,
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
        })
    }

    /// The paper's reading of Algorithm 1, read literally: the corner set, one pass, the refit
    /// with the robot's defaults (minimum-change mean fit, β = 10⁻⁴). On obstacle problems it
    /// fails (module header); kept for comparison.
    pub fn use_paper_reading(&mut self) {
        self.moment_set = TaskMoments::Corners;
        self.redetect_rounds = 0;
        self.refit = RefitOptions::default();
        self.redetect_overrelaxation = 1.0;
    }

    /// Number of task dimensions.
    pub fn n_dims(&self) -> usize {
        self.file.n_dims
    }

    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.basis.nrows()
    }

    /// Number of basis functions per dimension.
    pub fn n_basis(&self) -> usize {
        self.basis.ncols()
    }

    /// Per-step marginals of a weight distribution: μ_{t,k} = Ψ_t w_k, σ_{t,k}² = Ψ_t Σ_kk Ψ_tᵀ.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when some marginal variance is not positive.
    pub fn marginals_of(&self, w_mean: &DVector<f64>, w_cov: &DMatrix<f64>) -> Result<Marginals> {
        Self::marginals_from(&self.basis, self.n_dims(), w_mean, w_cov)
    }

    fn marginals_from(
        basis: &DMatrix<f64>,
        n: usize,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
    ) -> Result<Marginals> {
        let (t_n, k_b) = basis.shape();
        let mut mu = DMatrix::zeros(t_n, n);
        let mut sigma = DMatrix::zeros(t_n, n);
        for k in 0..n {
            let block = w_cov.view((k * k_b, k * k_b), (k_b, k_b));
            let m = basis * w_mean.rows(k * k_b, k_b);
            let bs = basis * block;
            for t in 0..t_n {
                mu[(t, k)] = m[t];
                sigma[(t, k)] = bs.row(t).dot(&basis.row(t)).max(0.0).sqrt();
            }
        }
        Marginals::new(mu, sigma)
    }

    /// Confidence of each constraint kind: repellers 1 − `violation_probability_max`, walls and
    /// waypoints the paper's α = 0.95.
    pub fn repeller_alpha(&self) -> f64 {
        1.0 - self.file.violation_probability_max
    }

    /// The prior's range μ⁰_{t,k} ± 2σ⁰_{t,k} of every step and dimension, as (lo, hi).
    pub fn prior_ranges(&self) -> Vec<Vec<(f64, f64)>> {
        let m = self
            .marginals_of(&self.w_mean, &self.w_cov)
            .expect("the prior was validated positive definite");
        (0..self.n_steps())
            .map(|t| {
                (0..self.n_dims())
                    .map(|k| {
                        let (mu, sd) = (m.mu[(t, k)], m.sigma[(t, k)]);
                        (mu - 2.0 * sd, mu + 2.0 * sd)
                    })
                    .collect()
            })
            .collect()
    }

    /// The constraint set of every step (ranges, repellers and walls everywhere, waypoints at
    /// their step) and the α of each of its constraints, at the prior's marginals (see
    /// [`TaskSpaceProblem::step_sets_at`]).
    pub fn step_sets(&self) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        let m = self
            .marginals_of(&self.w_mean, &self.w_cov)
            .expect("the prior was validated positive definite");
        self.step_sets_at(&m, &self.obstacle_sides())
    }

    /// The side of each obstacle, chosen once from the prior's mean path (a unit vector from the
    /// centre): at the step t* whose prior mean is nearest the centre, the component of
    /// μ⁰_t* − c perpendicular to the path's direction there; when the path runs through the
    /// centre (that component below 10⁻⁹ of the radius), the direction rotated +90° in the plane
    /// of the first two dimensions (in 1-D: the sign of μ⁰_t* − c). All steps near an obstacle
    /// pass it on this side ([`TaskMoments::Tangent`]), so the refit can follow them.
    pub fn obstacle_sides(&self) -> Vec<Vec<f64>> {
        let m = self
            .marginals_of(&self.w_mean, &self.w_cov)
            .expect("the prior was validated positive definite");
        let (t_n, n) = (self.n_steps(), self.n_dims());
        self.file
            .repellers
            .iter()
            .map(|r| {
                let dist2 = |t: usize| -> f64 {
                    (0..n).map(|k| (m.mu[(t, k)] - r.center[k]).powi(2)).sum()
                };
                let t_star = (0..t_n)
                    .min_by(|&a, &b| dist2(a).total_cmp(&dist2(b)))
                    .unwrap_or(0);
                let (ta, tb) = (t_star.saturating_sub(1), (t_star + 1).min(t_n - 1));
                let mut u: Vec<f64> = (0..n).map(|k| m.mu[(tb, k)] - m.mu[(ta, k)]).collect();
                let un = u.iter().map(|a| a * a).sum::<f64>().sqrt();
                if un > 0.0 {
                    u.iter_mut().for_each(|a| *a /= un);
                }
                let v: Vec<f64> = (0..n).map(|k| m.mu[(t_star, k)] - r.center[k]).collect();
                let along: f64 = v.iter().zip(&u).map(|(a, b)| a * b).sum();
                let mut side: Vec<f64> = v.iter().zip(&u).map(|(a, b)| a - along * b).collect();
                let norm = side.iter().map(|a| a * a).sum::<f64>().sqrt();
                if norm > 1e-9 * r.radius {
                    side.iter_mut().for_each(|a| *a /= norm);
                } else if n >= 2 && un > 0.0 {
                    side = vec![0.0; n];
                    side[0] = -u[1];
                    side[1] = u[0];
                    let norm = side.iter().map(|a| a * a).sum::<f64>().sqrt();
                    if norm > 0.0 {
                        side.iter_mut().for_each(|a| *a /= norm);
                    } else {
                        side = vec![0.0; n];
                        side[1] = 1.0;
                    }
                } else {
                    side = vec![0.0; n];
                    side[0] = if v[0] < 0.0 { -1.0 } else { 1.0 };
                }
                side
            })
            .collect()
    }

    /// The constraint set of every step with the α of each constraint; with
    /// [`TaskMoments::Tangent`] each repeller's tangent normal is taken at the step's mean in
    /// `at` ([`constraints::side_normal`] with the obstacle's `sides` entry).
    pub fn step_sets_at(
        &self,
        at: &Marginals,
        sides: &[Vec<f64>],
    ) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        self.step_sets_without_ranges(at, sides, &vec![false; self.n_steps()])
    }

    /// As [`TaskSpaceProblem::step_sets_at`], without the range constraints at the steps where
    /// `no_range[t]`.
    pub fn step_sets_without_ranges(
        &self,
        at: &Marginals,
        sides: &[Vec<f64>],
        no_range: &[bool],
    ) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        let ranges = self.prior_ranges();
        (0..self.n_steps())
            .map(|t| {
                let mut cs = Vec::new();
                let mut labels = Vec::new();
                let mut alpha = Vec::new();
                let mut tangents = Vec::new();
                if self.range_constraints && !no_range[t] {
                    for (k, &(lo, hi)) in ranges[t].iter().enumerate() {
                        cs.push(TaskConstraint::Range { dim: k, lo, hi });
                        labels.push(format!("range x{k}"));
                        alpha.push(ALPHA);
                        tangents.push(None);
                    }
                }
                for (i, r) in self.file.repellers.iter().enumerate() {
                    cs.push(TaskConstraint::Repeller {
                        center: r.center.clone(),
                        radius: r.radius,
                    });
                    labels.push(format!("repeller {i}"));
                    alpha.push(self.repeller_alpha());
                    tangents.push(Some(constraints::side_normal(
                        &at.mu_at(t),
                        &r.center,
                        r.radius,
                        &sides[i],
                    )));
                }
                for (i, w) in self.file.walls.iter().enumerate() {
                    cs.push(TaskConstraint::Wall {
                        normal: w.normal.clone(),
                        offset: w.offset,
                    });
                    labels.push(format!("wall {i}"));
                    alpha.push(ALPHA);
                    tangents.push(None);
                }
                for (i, w) in self.file.waypoints.iter().enumerate() {
                    if w.step == t {
                        cs.push(TaskConstraint::Waypoint {
                            point: w.point.clone(),
                            tolerance: w.tolerance,
                        });
                        labels.push(format!("waypoint {i}"));
                        alpha.push(ALPHA);
                        tangents.push(None);
                    }
                }
                let mut set =
                    TaskSpaceSet::new(self.n_dims(), cs, labels).with_moment_set(self.moment_set);
                if self.moment_set == TaskMoments::Tangent {
                    set = set.with_tangents(tangents);
                }
                (set, alpha)
            })
            .collect()
    }

    /// Monte-Carlo check of a weight distribution: shares of `n_samples` trajectories (seeded)
    /// that enter an obstacle at any step, cross a wall at any step, miss a waypoint; the
    /// sampler of [`super::verify`] (any `n_samples` ≥ 1, no verdict).
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] when `w_cov` has a clearly negative eigenvalue,
    /// [`Error::InvalidInput`] for 0 samples.
    pub fn monte_carlo(
        &self,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
        n_samples: usize,
        seed: u64,
    ) -> Result<MonteCarlo> {
        let factor = verify::sampling_factor(w_cov)?;
        let rates = verify::rates(
            &self.sampler(w_mean, &factor),
            &verify::TaskSpaceConstraints::new(self),
            n_samples,
            seed,
        )?;
        Ok(MonteCarlo::from_rates(&rates, n_samples, seed))
    }

    /// The sampling verification ([`super::verify`]) of a weight distribution: every constraint
    /// of every step (ranges, repellers at the per-step bound, walls, waypoints), p̂ ≥ α − k·SE.
    ///
    /// # Errors
    /// As [`verify::verify`] and [`verify::sampling_factor`].
    pub fn verify(
        &self,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
        opts: &VerifyOptions,
    ) -> Result<Verification> {
        let factor = verify::sampling_factor(w_cov)?;
        verify::verify(
            &self.sampler(w_mean, &factor),
            &verify::TaskSpaceConstraints::new(self),
            opts,
        )
    }

    fn sampler<'a>(
        &'a self,
        w_mean: &'a DVector<f64>,
        factor: &'a DMatrix<f64>,
    ) -> verify::WeightSampler<'a> {
        const NO_NOISE: [f64; 10] = [0.0; 10];
        verify::WeightSampler {
            basis: &self.basis,
            w_mean,
            w_factor: factor,
            noise_var: &NO_NOISE[..self.n_dims()],
        }
    }

    /// Corner-set probabilities F_j of every step's constraints at the marginals of a weight
    /// distribution: the same yardstick for every method.
    ///
    /// # Errors
    /// As [`TaskSpaceProblem::marginals_of`].
    pub fn step_probabilities(
        &self,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
    ) -> Result<Vec<Vec<f64>>> {
        let m = self.marginals_of(w_mean, w_cov)?;
        let mut e = Evaluation::default();
        Ok(self
            .step_sets_at(&m, &self.obstacle_sides())
            .iter()
            .enumerate()
            .map(|(t, (set, _))| {
                set.evaluate(&m.mu_at(t), &m.sigma_at(t), false, &mut e);
                e.probabilities.clone()
            })
            .collect())
    }

    /// Runs Algorithm 1: Optimisation 1 on the feature steps (those where some F_j < α_j at the
    /// initial marginals), every other step keeping its initial marginals, then the refit.
    ///
    /// With `redetect_rounds` = N > 0, Algorithm 1 is applied again to its own result, at most N
    /// times: the refitted ProMP becomes the initial one, its feature steps (some F_j below
    /// α_j − `feasibility_tol` at the refitted marginals) are optimised with the KL to the
    /// refitted marginals, and the refit starts from the refitted weights. It stops early when no
    /// step violates, so that "only the steps that violate are optimised" holds for the final
    /// distribution. (Re-optimising a newly violating step from its *initial* marginals would
    /// change nothing: those marginals meet the constraints, so they are that step's optimum.)
    /// The constraints themselves (ranges from the first prior) do not change between passes.
    ///
    /// # Errors
    /// Only for inconsistent input (already validated by [`TaskSpaceProblem::new`]).
    pub fn solve_ours(&self, opts: &Algorithm1Options) -> Result<OursSolution> {
        let start = std::time::Instant::now();
        let initial = self.marginals_of(&self.w_mean, &self.w_cov)?;
        let mut passes = TaskPasses {
            problem: self,
            sides: self.obstacle_sides(),
            no_range: vec![false; self.n_steps()],
            sets: Vec::new(),
            noise: vec![0.0; self.n_dims()],
        };
        let out = run_passes(
            &mut passes,
            (self.w_mean.clone(), self.w_cov.clone()),
            initial,
            opts,
            &PassOptions {
                rounds: self.redetect_rounds,
                overrelaxation: self.redetect_overrelaxation,
            },
        )?;
        let no_range = passes.no_range;
        let (reports, per_pass, stop, fit) = (out.reports, out.steps_per_pass, out.stop, out.refit);
        let time_optimization1_s = out.time_optimization1_s;
        let time_s = start.elapsed().as_secs_f64();
        let mut feature_steps: Vec<usize> = reports.iter().map(|r| r.step).collect();
        feature_steps.sort_unstable();
        feature_steps.dedup();
        Ok(OursSolution {
            range_dropped_steps: (0..self.n_steps()).filter(|&t| no_range[t]).collect(),
            parameters: ParameterCount::new(self.n_dims(), self.n_basis(), reports.len()),
            feature_steps,
            reports,
            steps_per_pass: per_pass,
            stop,
            refit: fit,
            time_optimization1_s,
            time_s,
        })
    }
}

/// The task-space problem as seen by the re-detection passes: Tangent normals taken at each
/// pass's initial means, and the range retry of [`TaskSpaceProblem::solve_ours`].
struct TaskPasses<'a> {
    problem: &'a TaskSpaceProblem,
    sides: Vec<Vec<f64>>,
    /// Steps whose range constraints were dropped (kept from then on).
    no_range: Vec<bool>,
    sets: Vec<(TaskSpaceSet, Vec<f64>)>,
    noise: Vec<f64>,
}

impl PassProblem for TaskPasses<'_> {
    type Model = (DVector<f64>, DMatrix<f64>);

    fn n_steps(&self) -> usize {
        self.problem.n_steps()
    }

    fn begin_pass(&mut self, initial: &Marginals) {
        self.sets = self
            .problem
            .step_sets_without_ranges(initial, &self.sides, &self.no_range);
    }

    fn set(&self, t: usize) -> (&dyn ConstraintSet, &[f64]) {
        (&self.sets[t].0, &self.sets[t].1)
    }

    /// Safety first: a step that cannot meet its range constraints together with the obstacles
    /// (the range μ⁰ ± 2σ⁰ of a prior conditioned on a nearby via-point can be narrower than the
    /// way around an obstacle) is optimised again without them, and keeps that result when it
    /// meets the rest; from then on the step has no range constraint, and the result says so
    /// (`range_dropped_steps`, not all feasible).
    fn revise(&mut self, initial: &Marginals, new: &mut [StepReport], opts: &Algorithm1Options) {
        if !self.problem.range_constraints {
            return;
        }
        let retry: Vec<usize> = new
            .iter()
            .enumerate()
            .filter(|(_, r)| r.status == StepStatus::Infeasible && !self.no_range[r.step])
            .map(|(i, _)| i)
            .collect();
        if retry.is_empty() {
            return;
        }
        let mut flags = self.no_range.clone();
        retry.iter().for_each(|&i| flags[new[i].step] = true);
        let loose = self
            .problem
            .step_sets_without_ranges(initial, &self.sides, &flags);
        for i in retry {
            let t = new[i].step;
            let r = optimize_step(
                t,
                &loose[t].0,
                &initial.mu_at(t),
                &initial.sigma_at(t),
                &loose[t].1,
                &opts.step,
            );
            if matches!(r.status, StepStatus::Converged | StepStatus::MaxIters) {
                self.no_range[t] = true;
                new[i] = r;
            }
        }
    }

    fn refit(
        &self,
        model: &Self::Model,
        targets: &Marginals,
    ) -> Result<(Self::Model, RefitResult)> {
        let fit = refit(
            &RefitProblem {
                basis: &self.problem.basis,
                w_mean0: &model.0,
                w_cov0: &model.1,
                noise_var: &self.noise,
                targets,
            },
            &self.problem.refit,
        )?;
        Ok(((fit.w_mean.clone(), fit.w_cov.clone()), fit))
    }

    fn marginals(&self, model: &Self::Model) -> Option<Marginals> {
        // A refitted covariance without a Cholesky factor cannot start another pass.
        model.1.clone().cholesky()?;
        self.problem.marginals_of(&model.0, &model.1).ok()
    }
}

/// Monte-Carlo rates of a weight distribution (see [`TaskSpaceProblem::monte_carlo`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct MonteCarlo {
    /// Number of sampled trajectories.
    pub n_samples: usize,
    /// Seed of the sampler.
    pub seed: u64,
    /// Share of trajectories inside some obstacle at some step (the union over steps).
    pub violation_rate: f64,
    /// Largest share, over the steps, of trajectories inside some obstacle at that one step:
    /// what the per-step bound `violation_probability_max` of both methods limits.
    pub step_violation_max: f64,
    /// The step where that largest share occurs.
    pub step_violation_max_step: usize,
    /// Sum over the steps of the per-step shares: the union bound, ≥ `violation_rate`.
    pub step_violation_sum: f64,
    /// Share of trajectories on the wrong side of some wall at some step.
    pub wall_violation_rate: f64,
    /// Share of trajectories outside the tolerance of some waypoint at its step.
    pub waypoint_miss_rate: f64,
}

impl MonteCarlo {
    /// The obstacle, wall and waypoint figures of the verifier's per-kind rates (0 for a kind
    /// the problem does not have).
    pub fn from_rates(rates: &[KindRates], n_samples: usize, seed: u64) -> Self {
        let get = |kind| rates.iter().find(|r| r.kind == kind);
        let obstacle = get(ConstraintKind::Repeller);
        Self {
            n_samples,
            seed,
            violation_rate: obstacle.map_or(0.0, |r| r.union_violation_rate),
            step_violation_max: obstacle.map_or(0.0, |r| r.step_violation_max),
            step_violation_max_step: obstacle.map_or(0, |r| r.step_violation_max_step),
            step_violation_sum: obstacle.map_or(0.0, |r| r.step_violation_sum),
            wall_violation_rate: get(ConstraintKind::Wall).map_or(0.0, |r| r.union_violation_rate),
            waypoint_miss_rate: get(ConstraintKind::Waypoint)
                .map_or(0.0, |r| r.union_violation_rate),
        }
    }
}

/// What Algorithm 1 produced on a task-space problem.
#[derive(Debug, Clone)]
pub struct OursSolution {
    /// Steps optimised in some pass, ascending.
    pub feature_steps: Vec<usize>,
    /// The per-step reports of every pass, pass by pass (a step optimised in two passes has two).
    pub reports: Vec<StepReport>,
    /// Number of steps optimised in each pass (length 1 without re-detection).
    pub steps_per_pass: Vec<usize>,
    /// Why the passes ended.
    pub stop: PassStop,
    /// Steps optimised without their range constraints, which could not be met together with
    /// the obstacles there (see [`TaskSpaceProblem::solve_ours`]).
    pub range_dropped_steps: Vec<usize>,
    /// The last refit: μ_w*, Σ_w* and its residuals.
    pub refit: RefitResult,
    /// Parameter counts.
    pub parameters: ParameterCount,
    /// Wall-clock time of Optimisation 1 alone (the per-step loops).
    pub time_optimization1_s: f64,
    /// Wall-clock time of Optimisations 1 and 2.
    pub time_s: f64,
}

/// The output file of `tcpromp optimize --problem`: the optimised weight distribution in the
/// input's layout, its KL to the prior, the sampling verification (the verdict, and the
/// Monte-Carlo rates from the same samples), time and the method's per-step report.
///
/// Two feasibility figures, never to be confused: `estimated_all_feasible` is the method's own
/// moment-matched (or unscented) estimate; `verification.passed` is the sampling verdict, the only
/// one a success may rest on.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskSpaceReport {
    /// The problem's name, if it has one.
    pub problem: Option<String>,
    /// "ours" or "cpromp".
    pub method: String,
    /// Optimised weight mean, dimension-major.
    pub w_mean: Vec<f64>,
    /// Optimised weight covariance, rows.
    pub w_cov: Vec<Vec<f64>>,
    /// KL(N(w_mean, w_cov) ‖ prior) over the full weight Gaussians (null when `w_cov` is
    /// numerically singular).
    pub kl: f64,
    /// Share of sampled trajectories that enter an obstacle at any step.
    pub violation_rate: f64,
    /// Largest per-step share of sampled trajectories inside an obstacle (the quantity
    /// `violation_probability_max` bounds, per step, for both methods).
    pub step_violation_max: f64,
    /// The step of `step_violation_max`.
    pub step_violation_max_step: usize,
    /// Share of sampled trajectories that cross a wall at any step.
    pub wall_violation_rate: f64,
    /// Share of sampled trajectories that miss a waypoint.
    pub waypoint_miss_rate: f64,
    /// Number of sampled trajectories (10^5 by default), every step checked on all of them.
    pub n_samples: usize,
    /// Seed of the sampler.
    pub seed: u64,
    /// Wall-clock time of the optimisation (s), sampling excluded.
    pub time_s: f64,
    /// Parameters optimised (ours: the paper's count; cpromp: mean + Cholesky factor).
    pub optimized_parameters: usize,
    /// An estimate, not a check: true when the method's own approximation (Algorithm 1's moment
    /// matching per feature step; ref. \[22\]'s unscented transform) says every constraint is
    /// met. See `verification` for the sampling verdict.
    pub estimated_all_feasible: bool,
    /// The sampling verification of every constraint at every step of the final distribution
    /// (p̂ ≥ α − k·SE); `passed` is the verdict.
    pub verification: Verification,
    /// Smallest F_j − α_j over all steps and constraints, with F_j the corner-set probability at
    /// the optimised marginals (the same yardstick for both methods; ≥ 0 means all met).
    pub min_corner_margin: f64,
    /// The method's per-step report.
    pub steps: serde_json::Value,
    /// Method-specific details (refit residuals, rounds, multipliers).
    pub details: serde_json::Value,
}

impl TaskSpaceProblem {
    /// Builds the common parts of a [`TaskSpaceReport`] for any method's result, the sampling
    /// verification ([`TaskSpaceProblem::verify`], `n_samples` trajectories, seed `seed`, k = 3)
    /// included; `estimated_all_feasible` is the method's own estimate and becomes
    /// [`TaskSpaceReport::estimated_all_feasible`].
    ///
    /// # Errors
    /// [`Error::NotPositiveDefinite`] when `w_cov` has a clearly negative eigenvalue;
    /// [`Error::InvalidInput`] for fewer than [`verify::MIN_SAMPLES`] samples.
    #[allow(clippy::too_many_arguments)]
    pub fn report(
        &self,
        method: &str,
        w_mean: &DVector<f64>,
        w_cov: &DMatrix<f64>,
        time_s: f64,
        optimized_parameters: usize,
        estimated_all_feasible: bool,
        steps: serde_json::Value,
        details: serde_json::Value,
        n_samples: usize,
        seed: u64,
    ) -> Result<TaskSpaceReport> {
        let verification = self.verify(
            w_mean,
            w_cov,
            &VerifyOptions {
                n_samples,
                seed,
                ..VerifyOptions::default()
            },
        )?;
        let mc = MonteCarlo::from_rates(&verification.kinds, n_samples, seed);
        // A numerically singular result has no finite KL; it is written as null.
        let kl = super::kl::kl_gaussian(w_mean, w_cov, &self.w_mean, &self.w_cov)
            .unwrap_or(f64::INFINITY);
        let probs = self.step_probabilities(w_mean, w_cov)?;
        let sets = self.step_sets();
        let min_corner_margin = probs
            .iter()
            .zip(&sets)
            .flat_map(|(p, (_, a))| p.iter().zip(a).map(|(p, a)| p - a))
            .fold(f64::INFINITY, f64::min);
        Ok(TaskSpaceReport {
            problem: self.file.name.clone(),
            method: method.to_string(),
            w_mean: w_mean.iter().copied().collect(),
            w_cov: w_cov
                .row_iter()
                .map(|r| r.iter().copied().collect())
                .collect(),
            kl,
            violation_rate: mc.violation_rate,
            step_violation_max: mc.step_violation_max,
            step_violation_max_step: mc.step_violation_max_step,
            wall_violation_rate: mc.wall_violation_rate,
            waypoint_miss_rate: mc.waypoint_miss_rate,
            n_samples,
            seed,
            time_s,
            optimized_parameters,
            estimated_all_feasible,
            verification,
            min_corner_margin,
            steps,
            details,
        })
    }

    /// Runs Algorithm 1 and builds its report.
    ///
    /// # Errors
    /// As [`TaskSpaceProblem::solve_ours`] and [`TaskSpaceProblem::report`].
    pub fn run_ours(
        &self,
        opts: &Algorithm1Options,
        n_samples: usize,
        seed: u64,
    ) -> Result<TaskSpaceReport> {
        let s = self.solve_ours(opts)?;
        let estimated_all_feasible = s.range_dropped_steps.is_empty()
            && s.reports
                .iter()
                .all(|r| matches!(r.status, StepStatus::Converged | StepStatus::MaxIters));
        let steps = serde_json::to_value(&s.reports).unwrap_or(serde_json::Value::Null);
        let details = serde_json::json!({
            "feature_steps": s.feature_steps,
            "steps_per_pass": s.steps_per_pass,
            "range_dropped_steps": s.range_dropped_steps,
            "passes_stop": s.stop,
            "redetect_rounds": self.redetect_rounds,
            "redetect_overrelaxation": self.redetect_overrelaxation,
            "kl_steps_sum": s.reports.iter().map(|r| r.kl).sum::<f64>(),
            "parameters": s.parameters,
            "refit": {
                "mean_residual_max": s.refit.mean_residual_max,
                "mean_residual_rms": s.refit.mean_residual_rms,
                "sigma_residual_max": s.refit.sigma_residual_max,
                "sigma_residual_rel_max": s.refit.sigma_residual_rel_max,
                "iterations": s.refit.iterations,
                "status": s.refit.status,
            },
            "time_optimization1_s": s.time_optimization1_s,
            "options": opts,
            "moment_set": self.moment_set,
            "range_constraints": self.range_constraints,
        });
        self.report(
            "ours",
            &s.refit.w_mean,
            &s.refit.w_cov,
            s.time_s,
            s.parameters.paper_way,
            estimated_all_feasible,
            steps,
            details,
            n_samples,
            seed,
        )
    }
}
