//! The output file of `tcpromp optimize --problem` ([`TaskSpaceReport`]) and the Monte-Carlo
//! rates it carries.

use super::*;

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
        let kl = crate::optimize::kl::kl_gaussian(w_mean, w_cov, &self.w_mean, &self.w_cov)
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
            "target_margins": self.target_margins,
            "reach_extrapolation_max": self.reach_extrapolation_max,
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
            "time_refit_s": s.time_refit_s,
            "time_detection_s": s.time_detection_s,
            "time_sides_s": s.time_sides_s,
            "sides": s.sides,
            "options": self.step_options(opts),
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
