//! The plan records (per segment, per mode) and the plan file: versioned JSON and its validation.

use super::AdaptScene;
use crate::adapt::segments::BoundaryKind;
use crate::demo::{Mode, Trajectory};
use crate::{Error, Result};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// Version of the plan file format; a plan with another version is rejected on load.
pub const PLAN_VERSION: u32 = 3;
/// The `format` tag of a plan file.
pub const PLAN_FORMAT: &str = "tcpromp-adapt-plan";

/// Training-set counts of a mode.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainingCounts {
    /// Grid via-points (= generalised tool trajectories).
    pub grid: usize,
    /// Trajectories kept for the ProMP.
    pub kept: usize,
    /// Dropped: IK failed at some step.
    pub ik_failures: usize,
    /// Dropped: a tool link touches an obstacle.
    pub tool_unsafe: usize,
    /// Kept, but a danger link hits an obstacle (what Algorithm 1 must repair).
    pub danger_link_hits: usize,
}

/// What Algorithm 1 did for a mode.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct OptimizationSummary {
    /// An estimate: no feature step ended infeasible or in a numerical failure under the
    /// moment-matched probabilities of Algorithm 1.
    pub estimated_all_feasible: bool,
    /// The sampling verdict on the refitted ProMP (`optimize::verify`): every chance constraint
    /// at every step holds within 3 standard errors; `None` when it was not run
    /// (`AdaptOptions::verify_modes` off, the default, or a failed refit). Algorithm 2 does not
    /// need it (every executed trajectory goes through the ground-truth check); when run, it is
    /// recorded so that a plan says what its ProMP is.
    pub sampling_verified: Option<bool>,
    /// Share of sampled trajectories of the refitted ProMP that enter some obstacle (`None`
    /// when the verification was not run).
    pub sampled_obstacle_violation_rate: Option<f64>,
    /// Feature steps that ended infeasible or failed.
    pub infeasible_steps: Vec<usize>,
    /// Share of the initial 2σ ranges kept.
    pub range_kept: f64,
    /// Optimisations 1 and 2 (s).
    pub time_s: f64,
    /// The refit's error when it failed (the bands then come from Optimisation 1's marginals).
    pub refit_error: Option<String>,
}

pub(super) fn summarize(
    r: &crate::optimize::MarginalsResult,
    range_kept: f64,
    time_s: f64,
    refit_error: Option<String>,
    verification: Option<&crate::optimize::verify::Verification>,
) -> OptimizationSummary {
    let infeasible_steps = r
        .feature_steps
        .iter()
        .zip(&r.reports)
        .filter(|(_, s)| {
            !matches!(
                s.status,
                crate::optimize::StepStatus::Converged | crate::optimize::StepStatus::MaxIters
            )
        })
        .map(|(t, _)| *t)
        .collect();
    OptimizationSummary {
        estimated_all_feasible: r.estimated_all_feasible(),
        sampling_verified: verification.map(|v| v.passed),
        sampled_obstacle_violation_rate: verification.map(|v| v.obstacle_union_violation_rate),
        infeasible_steps,
        range_kept,
        time_s,
        refit_error,
    }
}

/// One swept grid via-point: its success number and the ground truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// The via-point (m).
    pub via: [f64; 3],
    /// Feature steps whose bounded IK converged.
    pub success_number: usize,
    /// Every step has a joint solution (bounded, or in the hardware limits as a fallback).
    pub executable: bool,
    /// The ground-truth check passed (false when not executable).
    pub clear: bool,
    /// Smallest obstacle clearance on the dense check (m; null when not executable).
    pub min_clearance_m: Option<f64>,
    /// The check's first violation (or why there is no joint solution), when not clear.
    pub violation: Option<String>,
    /// 1/η (method.md §8: (L/L_min)(ΔP/ΔP_min)) of the swept trajectory, when it is clear.
    pub cost: Option<f64>,
}

/// The offline result of one mode of one segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModePlan {
    /// The mode.
    pub mode: Mode,
    /// Why the mode cannot be used (`None`: usable).
    pub excluded: Option<String>,
    /// Step times of the template (s).
    pub times_s: Vec<f64>,
    /// Template positions (m), T.
    pub template_positions: Vec<[f64; 3]>,
    /// Template orientations (w, x, y, z), T.
    pub template_orientations_wxyz: Vec<[f64; 4]>,
    /// t_via.
    pub via_step: usize,
    /// The feature via-point grid (m).
    pub grid: Vec<[f64; 3]>,
    /// μ_xyz of the sampling Gaussian (m): the mean of the sampling set — the better half, by
    /// cost, of the grid via-points whose swept trajectory reached the threshold and passed the
    /// ground-truth check (see [`sampling_gaussian`](super::sampling_gaussian)).
    pub via_mean: [f64; 3],
    /// σ_xyz of the sampling Gaussian (m): the sampling set's spread, at least
    /// [`SAMPLING_STD_FLOOR`](super::SAMPLING_STD_FLOOR) × the grid's σ on every axis the grid varies.
    pub via_std: [f64; 3],
    /// Mean 1/η of the sampling set's swept trajectories: what an execution of this mode is
    /// expected to cost; the online mode order uses it.
    pub expected_cost: Option<f64>,
    /// Training-set counts.
    pub training: TrainingCounts,
    /// Feature steps found by Algorithm 1.
    pub feature_steps: Vec<usize>,
    /// Algorithm 1 summary.
    pub optimization: OptimizationSummary,
    /// IK band per step and dof: (μ*_t − 2σ*_t, μ*_t + 2σ*_t) ∩ hardware limits, T × n_dofs.
    pub bounds: Vec<Vec<[f64; 2]>>,
    /// IK initial value per step: Ψ_tᵀ μ_w*, T × n_dofs.
    pub initial_q: Vec<Vec<f64>>,
    /// The grid sweep.
    pub sweep: Vec<SweepPoint>,
    /// Accept when the success number is ≥ this.
    pub threshold: usize,
    /// The threshold separates every swept success from every swept failure.
    pub separable: bool,
    /// Swept failures the threshold accepts (0 when separable).
    pub grid_false_accepts: usize,
    /// Offline time of this mode (s).
    pub offline_s: f64,
    /// Scale of the grid's ranges (1: the paper's grid; [`WIDER_GRID_SCALE`](super::WIDER_GRID_SCALE) after a retry).
    #[serde(default = "one")]
    pub grid_scale: f64,
}

fn one() -> f64 {
    1.0
}

impl ModePlan {
    pub(super) fn excluded(mode: Mode, reason: String) -> ModePlan {
        ModePlan {
            mode,
            excluded: Some(reason),
            times_s: Vec::new(),
            template_positions: Vec::new(),
            template_orientations_wxyz: Vec::new(),
            via_step: 0,
            grid: Vec::new(),
            via_mean: [0.0; 3],
            via_std: [0.0; 3],
            expected_cost: None,
            training: TrainingCounts::default(),
            feature_steps: Vec::new(),
            optimization: OptimizationSummary::default(),
            bounds: Vec::new(),
            initial_q: Vec::new(),
            sweep: Vec::new(),
            threshold: 0,
            separable: false,
            grid_false_accepts: 0,
            offline_s: 0.0,
            grid_scale: 1.0,
        }
    }

    /// The template trajectory stored in the plan.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a non-unit orientation or mismatched lengths.
    pub fn template(&self) -> Result<Trajectory> {
        let orientations = self
            .template_orientations_wxyz
            .iter()
            .enumerate()
            .map(|(t, q)| {
                crate::io::unit_quaternion_wxyz(*q, 1e-6).map_err(|norm| {
                    Error::invalid(
                        format!("template orientation of step {t}"),
                        format!("quaternion norm {norm}, not 1"),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Trajectory::new(
            self.times_s.clone(),
            self.template_positions
                .iter()
                .map(|p| Vector3::new(p[0], p[1], p[2]))
                .collect(),
            Some(orientations),
        )
    }
}

/// The offline result of one segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SegmentPlan {
    /// Segment index.
    pub index: usize,
    /// Index of the obstacle the segment passes.
    pub obstacle: usize,
    /// Local start (m).
    pub start: [f64; 3],
    /// Local end (m).
    pub end: [f64; 3],
    /// Tool orientation at the start (w, x, y, z).
    pub start_orientation_wxyz: [f64; 4],
    /// Tool orientation at the end (w, x, y, z).
    pub end_orientation_wxyz: [f64; 4],
    /// How the end was chosen.
    pub end_kind: BoundaryKind,
    /// Joint configuration at the start, shared with the previous segment (rad).
    pub start_q: Vec<f64>,
    /// Joint configuration at the end, shared with the next segment (rad).
    pub end_q: Vec<f64>,
    /// One plan per mode (above, left, right).
    pub modes: Vec<ModePlan>,
    /// Offline time of the segment (s).
    pub offline_s: f64,
}

/// The offline result: everything online execution needs. Versioned JSON ([`Plan::to_json`],
/// [`Plan::from_json_str`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    /// Always [`PLAN_FORMAT`].
    pub format: String,
    /// [`PLAN_VERSION`].
    pub version: u32,
    /// The scene the plan was made for (resolved, [`Scene::to_json`](crate::scene::Scene::to_json)).
    pub scene: serde_json::Value,
    /// Robot name.
    pub robot: String,
    /// Dofs of the robot.
    pub n_dofs: usize,
    /// Resamples per segment online.
    pub max_resamples: usize,
    /// The segments, in order.
    pub segments: Vec<SegmentPlan>,
    /// Offline wall-clock time (s; segments run in parallel).
    pub offline_s: f64,
}

fn invalid_plan(source: &str, what: impl std::fmt::Display) -> Error {
    Error::invalid(format!("plan {source}"), what.to_string())
}

impl Plan {
    /// The plan as pretty JSON.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when serialisation fails (non-finite numbers cannot occur: the
    /// plan is validated when made).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string_pretty(self)
            .map_err(|e| Error::invalid("plan", format!("cannot be written as JSON: {e}")))
    }

    /// Reads and validates a plan (`source` names it in errors).
    ///
    /// # Errors
    /// [`Error::Parse`] for malformed JSON or missing fields; [`Error::InvalidInput`] for another
    /// format or version, or values that are out of range or inconsistent.
    pub fn from_json_str(text: &str, source: &str) -> Result<Plan> {
        let plan: Plan = serde_json::from_str(text)
            .map_err(|e| Error::parse(source, e.line(), format!("not a plan file: {e}")))?;
        plan.validate(source)?;
        Ok(plan)
    }

    /// Checks the plan's values: format and version, shapes, finite numbers, bands lo ≤ hi.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] naming the first bad field.
    pub fn validate(&self, source: &str) -> Result<()> {
        if self.format != PLAN_FORMAT {
            return Err(invalid_plan(
                source,
                format!("format {:?}, expected {PLAN_FORMAT:?}", self.format),
            ));
        }
        if self.version != PLAN_VERSION {
            return Err(invalid_plan(
                source,
                format!(
                    "version {} but this program reads version {PLAN_VERSION}; make a new plan",
                    self.version
                ),
            ));
        }
        if self.segments.is_empty() {
            return Err(invalid_plan(source, "has no segments"));
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (i, s) in self.segments.iter().enumerate() {
            let at = |f: &str| format!("segment {i}: {f}");
            if s.index != i {
                return Err(invalid_plan(source, at("index out of order")));
            }
            if !finite(&s.start) || !finite(&s.end) {
                return Err(invalid_plan(source, at("start or end not finite")));
            }
            if s.start_q.len() != self.n_dofs || s.end_q.len() != self.n_dofs {
                return Err(invalid_plan(source, at("start_q / end_q length != n_dofs")));
            }
            if !finite(&s.start_q) || !finite(&s.end_q) {
                return Err(invalid_plan(source, at("start_q / end_q not finite")));
            }
            if i > 0 && self.segments[i - 1].end_q != s.start_q {
                return Err(invalid_plan(
                    source,
                    at("start_q differs from the previous segment's end_q"),
                ));
            }
            for m in &s.modes {
                if m.excluded.is_some() {
                    continue;
                }
                let at = |f: &str| format!("segment {i} mode {}: {f}", m.mode.name());
                let n = m.times_s.len();
                if n < 3
                    || m.template_positions.len() != n
                    || m.template_orientations_wxyz.len() != n
                {
                    return Err(invalid_plan(
                        source,
                        at("template lengths differ or < 3 steps"),
                    ));
                }
                if m.via_step == 0 || m.via_step >= n - 1 {
                    return Err(invalid_plan(source, at("via_step outside 1..T-2")));
                }
                if m.grid.is_empty() || !m.grid.iter().all(|p| finite(p)) {
                    return Err(invalid_plan(source, at("grid empty or not finite")));
                }
                if !finite(&m.via_mean) || !m.via_std.iter().all(|v| v.is_finite() && *v >= 0.0) {
                    return Err(invalid_plan(
                        source,
                        at("via_mean / via_std not finite or σ < 0"),
                    ));
                }
                if m.bounds.len() != n || m.initial_q.len() != n {
                    return Err(invalid_plan(source, at("bounds / initial_q need T rows")));
                }
                for t in 0..n {
                    if m.bounds[t].len() != self.n_dofs || m.initial_q[t].len() != self.n_dofs {
                        return Err(invalid_plan(
                            source,
                            at(&format!("step {t}: not n_dofs values")),
                        ));
                    }
                    if !finite(&m.initial_q[t])
                        || !m.bounds[t].iter().all(|b| finite(b) && b[0] <= b[1])
                    {
                        return Err(invalid_plan(
                            source,
                            at(&format!("step {t}: a band is reversed or not finite")),
                        ));
                    }
                }
                if m.feature_steps.iter().any(|&t| t >= n) {
                    return Err(invalid_plan(source, at("feature step beyond T")));
                }
                m.template()
                    .map_err(|e| invalid_plan(source, at(&e.to_string())))?;
            }
        }
        Ok(())
    }

    /// Checks that the plan was made for `scene` (same resolved obstacles, walls, poses, robot).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when it was not.
    pub fn check_scene(&self, scene: &AdaptScene, source: &str) -> Result<()> {
        if self.scene != scene.fingerprint || self.n_dofs != scene.chain.n_dofs() {
            let name = self.scene["name"].as_str().unwrap_or("?");
            return Err(invalid_plan(
                source,
                format!(
                    "made for scene {name:?} with other obstacles, walls or poses than scene {:?}; \
                     run without --plan to make a plan for this scene",
                    scene.name
                ),
            ));
        }
        // The bands are (μ* ± 2σ*) ∩ limits when made: a band beyond the robot's hardware limits,
        // or a boundary configuration outside them, was not made by `plan` for this robot.
        let limits = scene.chain.limits();
        let inside = |q: &[f64]| q.iter().zip(limits).all(|(v, (lo, hi))| lo <= v && v <= hi);
        for (i, s) in self.segments.iter().enumerate() {
            if !inside(&s.start_q) || !inside(&s.end_q) {
                return Err(invalid_plan(
                    source,
                    format!("segment {i}: start_q / end_q outside the robot's joint limits"),
                ));
            }
            for m in s.modes.iter().filter(|m| m.excluded.is_none()) {
                for (t, band) in m.bounds.iter().enumerate() {
                    let bad = band
                        .iter()
                        .zip(limits)
                        .position(|(b, (lo, hi))| b[0] < *lo || b[1] > *hi);
                    if let Some(j) = bad {
                        return Err(invalid_plan(
                            source,
                            format!(
                                "segment {i} mode {}: step {t} joint {}: band {:?} beyond the \
                                 joint limits [{}, {}]",
                                m.mode.name(),
                                j + 1,
                                band[j],
                                limits[j].0,
                                limits[j].1
                            ),
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}
