//! Table 5's rows and Figure 7's counts from the trials, and the files they are written to.

use super::*;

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
    out.write_json("table5.json", &rows)?;
    out.write("table5.csv", csv(rows))?;
    out.write_json("table5_trials.json", &trials)?;
    out.write_json("table5_modes.json", &mode_counts(trials))?;
    Ok(out.into_files())
}
