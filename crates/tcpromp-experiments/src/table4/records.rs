//! Table 4's records: the rows of `table4.json`, one method's outcome on one problem and one
//! problem's record in `table4_problems.json`.

/// One row of `table4.json`.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Row {
    /// "single", "segment_1", "segment_2", "segment_3".
    pub scenario: String,
    /// "ours" or "cpromp".
    pub method: String,
    /// Mean optimised parameters, the paper's count.
    pub optimized_parameters: f64,
    /// Sample standard deviation of it.
    pub optimized_parameters_std: f64,
    /// Mean parameters as actually optimised (ours: the refit's n_w + n_w(n_w+1)/2 + 14 per
    /// feature step; ref. \[22\]: n_w + n_w(n_w+1)/2).
    pub optimized_parameters_full: f64,
    /// Mean wall-clock optimisation time (s).
    pub optimization_time_s_mean: f64,
    /// Its sample standard deviation (s).
    pub optimization_time_s_std: f64,
    /// Share of sampled trajectories that pass the ground-truth check (pooled).
    pub success_rate: f64,
    /// Share of configurations whose optimisation reports every constraint met.
    pub feasible_rate: f64,
    /// Mean share of the initial 2σ ranges kept.
    pub range_kept_mean: f64,
    /// Its sample standard deviation.
    pub range_kept_std: f64,
    /// Ours: mean range kept by the Optimisation-1 marginals, before the refit (ref. \[22\]: the
    /// same as `range_kept_mean`).
    pub range_kept_before_refit_mean: f64,
    /// Mean number of feature steps (the same for both methods).
    pub feature_steps_mean: f64,
    /// Configurations.
    pub n: usize,
    /// Trajectories sampled per configuration for the success rate.
    pub samples_per_configuration: usize,
    /// Ours: the paper's own success measure — share of Algorithm 2 executions that pass the
    /// ground-truth check (pooled over the configurations; [`super::alg2`]). Absent for ref. \[22\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alg2_success_rate: Option<f64>,
    /// Ours: Algorithm 2 executions behind that rate (those that reached the segment).
    #[serde(default)]
    pub alg2_executions: usize,
    /// Ours: Algorithm 2 executions that stopped at an earlier segment (not in the rate).
    #[serde(default)]
    pub alg2_not_reached: usize,
    /// Ours: configurations whose Algorithm 2 plan found no safe movement (all their executions
    /// count as failures).
    #[serde(default)]
    pub alg2_no_plan_configurations: usize,
}

/// One method's outcome on one problem.
#[derive(Debug, Clone, serde::Serialize)]
pub struct MethodOutcome {
    /// "ours" or "cpromp".
    pub method: String,
    /// Paper-way parameter count.
    pub optimized_parameters: usize,
    /// Full parameter count.
    pub optimized_parameters_full: usize,
    /// Wall-clock time (s).
    pub time_s: f64,
    /// Sampled trajectories that pass the check.
    pub successes: usize,
    /// Sampled trajectories.
    pub samples: usize,
    /// Share of the initial 2σ ranges kept.
    pub range_kept: f64,
    /// Ours: range kept by the Optimisation-1 marginals (before the refit).
    pub range_kept_before_refit: f64,
    /// The method's own feasibility verdict.
    pub feasible: bool,
    /// Smallest moment-matched probability over all constraints and steps of the optimised ProMP.
    pub min_probability_after: f64,
    /// Steps of the optimised ProMP where some moment-matched probability is below α.
    pub steps_below_alpha_after: Vec<usize>,
    /// Method-specific details.
    pub details: serde_json::Value,
}

/// One problem's record in `table4_problems.json`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProblemRecord {
    /// Scenario.
    pub scenario: String,
    /// Configuration index.
    pub configuration: usize,
    /// Mode.
    pub mode: String,
    /// Via-points in the grid.
    pub via_points: usize,
    /// Trajectories kept.
    pub trajectories: usize,
    /// Dropped: IK failed.
    pub ik_failures: usize,
    /// Dropped: tool touches an obstacle.
    pub tool_unsafe: usize,
    /// Kept trajectories where links 4–6 hit an obstacle.
    pub danger_link_hits: usize,
    /// Largest IK position error (m).
    pub ik_max_position_error_m: f64,
    /// Feature steps.
    pub feature_steps: Vec<usize>,
    /// Feature steps where a link 4–6 repeller is violated.
    pub danger_feature_steps: Vec<usize>,
    /// Success rate of trajectories sampled from the initial ProMP.
    pub initial_success_rate: f64,
    /// Both methods.
    pub methods: Vec<MethodOutcome>,
}
