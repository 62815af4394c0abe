#![doc = include_str!("../README.md")]
//!
//! # The pipeline
//!
//! Each stage is a module and uses only the stages before it (ARCHITECTURE.md has a paragraph
//! per stage):
//!
//! | # | stage | module | main items |
//! |---|---|---|---|
//! | 1 | demonstration: CSV, smoothing, resampling to T steps | [`demo`] | [`demo::load_csv`], [`demo::prepare`], [`Trajectory`] |
//! | 2 | generalisation to a new start, end and via-points (§2.1.1) | [`generalize`] | [`Template`], [`Task`], [`Variant`] |
//! | 3 | the robot: chain, FK, Jacobians, bounded IK | [`robot`] | [`Chain`], [`IkSolver`], [`IkTarget`] |
//! | 4 | the scene: obstacles, walls, start and end poses | [`scene`], [`geometry`] | [`Scene`], [`RobotGeometry`] |
//! | 5 | a joint-space ProMP of the joint trajectories (§2.1.2) | [`promp`] | [`ProMp`], [`FitOptions`] |
//! | 6 | the chance constraints of a scene (§2.2) | [`constraints`] | [`TaskConstraints`] |
//! | 7 | Algorithm 1: per-step KL optimisation, refit, sampling verification | [`optimize`] | [`optimize_promp`], [`PrompOptimization`] |
//! | 8 | Algorithm 2: modes, via-point grids, thresholds, segments | [`adapt`] | [`adapt::plan()`], [`Executor`] |
//! | 9 | the ground-truth check of a joint trajectory (method.md §7) | [`check`] | [`check_trajectory`], [`CheckScene`] |
//! | 10 | trajectories out: timing within limits, ROS JointTrajectory | [`trajectory`], [`timing`], [`ros`] | [`JointTrajectory`], [`timing::time_parametrize`] |
//!
//! [`metrics`] holds the paper's measures (Eqs. 5–6, Tables 4–5), [`progress`] the observer
//! through which long work reports (the library never prints), [`io`] the input rules and the
//! atomic file writes. `use tcpromp::prelude::*` brings the items of the table into scope.
//!
//! # Quick start
//!
//! From the shipped demonstration of the mode "above" and the single-obstacle scene: the
//! demonstration generalised through a 4 × 4 grid of via-points above the bottle, trajectory IK
//! of each, a joint-space ProMP of them, Algorithm 1 under the scene's chance constraints (its
//! verdict is the sampling verification, not the optimiser's own estimate), and the optimised
//! ProMP's mean through the ground-truth check. The `optimize` example is the same with printed
//! results (`cargo run --release -p tcpromp --example optimize`).
//!
//! ```
//! use tcpromp::prelude::*;
//! # fn main() -> tcpromp::Result<()> {
//! # let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
//! let scene = Scene::load(&root.join("scenes/single_obstacle.toml"))?;
//! let (chain, n_steps) = (scene.chain()?, 30);
//! let geometry = RobotGeometry::xarm7(&chain)?;
//! let cs = CheckScene::from_scene(&scene, &chain, &geometry)?;
//! let demo = demo::prepare(&demo::load_csv(&root.join("data/demos/above.csv"))?, n_steps)?;
//! let template = Template::from_trajectory(&demo)?;
//! let mut tools = Vec::new();
//! for i in 0..16 {
//!     // Via-points at step 15, x = 0.40 m: y from −0.02 to 0.02 m, z from 0.26 to 0.34 m.
//!     let (y, z) = (-0.02 + 0.04 * (i / 4) as f64 / 3.0, 0.26 + 0.08 * (i % 4) as f64 / 3.0);
//!     let task = Task::new(cs.start, cs.end).with_via(15, [0.40, y, z].into());
//!     tools.push(template.generate(&task, Variant::Exact)?);
//! }
//! let mut ik = IkSolver::new(&chain, IkOptions::default())?;
//! let set = joint_set(&mut ik, &cs, &tools, &gripper_down(), chain.home(), None, &[], &[])?;
//! let fit = FitOptions { cov_regularization: 1e-9, noise_floor: 1e-9, ..Default::default() };
//! let names = chain.dof_names().iter().map(|s| s.to_string()).collect();
//! let promp = ProMp::fit(&set.joint_trajectories, names, &fit)?;
//! let task = TaskConstraints::from_scene(&scene, n_steps, 0.0)?;
//! let r = optimize_promp(&promp, &task, &Algorithm1Options::default(), &RefitOptions::default())?;
//! assert!(r.verification.passed, "{:?}", r.verification.shortfalls);
//! let mean = JointTrajectory::new(demo.times_s, r.promp.trajectory(r.promp.w_mean(), n_steps))?;
//! let report = check_trajectory(&cs, &mean, &CheckSettings::default())?;
//! assert!(report.clear, "{:?}", report.violations);
//! # Ok(())
//! # }
//! ```
//!
//! `joint_set` solves every tool trajectory on one IK branch, pulled to a shared end
//! configuration (a 7-dof arm drifts in its null space otherwise), and drops those whose IK
//! fails; `gripper_down()` is the orientation of steps without one (the demonstration has them).
#![warn(missing_docs)]

pub mod error;
pub mod io;

pub mod adapt;
pub mod check;
pub mod constraints;
pub mod demo;
pub mod generalize;
pub mod geometry;
pub mod metrics;
pub mod optimize;
pub mod progress;
pub mod promp;
pub mod robot;
pub mod ros;
pub mod scene;
pub mod timing;
pub mod trajectory;

pub use adapt::{AdaptOptions, AdaptScene, Demonstrations, Executor, Plan};
pub use check::{CheckReport, CheckScene, CheckSettings, check_trajectory};
pub use constraints::TaskConstraints;
pub use demo::{Mode, Trajectory};
pub use error::{Error, Result};
pub use generalize::{Task, Template, Variant};
pub use geometry::{Obstacle, RobotGeometry, Wall};
pub use optimize::Algorithm1Options;
pub use optimize::refit::RefitOptions;
pub use optimize::robot::{PrompOptimization, optimize_promp};
pub use promp::{FitOptions, ProMp};
pub use robot::{Chain, IkOptions, IkSolver, IkTarget};
pub use scene::Scene;
pub use trajectory::JointTrajectory;

/// The main types and functions of every stage, for `use tcpromp::prelude::*` (the quick start
/// above uses nothing else).
pub mod prelude {
    pub use crate::adapt::ik::joint_set;
    pub use crate::adapt::{
        AdaptOptions, AdaptScene, Demonstrations, Execution, Executor, NoObserver, Plan, plan,
    };
    pub use crate::check::{CheckReport, CheckScene, CheckSettings, check_trajectory};
    pub use crate::constraints::TaskConstraints;
    pub use crate::demo::synthetic::gripper_down;
    pub use crate::demo::{self, Mode, Trajectory};
    pub use crate::error::{Error, Result};
    pub use crate::generalize::{Task, Template, Variant};
    pub use crate::geometry::{Obstacle, RobotGeometry, Wall};
    pub use crate::optimize::Algorithm1Options;
    pub use crate::optimize::refit::RefitOptions;
    pub use crate::optimize::robot::{PrompOptimization, optimize_promp};
    pub use crate::promp::{FitOptions, ProMp};
    pub use crate::robot::{Chain, IkOptions, IkSolver, IkTarget};
    pub use crate::scene::Scene;
    pub use crate::timing::{TimingLimits, time_parametrize};
    pub use crate::trajectory::JointTrajectory;
}
