//! Table 5 (paper §4.3.2 (2)) and Figure 7: Algorithm 2 ("ours"), RRT-Connect and STOMP behind
//! [`MotionPlanner`] on the same varied configurations, every trajectory judged by the one
//! ground-truth check ([`plan_and_check`]), with the measures of method.md §8 from one shared
//! function ([`PathMetrics::of`]).
//!
//! Cases: [`VARIED_CONFIGURATIONS`] (30) configurations per scenario (hazardous, infinitely high,
//! varying) from [`varied_scene`]; `--quick` uses [`QUICK_CONFIGURATIONS`]. Per case, our offline
//! stage ([`tcpromp::adapt::plan()`]) runs once and is timed (`offline_time_s`); the online stage is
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

use crate::plot::{Circle, Figure, MarkerShape, Markers, Panel, Rect, Series, Stroke};
use crate::scenarios::{VARIED_CONFIGURATIONS, VariedScenario, varied_scene};
use crate::{ExperimentOptions, ExperimentSummary, Outputs, Result};
use nalgebra::Vector3;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;
use tcpromp::adapt::fine_tune::footprint;
use tcpromp::adapt::{AdaptOptions, AdaptScene, Demonstrations, Executor, NoObserver, Plan, plan};
use tcpromp::check::CheckSettings;
use tcpromp::demo::DEFAULT_N_STEPS;
use tcpromp::geometry::{Cylinder, Obstacle};
use tcpromp::scene::Scene;
use tcpromp_baselines::planner::{
    EndpointIk, MotionPlanner, PathMetrics, PlanReport, PlanStatus, PlanningProblem, plan_and_check,
};
use tcpromp_baselines::rrt_connect::RrtConnect;
use tcpromp_baselines::stomp::Stomp;

/// Configurations per scenario with `--quick`.
pub const QUICK_CONFIGURATIONS: usize = 2;
/// Seed of the synthetic demonstrations of our method (as in `experiment adapt`).
pub const DEMO_SEED: u64 = 7;

/// Algorithm 2 behind [`MotionPlanner`]: the offline plan of one scene, made once by
/// [`Ours::prepare`]; each [`MotionPlanner::plan`] call is one online execution.
pub struct Ours {
    scene: AdaptScene,
    plan: std::result::Result<Plan, String>,
    /// Wall-clock time of the offline stage (s).
    pub offline_s: f64,
}

impl Ours {
    /// Runs the offline stage of Algorithm 2 on `scene` (timed). "No safe movement" is kept as
    /// the reason every later execution fails, not an error.
    ///
    /// # Errors
    /// Bad scene data (see [`AdaptScene::from_scene`] and [`plan()`]).
    pub fn prepare(scene: &Scene, opts: &AdaptOptions) -> Result<Self> {
        let clock = Instant::now();
        let s = AdaptScene::from_scene(scene)?;
        let demos = Demonstrations::synthetic(DEMO_SEED, DEFAULT_N_STEPS)?;
        let p = match plan(&s, &demos, opts, &NoObserver) {
            Ok(p) => Ok(p),
            Err(tcpromp::Error::NoSolution(reason)) => Err(reason),
            Err(e) => return Err(e.into()),
        };
        Ok(Ours {
            scene: s,
            plan: p,
            offline_s: clock.elapsed().as_secs_f64(),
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

/// Where a tool path passes an obstacle (Figure 7), see the module documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PassMode {
    /// Over the top.
    Above,
    /// On the left of the start→goal direction (n·(p − c) > 0).
    Left,
    /// On the right.
    Right,
    /// No crossing of the obstacle's plane, or crossings with different verdicts.
    Ambiguous,
}

impl PassMode {
    /// All four, in table order.
    pub const ALL: [PassMode; 4] = [
        PassMode::Above,
        PassMode::Left,
        PassMode::Right,
        PassMode::Ambiguous,
    ];

    /// The name used in result files.
    pub fn name(self) -> &'static str {
        match self {
            PassMode::Above => "above",
            PassMode::Left => "left",
            PassMode::Right => "right",
            PassMode::Ambiguous => "ambiguous",
        }
    }
}

/// Classifies how the tool path `path` passes the obstacle with enclosing cylinder `c` (rule in
/// the module documentation). `path` runs from its start to its goal.
pub fn classify_pass(path: &[Vector3<f64>], c: &Cylinder) -> PassMode {
    let (Some(first), Some(last)) = (path.first(), path.last()) else {
        return PassMode::Ambiguous;
    };
    let d = Vector3::new(last.x - first.x, last.y - first.y, 0.0);
    if d.norm() < 1e-9 {
        return PassMode::Ambiguous;
    }
    let u = d / d.norm();
    let n = Vector3::new(-u.y, u.x, 0.0);
    let axis = Vector3::new(c.x, c.y, 0.0);
    let station = |p: &Vector3<f64>| u.dot(&(Vector3::new(p.x, p.y, 0.0) - axis));
    let mut verdict: Option<PassMode> = None;
    for w in path.windows(2) {
        let (s0, s1) = (station(&w[0]), station(&w[1]));
        // A crossing: the signs differ, or the step ends exactly on the plane.
        if !((s0 < 0.0 && s1 >= 0.0) || (s0 > 0.0 && s1 <= 0.0)) {
            continue;
        }
        // s0 ≠ s1 here (s0 is strictly on one side, s1 on the other or on the plane).
        let t = s0 / (s0 - s1);
        let p = w[0] + (w[1] - w[0]) * t;
        let mode = if p.z > c.z_max {
            PassMode::Above
        } else if n.dot(&(Vector3::new(p.x, p.y, 0.0) - axis)) > 0.0 {
            PassMode::Left
        } else {
            PassMode::Right
        };
        match verdict {
            None => verdict = Some(mode),
            Some(v) if v != mode => return PassMode::Ambiguous,
            Some(_) => {}
        }
    }
    verdict.unwrap_or(PassMode::Ambiguous)
}

/// The trajectory's mode: the common verdict over all obstacles, ambiguous when they differ.
pub fn trajectory_mode(per_obstacle: &[PassMode]) -> PassMode {
    match per_obstacle.first() {
        Some(&m) if per_obstacle.iter().all(|&x| x == m) => m,
        _ => PassMode::Ambiguous,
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

/// One row of Table 5 (the JSON row format).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Table5Row {
    /// Scenario name.
    pub scenario: String,
    /// Method name.
    pub method: String,
    /// ΔP mean (rad).
    pub pose_change_mean: Option<f64>,
    /// ΔP sample standard deviation (rad).
    pub pose_change_std: Option<f64>,
    /// L mean (m).
    pub path_length_m_mean: Option<f64>,
    /// L sample standard deviation (m).
    pub path_length_m_std: Option<f64>,
    /// η mean.
    pub energy_efficiency_mean: Option<f64>,
    /// η sample standard deviation.
    pub energy_efficiency_std: Option<f64>,
    /// Successes / trials.
    pub success_rate: f64,
    /// Mean offline time (s).
    pub offline_time_s_mean: f64,
    /// Mean planning time (s).
    pub online_time_s_mean: f64,
    /// Trials.
    pub n: usize,
}

fn mean_std(values: &[f64]) -> (Option<f64>, Option<f64>) {
    if values.is_empty() {
        return (None, None);
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let var = if values.len() > 1 {
        values.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    (Some(mean), Some(var.sqrt()))
}

fn groups(trials: &[Trial]) -> Vec<((String, String), Vec<&Trial>)> {
    let mut out: Vec<((String, String), Vec<&Trial>)> = Vec::new();
    for t in trials {
        let key = (t.scenario.clone(), t.method.clone());
        match out.iter_mut().find(|(k, _)| *k == key) {
            Some((_, g)) => g.push(t),
            None => out.push((key, vec![t])),
        }
    }
    out
}

/// The rows of Table 5, one per (scenario, method) in first-appearance order. Every trial
/// counts in `n`, `success_rate` and the times; the measures are over the successes.
pub fn rows(trials: &[Trial]) -> Vec<Table5Row> {
    groups(trials)
        .into_iter()
        .map(|((scenario, method), group)| {
            let ok: Vec<&PathMetrics> = group
                .iter()
                .filter(|t| t.success)
                .filter_map(|t| t.metrics.as_ref())
                .collect();
            let (pc_m, pc_s) = mean_std(&ok.iter().map(|m| m.pose_change_rad).collect::<Vec<_>>());
            let (pl_m, pl_s) = mean_std(&ok.iter().map(|m| m.path_length_m).collect::<Vec<_>>());
            let (ee_m, ee_s) =
                mean_std(&ok.iter().map(|m| m.energy_efficiency).collect::<Vec<_>>());
            let n = group.len();
            let successes = group.iter().filter(|t| t.success).count();
            let mean = |f: fn(&Trial) -> f64| group.iter().map(|t| f(t)).sum::<f64>() / n as f64;
            Table5Row {
                pose_change_mean: pc_m,
                pose_change_std: pc_s,
                path_length_m_mean: pl_m,
                path_length_m_std: pl_s,
                energy_efficiency_mean: ee_m,
                energy_efficiency_std: ee_s,
                success_rate: successes as f64 / n as f64,
                offline_time_s_mean: mean(|t| t.offline_time_s),
                online_time_s_mean: mean(|t| t.online_time_s),
                n,
                scenario,
                method,
            }
        })
        .collect()
}

/// Figure 7's counts for one (scenario, method): trajectory modes of the checked successes.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ModeCounts {
    /// Scenario name.
    pub scenario: String,
    /// Method name.
    pub method: String,
    /// Successes passing every obstacle above.
    pub above: usize,
    /// … on the left.
    pub left: usize,
    /// … on the right.
    pub right: usize,
    /// Successes with no single mode.
    pub ambiguous: usize,
    /// Trials that were not successes (not classified).
    pub not_successful: usize,
}

/// The mode counts of Figure 7, one per (scenario, method).
pub fn mode_counts(trials: &[Trial]) -> Vec<ModeCounts> {
    groups(trials)
        .into_iter()
        .map(|((scenario, method), group)| {
            let count = |m: PassMode| {
                group
                    .iter()
                    .filter(|t| t.success && t.mode == Some(m))
                    .count()
            };
            ModeCounts {
                above: count(PassMode::Above),
                left: count(PassMode::Left),
                right: count(PassMode::Right),
                ambiguous: count(PassMode::Ambiguous),
                not_successful: group.iter().filter(|t| !t.success).count(),
                scenario,
                method,
            }
        })
        .collect()
}

fn to_json<T: Serialize>(v: &T) -> Result<String> {
    let mut s = serde_json::to_string_pretty(v)
        .map_err(|e| tcpromp::Error::invalid("table5 JSON", e.to_string()))?;
    s.push('\n');
    Ok(s)
}

fn csv(rows: &[Table5Row]) -> String {
    let o = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    let mut s = String::from(
        "scenario,method,pose_change_mean,pose_change_std,path_length_m_mean,path_length_m_std,\
         energy_efficiency_mean,energy_efficiency_std,success_rate,offline_time_s_mean,\
         online_time_s_mean,n\n",
    );
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            r.scenario,
            r.method,
            o(r.pose_change_mean),
            o(r.pose_change_std),
            o(r.path_length_m_mean),
            o(r.path_length_m_std),
            o(r.energy_efficiency_mean),
            o(r.energy_efficiency_std),
            r.success_rate,
            r.offline_time_s_mean,
            r.online_time_s_mean,
            r.n
        );
    }
    s
}

/// Writes `dir/table5.json` (the rows), `table5.csv`, `table5_trials.json` (every trial) and
/// `table5_modes.json` (Figure 7's counts), each atomically; returns the files.
///
/// # Errors
/// I/O errors naming the file.
pub fn write(dir: &Path, rows: &[Table5Row], trials: &[Trial]) -> Result<Vec<PathBuf>> {
    let mut out = Outputs::new(dir);
    out.write("table5.json", to_json(&rows)?)?;
    out.write("table5.csv", csv(rows))?;
    out.write("table5_trials.json", to_json(&trials)?)?;
    out.write("table5_modes.json", to_json(&mode_counts(trials))?)?;
    Ok(out.into_files())
}

/// The colour of a method in Figure 7b (the paper: ours red, RRT-Connect yellow, STOMP green).
fn method_color(method: &str) -> String {
    match method {
        "ours" => "#d62728".into(),
        "rrt_connect" => "#e6b400".into(),
        "stomp" => "#2ca02c".into(),
        _ => "#7f7f7f".into(),
    }
}

/// Figure 7b: the tool paths of every method on `case`, top view (x–y) and side view (x–z),
/// obstacles as their enclosing cylinders, each path labelled with its mode and verdict.
pub fn figure_7b(case: &Table5Case, trials: &[Trial]) -> Figure {
    let mine: Vec<&Trial> = trials
        .iter()
        .filter(|t| t.scenario == case.scenario && t.configuration == case.configuration)
        .filter(|t| !t.tool_path.is_empty())
        .collect();
    let z_top = mine
        .iter()
        .flat_map(|t| t.tool_path.iter().map(|p| p.z))
        .fold(0.0f64, f64::max)
        + 0.1;
    let grey = "#c8c8c8".to_string();
    let feet: Vec<Cylinder> = case.problem.obstacles.iter().map(footprint).collect();
    let mut top = Panel {
        title: "top view".into(),
        x_label: "x (m)".into(),
        y_label: "y (m)".into(),
        equal_aspect: true,
        ..Panel::default()
    };
    let mut side = Panel {
        title: "side view".into(),
        x_label: "x (m)".into(),
        y_label: "z (m)".into(),
        equal_aspect: true,
        ..Panel::default()
    };
    for c in &feet {
        top.circles.push(Circle {
            center: (c.x, c.y),
            radius: c.radius,
            fill: grey.clone(),
        });
        side.rects.push(Rect {
            min: (c.x - c.radius, c.z_min.max(0.0)),
            max: (c.x + c.radius, c.z_max.min(z_top)),
            fill: grey.clone(),
        });
    }
    for t in &mine {
        let label = format!(
            "{} ({}, {})",
            t.method,
            t.mode.map_or("—", PassMode::name),
            if t.success {
                "clear"
            } else {
                "rejected by the check"
            }
        );
        let stroke = if t.success {
            Stroke::Solid
        } else {
            Stroke::Dashed
        };
        let series = |points: Vec<(f64, f64)>, label: String| Series {
            label,
            points,
            color: method_color(&t.method),
            width: 2.0,
            stroke,
        };
        top.series.push(series(
            t.tool_path.iter().map(|p| (p.x, p.y)).collect(),
            label,
        ));
        side.series.push(series(
            t.tool_path.iter().map(|p| (p.x, p.z)).collect(),
            String::new(),
        ));
    }
    let (s, g) = (case.problem.start_position, case.problem.goal_position);
    for (panel, a, b) in [
        (&mut top, (s.x, s.y), (g.x, g.y)),
        (&mut side, (s.x, s.z), (g.x, g.z)),
    ] {
        panel.markers.push(Markers {
            label: String::new(),
            points: vec![a],
            color: "#000000".into(),
            shape: MarkerShape::Plus,
        });
        panel.markers.push(Markers {
            label: String::new(),
            points: vec![b],
            color: "#000000".into(),
            shape: MarkerShape::Circle,
        });
    }
    Figure {
        title: format!(
            "Fig. 7b: {} configuration {} — tool paths (ours red, RRT-Connect yellow, STOMP green)",
            case.scenario, case.configuration
        ),
        panels: vec![top, side],
    }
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
