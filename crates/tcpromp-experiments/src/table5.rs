//! Table 5 (paper §4.3.2 (2)) and Figure 7: Algorithm 2 ("ours"), RRT-Connect and STOMP behind
//! [`MotionPlanner`] on the same varied configurations, every trajectory judged by the one
//! ground-truth check ([`plan_and_check`]), with the measures of method.md §8 from one shared
//! function ([`PathMetrics::of`]).
//!
//! Cases: [`VARIED_CONFIGURATIONS`] (30) configurations per scenario (hazardous, infinitely high,
//! varying) from [`varied_scene`]; `--quick` uses [`QUICK_CONFIGURATIONS`]. Per case, our offline
//! stage ([`tcpromp::adapt::plan()`]) runs once and is timed (`offline_time_s`), through
//! [`plan_cached_timed`]: a scene that `experiment paper` already planned with the same options
//! (Table 4's Algorithm-2 column, `experiment adapt`'s varied configurations) is not planned again,
//! and its `offline_time_s` is the time of that first planning. The online stage is
//! one [`Executor::execute`] (the executor's construction included in its time). All methods get
//! the same start and goal joint configurations: the plan's boundary configurations of the
//! first and last segment (the IK of the scene's start and end poses by
//! [`PlanningProblem::from_scene`] when there is no plan). A case whose offline stage finds no
//! safe movement is a failed trial of ours, never dropped; the planners still run on it.
//!
//! | field | meaning |
//! |---|---|
//! | `pose_change_*` | ΔP (rad) over the successful trials: mean, sample standard deviation |
//! | `path_length_m_*` | tool path length L (m), same |
//! | `energy_efficiency_*` | η, same |
//! | `success_rate` | successes / trials; success = the check finds the trajectory clear |
//! | `offline_time_s_mean` | mean time of the method's offline stage (0 for the planners) |
//! | `online_time_s_mean` | mean planning / online time over all trials (s) |
//! | `n` | trials (configurations) |
//!
//! Means and deviations are `null` when no trial succeeded; the deviation is 0 for one success.
//!
//! **Mode classification (Figure 7).** Each returned tool path is classified per obstacle by
//! where it passes it ([`classify_pass`]): with u the horizontal unit direction from the tool's
//! start to its goal and n = ẑ × u (the "left" direction, +y for a task along +x), the path's
//! crossings of the vertical plane through the obstacle's axis normal to u are found (linear
//! interpolation between steps). A crossing above the obstacle's top (of its enclosing vertical
//! cylinder, [`footprint`]) is `above`; below the top it is `left` when n·(p − c) > 0 and
//! `right` otherwise (c the axis). A path that never crosses the plane, or crosses it more than
//! once with different verdicts, is `ambiguous` for that obstacle. A trajectory's mode is the
//! common verdict of all its obstacles, `ambiguous` when they differ (the paper: "trajectories not
//! belonging to any modes are treated as ambiguous modes"). Only checked successes are counted.
//!
//! Files: this one runs the trials; `table5/modes.rs` classifies passes, `table5/records.rs`
//! makes the rows and writes them, `table5/figure.rs` draws Figure 7b.

use crate::adapt::{PlanOutcome, plan_cached_timed};
use crate::plot::{Circle, Figure, MarkerShape, Markers, Panel, Rect, Series, Stroke};
use crate::scenarios::{VARIED_CONFIGURATIONS, VariedScenario, varied_scene};
use crate::{ExperimentOptions, ExperimentSummary, Outputs, Result};
use nalgebra::Vector3;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tcpromp::adapt::fine_tune::footprint;
use tcpromp::adapt::{AdaptOptions, AdaptScene, Executor};
use tcpromp::check::CheckSettings;
use tcpromp::geometry::{Cylinder, Obstacle};
use tcpromp::scene::Scene;
use tcpromp_baselines::planner::{
    EndpointIk, MotionPlanner, PathMetrics, PlanReport, PlanStatus, PlanningProblem, plan_and_check,
};
use tcpromp_baselines::rrt_connect::RrtConnect;
use tcpromp_baselines::stomp::Stomp;

mod figure;
mod modes;
mod records;

pub use figure::figure_7b;
pub use modes::{PassMode, classify_pass, trajectory_mode};
pub use records::{ModeCounts, Table5Row, mode_counts, rows, write};

/// Configurations per scenario with `--quick`.
pub const QUICK_CONFIGURATIONS: usize = 2;
/// Seed of the synthetic demonstrations of our method (the one of `experiment adapt`, whose plan
/// cache Table 5 shares).
pub const DEMO_SEED: u64 = crate::adapt::DEMO_SEED;

/// Algorithm 2 behind [`MotionPlanner`]: the offline plan of one scene, made once by
/// [`Ours::prepare`]; each [`MotionPlanner::plan`] call is one online execution.
pub struct Ours {
    scene: AdaptScene,
    plan: PlanOutcome,
    /// Wall-clock time of the offline stage (s); for a plan reused from the process's cache, the
    /// time of its first making.
    pub offline_s: f64,
}

impl Ours {
    /// Runs the offline stage of Algorithm 2 on `scene` (timed), or takes the plan the process
    /// already made of the same scene with the same options ([`plan_cached_timed`]). "No safe
    /// movement" is kept as the reason every later execution fails, not an error.
    ///
    /// # Errors
    /// Bad scene data (see [`AdaptScene::from_scene`] and [`tcpromp::adapt::plan()`]).
    pub fn prepare(scene: &Scene, opts: &AdaptOptions) -> Result<Self> {
        let s = AdaptScene::from_scene(scene)?;
        let (plan, _reused, offline_s) = plan_cached_timed(&s, opts)?;
        Ok(Ours {
            scene: s,
            plan,
            offline_s,
        })
    }

    /// The plan's start and goal configurations (first segment's start, last segment's end).
    pub fn endpoints(&self) -> Option<(Vec<f64>, Vec<f64>)> {
        let p = self.plan.as_ref().ok()?;
        Some((
            p.segments.first()?.start_q.clone(),
            p.segments.last()?.end_q.clone(),
        ))
    }
}

impl MotionPlanner for Ours {
    fn name(&self) -> &str {
        "ours"
    }

    /// One online execution with `seed`; the problem's endpoints are the plan's (see
    /// [`Ours::endpoints`]), its scene must be the one the plan was made for.
    fn plan(&self, _problem: &PlanningProblem, seed: u64) -> tcpromp_baselines::Result<PlanReport> {
        let clock = Instant::now();
        let report = |status, trajectory, message: String, clock: Instant| PlanReport {
            planner: "ours".into(),
            status,
            trajectory,
            planning_time_s: clock.elapsed().as_secs_f64(),
            iterations: 1,
            validity_checks: 0,
            message,
        };
        let p = match &self.plan {
            Ok(p) => p,
            Err(reason) => {
                return Ok(report(
                    PlanStatus::Failed,
                    None,
                    format!("offline stage: {reason}"),
                    clock,
                ));
            }
        };
        let ex = Executor::new(&self.scene, p)?;
        let e = ex.execute(seed)?;
        let status = if e.success {
            PlanStatus::Solved
        } else {
            PlanStatus::Failed
        };
        Ok(report(
            status,
            e.trajectory,
            e.reason.unwrap_or_default(),
            clock,
        ))
    }
}

/// One configuration of one scenario.
pub struct Table5Case {
    /// "hazardous", "infinitely_high", "varying" (or any name).
    pub scenario: String,
    /// Index of the configuration within its scenario.
    pub configuration: usize,
    /// The planning problem (the same start and goal configurations for every method).
    pub problem: PlanningProblem,
    /// Our method prepared on this case's scene (`None`: the case runs the planners only).
    pub ours: Option<Ours>,
}

impl Table5Case {
    /// The case of `scene`: our offline stage, then the problem with the plan's endpoints (or the
    /// scene's IK endpoints when the offline stage found no safe movement).
    ///
    /// # Errors
    /// Bad scene data; [`tcpromp::Error::NoSolution`] when neither the plan nor IK gives the
    /// endpoints (the pose is out of reach).
    pub fn prepare(
        scenario: &str,
        configuration: usize,
        scene: &Scene,
        opts: &AdaptOptions,
    ) -> Result<Self> {
        let ours = Ours::prepare(scene, opts)?;
        let settings = CheckSettings::default();
        let problem = match ours.endpoints() {
            Some((q_start, q_goal)) => {
                let chain = scene.chain()?;
                let geometry = tcpromp::geometry::RobotGeometry::xarm7(&chain)?;
                PlanningProblem::new(
                    &scene.name,
                    chain,
                    geometry,
                    scene.obstacles.clone(),
                    scene.walls.clone(),
                    settings,
                    q_start,
                    q_goal,
                )?
            }
            None => PlanningProblem::from_scene(scene, settings, &EndpointIk::default())?,
        };
        Ok(Table5Case {
            scenario: scenario.to_string(),
            configuration,
            problem,
            ours: Some(ours),
        })
    }
}

/// One method on one case.
#[derive(Debug, Clone, Serialize)]
pub struct Trial {
    /// Scenario name.
    pub scenario: String,
    /// Configuration index.
    pub configuration: usize,
    /// Method name.
    pub method: String,
    /// The planner's own status.
    pub status: PlanStatus,
    /// The ground-truth check's verdict.
    pub success: bool,
    /// Offline time (s), 0 for methods without an offline stage.
    pub offline_time_s: f64,
    /// Planning (online) time (s).
    pub online_time_s: f64,
    /// Measures of the trajectory (successes only).
    pub metrics: Option<PathMetrics>,
    /// How the tool path passes each obstacle (when there is a trajectory).
    pub modes: Vec<PassMode>,
    /// The trajectory's mode (when there is a trajectory).
    pub mode: Option<PassMode>,
    /// The check's violations (empty on success) or the planner's message without a trajectory.
    pub notes: Vec<String>,
    /// Tool positions at the trajectory's steps (m), for the figure.
    #[serde(skip)]
    pub tool_path: Vec<Vector3<f64>>,
}

fn trial(
    case: &Table5Case,
    planner: &dyn MotionPlanner,
    offline_time_s: f64,
    seed: u64,
) -> Result<Trial> {
    let j = plan_and_check(planner, &case.problem, seed)?;
    let notes = match &j.check {
        Some(c) => c.violations.clone(),
        None => vec![j.report.message.clone()],
    };
    let mut tool_path = Vec::new();
    if let Some(t) = &j.report.trajectory {
        for i in 0..t.n_steps() {
            tool_path.push(case.problem.chain.fk(&t.step(i))?.tool().translation.vector);
        }
    }
    let modes: Vec<PassMode> = if tool_path.is_empty() {
        Vec::new()
    } else {
        case.problem
            .obstacles
            .iter()
            .map(|o: &Obstacle| classify_pass(&tool_path, &footprint(o)))
            .collect()
    };
    Ok(Trial {
        scenario: case.scenario.clone(),
        configuration: case.configuration,
        method: planner.name().to_string(),
        status: j.report.status,
        success: j.success,
        offline_time_s,
        online_time_s: j.report.planning_time_s,
        metrics: if j.success { j.metrics } else { None },
        mode: (!modes.is_empty()).then(|| trajectory_mode(&modes)),
        modes,
        notes,
        tool_path,
    })
}

/// Runs ours (when the case has it) and every planner on every case; the trial of
/// configuration `c` uses seed `seed + c` for every method.
///
/// # Errors
/// A planner's or the check's error (bad input), never a failed plan.
pub fn run_trials(
    cases: &[Table5Case],
    planners: &[&dyn MotionPlanner],
    seed: u64,
) -> Result<Vec<Trial>> {
    let mut trials = Vec::with_capacity(cases.len() * (planners.len() + 1));
    for case in cases {
        let s = seed + case.configuration as u64;
        if let Some(o) = &case.ours {
            trials.push(trial(case, o, o.offline_s, s)?);
        }
        for &p in planners {
            trials.push(trial(case, p, 0.0, s)?);
        }
    }
    Ok(trials)
}

/// The cases of the experiment: `n` configurations per scenario of [`VariedScenario::ALL`].
///
/// # Errors
/// As [`Table5Case::prepare`].
pub fn cases(n: usize, seed: u64, opts: &AdaptOptions) -> Result<Vec<Table5Case>> {
    let mut out = Vec::with_capacity(3 * n);
    for sc in VariedScenario::ALL {
        for c in 0..n {
            let scene = varied_scene(sc, c, seed)?;
            out.push(Table5Case::prepare(sc.name(), c, &scene, opts)?);
        }
    }
    Ok(out)
}

/// Runs Table 5 and Figure 7 (see the module documentation): writes the files of [`write()`] and
/// `fig7b.svg` (configuration 0 of the first scenario).
///
/// # Errors
/// Bad data, planner or check errors, and I/O errors; never a failed trial (which is counted).
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    let started = Instant::now();
    let n = opts.configurations.unwrap_or(if opts.quick {
        QUICK_CONFIGURATIONS
    } else {
        VARIED_CONFIGURATIONS
    });
    let cases = cases(n, opts.seed, &AdaptOptions::default())?;
    let (rrt, stomp) = (RrtConnect::default(), Stomp::default());
    let trials = run_trials(&cases, &[&stomp, &rrt], opts.seed)?;
    let rows = rows(&trials);
    let mut files = write(&opts.out_dir, &rows, &trials)?;
    if let Some(case) = cases.first() {
        let mut out = Outputs::new(&opts.out_dir);
        out.write("fig7b.svg", figure_7b(case, &trials).to_svg())?;
        files.extend(out.into_files());
    }
    let f = |v: Option<f64>| v.map_or("—".to_string(), |x| format!("{x:.3}"));
    let mut text = format!(
        "{:<16} {:<12} {:>14} {:>16} {:>14} {:>8} {:>10} {:>10} {:>3}\n",
        "scenario", "method", "ΔP (rad)", "L (m)", "η", "success", "offline_s", "online_s", "n"
    );
    for r in &rows {
        let _ = writeln!(
            text,
            "{:<16} {:<12} {:>6} ± {:<6} {:>7} ± {:<7} {:>6} ± {:<6} {:>7.1}% {:>10.3} {:>10.4} {:>3}",
            r.scenario,
            r.method,
            f(r.pose_change_mean),
            f(r.pose_change_std),
            f(r.path_length_m_mean),
            f(r.path_length_m_std),
            f(r.energy_efficiency_mean),
            f(r.energy_efficiency_std),
            100.0 * r.success_rate,
            r.offline_time_s_mean,
            r.online_time_s_mean,
            r.n
        );
    }
    text.push_str(
        "Figure 7 modes of the successes (above / left / right / ambiguous; not successful):\n",
    );
    for m in mode_counts(&trials) {
        let _ = writeln!(
            text,
            "{:<16} {:<12} {} / {} / {} / {}; {}",
            m.scenario, m.method, m.above, m.left, m.right, m.ambiguous, m.not_successful
        );
    }
    let _ = writeln!(
        text,
        "{n} configurations per scenario, seed {}, {:.1} s",
        opts.seed,
        started.elapsed().as_secs_f64()
    );
    Ok(ExperimentSummary { files, text })
}
