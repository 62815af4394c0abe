//! A task's constraints over all steps, feature-step detection and the Monte-Carlo check
//! (method.md §5–§6).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | μ⁰_t, σ⁰_t | [`FullMarginals`] | the initial per-step marginals |
//! | q_min/max | [`JointRangeMode`] | μ⁰ ∓ 2σ⁰ ∩ hardware limits (paper) or hardware only |
//! | α | `alpha` | required confidence (0.95) |
//! | t_feature | [`StepProbabilities::violated`] non-empty | steps where some F_j < α |

use super::kinds::{
    DEFAULT_ALPHA, DEFAULT_WAYPOINT_TOLERANCE_M, JointRange, Repellers, VirtualWall, Waypoint,
};
use super::moment::MomentSet;
use super::step::StepConstraints;
use super::{ConstraintSet, Evaluation};
use crate::promp::FullMarginals;
use crate::robot::{Chain, Kinematics};
use crate::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::Serialize;
use std::sync::Arc;

/// Default number of Monte-Carlo samples per step.
pub const DEFAULT_MONTE_CARLO_SAMPLES: usize = 100_000;

/// Which joint ranges the joint-range constraints keep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum JointRangeMode {
    /// The paper's reading: the learned ranges μ⁰_t ∓ 2σ⁰_t, intersected with the hardware limits.
    #[default]
    Learned,
    /// The hardware limits only.
    HardwareOnly,
}

/// A waypoint that applies at one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepWaypoint {
    /// The step index t.
    pub step: usize,
    /// The waypoint.
    pub waypoint: Waypoint,
}

/// Every constraint of a task: which apply at which step, and the shared settings.
#[derive(Debug, Clone)]
pub struct TaskConstraints {
    /// The robot.
    pub chain: Arc<Chain>,
    /// The moment-matching set.
    pub set: MomentSet,
    /// Which joint ranges to keep.
    pub joint_range_mode: JointRangeMode,
    /// Waypoints with their steps.
    pub waypoints: Vec<StepWaypoint>,
    /// Walls (every step).
    pub walls: Vec<VirtualWall>,
    /// Repellers (every step).
    pub repellers: Option<Repellers>,
    /// Required confidence α.
    pub alpha: f64,
}

impl TaskConstraints {
    /// No constraints besides the joint ranges, corner set, α = 0.95.
    pub fn new(chain: Arc<Chain>) -> Self {
        TaskConstraints {
            chain,
            set: MomentSet::Corners,
            joint_range_mode: JointRangeMode::Learned,
            waypoints: Vec::new(),
            walls: Vec::new(),
            repellers: None,
            alpha: DEFAULT_ALPHA,
        }
    }

    /// The paper's start and end waypoints: the tool at `start` at step 0 and at `end` at step
    /// T − 1, within d = 1 mm.
    pub fn with_start_end(
        mut self,
        start: nalgebra::Vector3<f64>,
        end: nalgebra::Vector3<f64>,
        n_steps: usize,
    ) -> Self {
        let tool = self.chain.tool_frame();
        for (step, target) in [(0, start), (n_steps.saturating_sub(1), end)] {
            self.waypoints.push(StepWaypoint {
                step,
                waypoint: Waypoint {
                    frame: tool,
                    target,
                    tolerance_m: DEFAULT_WAYPOINT_TOLERANCE_M,
                },
            });
        }
        self
    }

    /// The joint ranges of step t given its initial marginal (μ⁰_t, σ⁰_t).
    pub fn joint_ranges(&self, mu0: &[f64], sigma0: &[f64]) -> Vec<JointRange> {
        self.chain
            .limits()
            .iter()
            .enumerate()
            .map(|(k, &(lo, hi))| match self.joint_range_mode {
                JointRangeMode::HardwareOnly => JointRange {
                    dof: k,
                    lower: lo,
                    upper: hi,
                },
                JointRangeMode::Learned => JointRange {
                    dof: k,
                    lower: (mu0[k] - 2.0 * sigma0[k]).max(lo),
                    upper: (mu0[k] + 2.0 * sigma0[k]).min(hi),
                },
            })
            .collect()
    }

    /// The [`StepConstraints`] of every step, from the initial marginals as `n_steps × n_dofs`
    /// matrices of means and standard deviations (row t is step t).
    ///
    /// # Errors
    /// As [`TaskConstraints::for_step`], naming the first step that fails.
    pub fn for_steps(
        &self,
        mu0: &nalgebra::DMatrix<f64>,
        sigma0: &nalgebra::DMatrix<f64>,
    ) -> Result<Vec<StepConstraints>> {
        let row =
            |m: &nalgebra::DMatrix<f64>, t: usize| m.row(t).iter().copied().collect::<Vec<_>>();
        (0..mu0.nrows())
            .map(|t| self.for_step(t, &row(mu0, t), &row(sigma0, t)))
            .collect()
    }

    /// The [`StepConstraints`] of step `t` with initial marginal (μ⁰_t, σ⁰_t).
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for μ⁰/σ⁰ of the wrong length; [`Error::InvalidInput`] when
    /// a learned range does not intersect the hardware limits (the demonstrations leave the
    /// robot's range at that step) or a definition is invalid.
    pub fn for_step(&self, t: usize, mu0: &[f64], sigma0: &[f64]) -> Result<StepConstraints> {
        let nd = self.chain.n_dofs();
        for (what, v) in [("μ⁰", mu0), ("σ⁰", sigma0)] {
            if v.len() != nd {
                return Err(Error::DimensionMismatch {
                    what: format!("{what} of step {t}"),
                    expected: nd,
                    found: v.len(),
                });
            }
            crate::error::ensure_finite(what, v)?;
        }
        let ranges = self.joint_ranges(mu0, sigma0);
        if let Some(r) = ranges.iter().find(|r| r.lower >= r.upper) {
            let names = self.chain.dof_names();
            return Err(Error::invalid(
                format!("joint range of {} at step {t}", names[r.dof]),
                format!(
                    "the learned range μ⁰ ∓ 2σ⁰ lies outside the hardware limits ([{:.4}, {:.4}] after intersection); check the demonstrations or use hardware-only ranges",
                    r.lower, r.upper
                ),
            ));
        }
        let waypoints = self
            .waypoints
            .iter()
            .filter(|w| w.step == t)
            .map(|w| w.waypoint)
            .collect();
        StepConstraints::new(
            self.chain.clone(),
            self.set,
            ranges,
            waypoints,
            self.walls.clone(),
            self.repellers.clone(),
        )
    }
}

/// One step's moment-matched constraint probabilities at given (μ, σ), before any optimisation
/// (Algorithm 1's per-step result is [`crate::optimize::StepReport`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StepProbabilities {
    /// Step index t.
    pub step: usize,
    /// Label of every constraint of the step.
    pub labels: Vec<String>,
    /// Moment-matched F_j of every constraint.
    pub probabilities: Vec<f64>,
    /// Indices j with F_j < α.
    pub violated: Vec<usize>,
    /// Monte-Carlo estimates of every F_j, when computed.
    pub monte_carlo: Option<Vec<f64>>,
}

/// Evaluates every step of the marginals and reports, per step, every constraint's moment-matched
/// probability and which violate α; steps are independent and evaluated in parallel. The
/// feature steps are those with a non-empty `violated` list.
///
/// # Errors
/// Every error of [`TaskConstraints::for_step`]; [`Error::InvalidInput`] when a waypoint's step
/// is beyond the marginals.
pub fn evaluate_steps(
    task: &TaskConstraints,
    marginals: &FullMarginals,
) -> Result<Vec<StepProbabilities>> {
    let n = marginals.n_steps();
    if let Some(w) = task.waypoints.iter().find(|w| w.step >= n) {
        return Err(Error::invalid(
            "waypoint step",
            format!("step {} but the ProMP has {n} steps", w.step),
        ));
    }
    (0..n)
        .into_par_iter()
        .map(|t| {
            let c = task.for_step(t, &marginals.mu[t], &marginals.sigma[t])?;
            let mut e = Evaluation::default();
            c.evaluate(&marginals.mu[t], &marginals.sigma[t], false, &mut e);
            let violated = (0..e.probabilities.len())
                .filter(|&j| e.probabilities[j] < task.alpha)
                .collect();
            Ok(StepProbabilities {
                step: t,
                labels: (0..c.n_constraints()).map(|j| c.label(j)).collect(),
                probabilities: e.probabilities,
                violated,
                monte_carlo: None,
            })
        })
        .collect()
}

/// Monte-Carlo estimate of every F_j of a step: the share of `n_samples` draws q ~ N(μ, diag σ²)
/// (joints independent, as moment matching assumes) for which the constraint holds.
///
/// Deterministic for a seed, whatever the thread count: the samples are drawn in 16 fixed
/// chunks, chunk i from `ChaCha8Rng::seed_from_u64(seed + i)`. Its standard error is
/// √(F(1 − F)/n) (≤ 0.0016 for n = 10⁵).
///
/// # Errors
/// [`Error::InvalidInput`] for `n_samples = 0`; [`Error::DimensionMismatch`] / [`Error::NotFinite`]
/// for a bad μ or σ.
pub fn monte_carlo(
    c: &StepConstraints,
    mu: &[f64],
    sigma: &[f64],
    n_samples: usize,
    seed: u64,
) -> Result<Vec<f64>> {
    const CHUNKS: usize = 16;
    if n_samples == 0 {
        return Err(Error::invalid("Monte-Carlo samples", "must be at least 1"));
    }
    for (what, v) in [("μ", mu), ("σ", sigma)] {
        if v.len() != c.n_dofs() {
            return Err(Error::DimensionMismatch {
                what: what.into(),
                expected: c.n_dofs(),
                found: v.len(),
            });
        }
        crate::error::ensure_finite(what, v)?;
    }
    let nc = c.n_constraints();
    let nd = c.n_dofs();
    let counts = (0..CHUNKS)
        .into_par_iter()
        .map(|chunk| {
            let n = n_samples / CHUNKS + usize::from(chunk < n_samples % CHUNKS);
            let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(chunk as u64));
            let mut kin = Kinematics::new(c.chain());
            let mut q = vec![0.0; nd];
            let mut clearance = Vec::new();
            let mut holds = vec![false; nc];
            let mut count = vec![0usize; nc];
            for _ in 0..n {
                for k in 0..nd {
                    let z: f64 = rng.sample(StandardNormal);
                    q[k] = mu[k] + sigma[k] * z;
                }
                c.holds_at(&q, &mut kin, &mut clearance, &mut holds);
                for (n, h) in count.iter_mut().zip(&holds) {
                    *n += usize::from(*h);
                }
            }
            count
        })
        .reduce(
            || vec![0usize; nc],
            |mut a, b| {
                for (x, y) in a.iter_mut().zip(b) {
                    *x += y;
                }
                a
            },
        );
    Ok(counts
        .iter()
        .map(|&k| k as f64 / n_samples as f64)
        .collect())
}

/// The Monte-Carlo estimates of every step in `reports` (see [`monte_carlo`]), step after step,
/// step t seeded with `seed + t`; each finished step is reported to `observer` (done = steps
/// finished, total = `reports.len()`), so a caller can show progress of this, the slow part of a
/// constraint report (10⁵ samples × every constraint per step).
///
/// # Errors
/// Those of [`TaskConstraints::for_step`] and [`monte_carlo`].
pub fn monte_carlo_reports(
    task: &TaskConstraints,
    marginals: &FullMarginals,
    reports: &mut [StepProbabilities],
    n_samples: usize,
    seed: u64,
    observer: &mut dyn crate::progress::Observe,
) -> Result<()> {
    let total = reports.len();
    for (done, r) in reports.iter_mut().enumerate() {
        let t = r.step;
        let stage = format!("Monte-Carlo check of step {t}");
        observer.observe(&crate::progress::Progress {
            stage: &stage,
            done,
            total,
        });
        let c = task.for_step(t, &marginals.mu[t], &marginals.sigma[t])?;
        r.monte_carlo = Some(monte_carlo(
            &c,
            &marginals.mu[t],
            &marginals.sigma[t],
            n_samples,
            seed.wrapping_add(t as u64),
        )?);
    }
    observer.observe(&crate::progress::Progress {
        stage: "Monte-Carlo check",
        done: total,
        total,
    });
    Ok(())
}

impl TaskConstraints {
    /// The constraints of a scene for a ProMP of `n_steps` steps: the scene's walls on the tool
    /// point, repellers of every moving link's capsules (links 1–7 and the gripper for the
    /// built-in xArm7) against every obstacle with the given margin, and — when the scene has
    /// start and end poses — the start/end waypoints on the tool at steps 0 and T − 1 (d = 1 mm).
    ///
    /// # Errors
    /// [`Error::Robot`] or [`Error::Io`] when the scene's robot cannot be built;
    /// [`Error::InvalidInput`] when the scene has obstacles but the robot has no capsule model.
    pub fn from_scene(scene: &crate::scene::Scene, n_steps: usize, margin: f64) -> Result<Self> {
        let chain = Arc::new(scene_chain(scene)?);
        let mut task = TaskConstraints::with_tool_walls(chain.clone(), &scene.walls);
        if !scene.obstacles.is_empty() {
            let geometry = crate::geometry::RobotGeometry::xarm7(&chain)?;
            task = task.with_clearance(geometry, scene.obstacles.clone(), margin)?;
        }
        if let (Some(s), Some(e)) = (scene.start, scene.end) {
            task = task.with_start_end(s.position, e.position, n_steps);
        }
        Ok(task)
    }

    /// No constraints besides the joint ranges and the given walls, each on the tool point at
    /// every step.
    pub fn with_tool_walls(chain: Arc<Chain>, walls: &[crate::geometry::Wall]) -> Self {
        let mut task = TaskConstraints::new(chain);
        let frame = task.chain.tool_frame();
        task.walls = walls
            .iter()
            .map(|w| VirtualWall { frame, wall: *w })
            .collect();
        task
    }

    /// Adds repellers of every capsule of `geometry` against every obstacle at every step, with
    /// the given margin (m), measured by the arm's witness model.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the geometry or an obstacle is not acceptable to
    /// [`crate::geometry::ArmClearance::new`].
    pub fn with_clearance(
        mut self,
        geometry: crate::geometry::RobotGeometry,
        obstacles: Vec<crate::geometry::Obstacle>,
        margin: f64,
    ) -> Result<Self> {
        let model = crate::geometry::ArmClearance::new(geometry, obstacles)?;
        self.repellers = Some(Repellers::with_witnesses(Arc::new(model), margin));
        Ok(self)
    }
}

/// The chain a scene names: the built-in xArm7 with gripper, or a URDF file.
///
/// # Errors
/// [`Error::Robot`] for an unknown built-in name; every URDF loading error.
pub fn scene_chain(scene: &crate::scene::Scene) -> Result<Chain> {
    match &scene.robot {
        crate::scene::RobotSpec::Builtin(name) if name == "xarm7" => {
            Ok(crate::robot::xarm7_gripper())
        }
        crate::scene::RobotSpec::Builtin(name) => Err(Error::Robot(format!(
            "unknown built-in robot {name:?}; use \"xarm7\" or a URDF path"
        ))),
        crate::scene::RobotSpec::Urdf(path) => Chain::from_urdf_file(path, None),
    }
}
