//! Table 5 (paper §4.3.2 (2)): every method behind [`MotionPlanner`] on the same cases, judged by
//! the ground-truth check, with the measures of method.md §8 from one shared function
//! ([`PathMetrics::of`]). A skeleton: the cases come from the caller (the shipped scenes today;
//! the Algorithm 2 issue's generator of 30 varied configurations per scenario at merge), and our
//! method joins through a [`MotionPlanner`] adapter with its offline time.
//!
//! | field | meaning |
//! |---|---|
//! | `pose_change_*` | ΔP (rad) over the successful trials: mean, sample standard deviation |
//! | `path_length_m_*` | tool path length L (m), same |
//! | `energy_efficiency_*` | η, same |
//! | `success_rate` | successes / trials; success = the check finds the trajectory clear |
//! | `offline_time_s_mean` | the method's offline stage (0 for the planners, which have none) |
//! | `online_time_s_mean` | mean planning time over all trials (s) |
//! | `n` | trials (configurations) |
//!
//! Means and deviations are `null` when no trial succeeded; the deviation is 0 for one success.

use crate::Result;
use serde::Serialize;
use std::path::Path;
use tcpromp_baselines::planner::{
    MotionPlanner, PathMetrics, PlanStatus, PlanningProblem, plan_and_check,
};

/// One configuration of one scenario.
#[derive(Debug, Clone)]
pub struct Table5Case {
    /// "hazardous", "infinitely_high", "varying" (or any name).
    pub scenario: String,
    /// Index of the configuration within its scenario.
    pub configuration: usize,
    /// The planning problem.
    pub problem: PlanningProblem,
}

/// A method of the table: a planner and the time of its offline stage.
pub struct Method<'a> {
    /// The planner (its [`MotionPlanner::name`] is the row's `method`).
    pub planner: &'a dyn MotionPlanner,
    /// Offline time (s), 0 for methods without an offline stage.
    pub offline_time_s: f64,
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
    /// Planning time (s).
    pub online_time_s: f64,
    /// Measures of the trajectory (when there is one).
    pub metrics: Option<PathMetrics>,
    /// The check's violations (empty on success) or the planner's message without a trajectory.
    pub notes: Vec<String>,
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
    /// Offline time (s).
    pub offline_time_s_mean: f64,
    /// Mean planning time (s).
    pub online_time_s_mean: f64,
    /// Trials.
    pub n: usize,
}

/// Runs every method on every case; trial `c` of each method uses seed `seed + configuration`.
///
/// # Errors
/// A planner's or the check's error (bad input), never a failed plan.
pub fn run_trials(cases: &[Table5Case], methods: &[Method], seed: u64) -> Result<Vec<Trial>> {
    let mut trials = Vec::with_capacity(cases.len() * methods.len());
    for case in cases {
        for m in methods {
            let j = plan_and_check(m.planner, &case.problem, seed + case.configuration as u64)?;
            let notes = match &j.check {
                Some(c) => c.violations.clone(),
                None => vec![j.report.message.clone()],
            };
            trials.push(Trial {
                scenario: case.scenario.clone(),
                configuration: case.configuration,
                method: m.planner.name().to_string(),
                status: j.report.status,
                success: j.success,
                online_time_s: j.report.planning_time_s,
                metrics: if j.success { j.metrics } else { None },
                notes,
            });
        }
    }
    Ok(trials)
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

/// The rows of Table 5, one per (scenario, method) in first-appearance order.
pub fn rows(trials: &[Trial], methods: &[Method]) -> Vec<Table5Row> {
    let mut keys: Vec<(String, String)> = Vec::new();
    for t in trials {
        let key = (t.scenario.clone(), t.method.clone());
        if !keys.contains(&key) {
            keys.push(key);
        }
    }
    keys.into_iter()
        .map(|(scenario, method)| {
            let group: Vec<&Trial> = trials
                .iter()
                .filter(|t| t.scenario == scenario && t.method == method)
                .collect();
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
            let offline = methods
                .iter()
                .find(|m| m.planner.name() == method)
                .map_or(0.0, |m| m.offline_time_s);
            Table5Row {
                pose_change_mean: pc_m,
                pose_change_std: pc_s,
                path_length_m_mean: pl_m,
                path_length_m_std: pl_s,
                energy_efficiency_mean: ee_m,
                energy_efficiency_std: ee_s,
                success_rate: successes as f64 / n.max(1) as f64,
                offline_time_s_mean: offline,
                online_time_s_mean: group.iter().map(|t| t.online_time_s).sum::<f64>()
                    / n.max(1) as f64,
                n,
                scenario,
                method,
            }
        })
        .collect()
}

/// Writes `dir/table5.json` (the rows) and `dir/table5_trials.json` (every trial), atomically.
///
/// # Errors
/// I/O errors naming the file.
pub fn write(dir: &Path, rows: &[Table5Row], trials: &[Trial]) -> Result<()> {
    let json = |v: serde_json::Value| {
        let mut s = serde_json::to_string_pretty(&v).expect("rows serialise");
        s.push('\n');
        s
    };
    tcpromp::io::write_atomic(
        &dir.join("table5.json"),
        json(serde_json::to_value(rows).expect("rows serialise")).as_bytes(),
    )?;
    tcpromp::io::write_atomic(
        &dir.join("table5_trials.json"),
        json(serde_json::to_value(trials).expect("trials serialise")).as_bytes(),
    )?;
    Ok(())
}
