//! Settings, demonstrations, the scene and the observer of the offline stage.

use super::ModePlan;
use crate::adapt::fine_tune::footprint;
use crate::adapt::{XARM7_DANGER_LINKS, XARM7_TOOL_LINKS};
use crate::demo::{Mode, SyntheticDemonstrator, Trajectory};
use crate::geometry::{Cylinder, Obstacle, RobotGeometry, Wall};
use crate::optimize::Algorithm1Options;
use crate::optimize::refit::RefitOptions;
use crate::robot::Chain;
use crate::scene::{RobotSpec, Scene, TaskPose};
use crate::{Error, Result};
use std::sync::Arc;

/// Settings of the offline stage.
#[derive(Debug, Clone)]
pub struct AdaptOptions {
    /// Grid values per varied axis (above: n³ via-points, left / right: n²).
    pub grid_per_axis: usize,
    /// Basis functions per joint of the ProMPs.
    pub n_basis: usize,
    /// ε on the diagonal of Σ_w (rad²); 1e-9 keeps the ±2σ corners within the 1 mm waypoints.
    pub cov_regularization: f64,
    /// Floor of Σ_n (rad²).
    pub noise_floor: f64,
    /// Resamples per segment online before the execution gives up.
    pub max_resamples: usize,
    /// Links that make up the tool (training trajectories where they touch an obstacle are
    /// dropped).
    pub tool_links: Vec<String>,
    /// Links counted separately when they hit an obstacle on a training trajectory.
    pub danger_links: Vec<String>,
    /// Algorithm 1 settings.
    pub algorithm1: Algorithm1Options,
    /// Refit settings.
    pub refit: RefitOptions,
    /// Run the sampling verification (`optimize::verify`, 10⁴ sampled trajectories) on each
    /// mode's optimised ProMP and record its verdict in the plan. Off by default: Algorithm 2
    /// uses that ProMP only for its bands and initial values and puts every executed trajectory
    /// through the ground-truth check, and the verification was over half of the offline time.
    pub verify_modes: bool,
}

impl Default for AdaptOptions {
    fn default() -> Self {
        AdaptOptions {
            grid_per_axis: 4,
            n_basis: 35,
            cov_regularization: 1e-9,
            noise_floor: 1e-9,
            max_resamples: 100,
            tool_links: XARM7_TOOL_LINKS.iter().map(|s| s.to_string()).collect(),
            danger_links: XARM7_DANGER_LINKS.iter().map(|s| s.to_string()).collect(),
            algorithm1: Algorithm1Options::default(),
            refit: RefitOptions::default(),
            verify_modes: false,
        }
    }
}

/// One prepared (T-step) demonstration per mode.
#[derive(Debug, Clone)]
pub struct Demonstrations {
    /// Over the obstacle.
    pub above: Trajectory,
    /// Around its +y side.
    pub left: Trajectory,
    /// Around its −y side.
    pub right: Trajectory,
}

impl Demonstrations {
    /// The synthetic demonstrations of `seed` (the shipped `data/demos/<mode>.csv` are seed 7),
    /// prepared to `n_steps` steps.
    ///
    /// # Errors
    /// Those of the demonstrator and of [`crate::demo::prepare`].
    pub fn synthetic(seed: u64, n_steps: usize) -> Result<Self> {
        let one =
            |m: Mode| crate::demo::prepare(&SyntheticDemonstrator::new(m).generate(seed)?, n_steps);
        Ok(Demonstrations {
            above: one(Mode::Above)?,
            left: one(Mode::Left)?,
            right: one(Mode::Right)?,
        })
    }

    /// The demonstration of `mode`.
    pub fn get(&self, mode: Mode) -> &Trajectory {
        match mode {
            Mode::Above => &self.above,
            Mode::Left => &self.left,
            Mode::Right => &self.right,
        }
    }
}

/// A scene ready for Algorithm 2: the robot with its capsules, obstacles, walls, start and end.
#[derive(Debug, Clone)]
pub struct AdaptScene {
    /// Scene name.
    pub name: String,
    /// The robot.
    pub chain: Arc<Chain>,
    /// Its capsules.
    pub geometry: RobotGeometry,
    /// Obstacles (world frame).
    pub obstacles: Vec<Obstacle>,
    /// Walls (world frame).
    pub walls: Vec<Wall>,
    /// Task start tool pose.
    pub start: TaskPose,
    /// Task end tool pose.
    pub end: TaskPose,
    /// The scene resolved into the world frame ([`Scene::to_json`]): a plan is only used with the
    /// scene it was made for.
    pub fingerprint: serde_json::Value,
}

impl AdaptScene {
    /// The adaptation scene of a loaded scene file.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the scene has no start or end pose, no obstacle, or a robot
    /// other than the built-in `xarm7` (the only one with link capsules).
    pub fn from_scene(scene: &Scene) -> Result<Self> {
        if !matches!(&scene.robot, RobotSpec::Builtin(n) if n == "xarm7") {
            return Err(Error::invalid(
                format!("scene {} robot", scene.name),
                "Algorithm 2 needs the robot's link capsules; only the built-in xarm7 has them",
            ));
        }
        let pose = |p: &Option<TaskPose>, what: &str| {
            p.ok_or_else(|| {
                Error::invalid(
                    format!("scene {}", scene.name),
                    format!("has no [{what}] pose; adaptation needs [start] and [end]"),
                )
            })
        };
        if scene.obstacles.is_empty() {
            return Err(Error::invalid(
                format!("scene {} obstacles", scene.name),
                "none given; Algorithm 2 moves around at least one obstacle",
            ));
        }
        let chain = scene.chain()?;
        let geometry = RobotGeometry::xarm7(&chain)?;
        Ok(AdaptScene {
            name: scene.name.clone(),
            chain: Arc::new(chain),
            geometry,
            obstacles: scene.obstacles.clone(),
            walls: scene.walls.clone(),
            start: pose(&scene.start, "start")?,
            end: pose(&scene.end, "end")?,
            fingerprint: scene.to_json(),
        })
    }

    /// The obstacles' enclosing vertical cylinders.
    pub fn footprints(&self) -> Vec<Cylinder> {
        self.obstacles.iter().map(footprint).collect()
    }
}

/// Progress of the offline stage, for an observer (the library never prints).
#[derive(Debug, Clone)]
pub enum AdaptEvent<'a> {
    /// The segments and their boundary configurations are known.
    Segments {
        /// Number of segments.
        n_segments: usize,
    },
    /// Some segment has every mode excluded, so the boundary configurations are made again
    /// preferring obstacle clearance and every segment is prepared again (its modes follow as
    /// [`AdaptEvent::ModeDone`]; the plan keeps whichever attempt leaves fewer such segments).
    RetryWiderBoundaries {
        /// Number of segments that had every mode excluded in the first attempt.
        segments_without_mode: usize,
    },
    /// One mode of one segment is prepared (or excluded).
    ModeDone {
        /// Segment index.
        segment: usize,
        /// The mode's plan.
        mode: &'a ModePlan,
    },
}

/// Receives [`AdaptEvent`]s; called from worker threads.
pub trait AdaptObserver: Sync {
    /// One event.
    fn event(&self, event: &AdaptEvent<'_>);
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoObserver;

impl AdaptObserver for NoObserver {
    fn event(&self, _: &AdaptEvent<'_>) {}
}
