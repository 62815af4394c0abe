//! Algorithm 1 on a joint-space ProMP under a task's robot chance constraints (joint ranges,
//! waypoints, walls, repellers of `crate::constraints`): Optimisation 1 at the feature steps,
//! then the refit into an optimised ProMP (paper Algorithm 1, method.md §6).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (μ_w⁰, Σ_w⁰) | `promp` | initial ProMP |
//! | (μ_t⁰, σ_t⁰) | `initial` | its marginals |
//! | F_{k,t} | `task.for_step(t, …)` | the step's chance constraints |
//! | (μ_w*, Σ_w*) | [`PrompOptimization::promp`] | optimised ProMP |
//! | range kept | [`range_kept`] | share of the original 2σ ranges kept (Table 4's "loss") |
//!
//! Every result ends with the sampling verification of the optimised ProMP
//! ([`super::verify::verify_robot`]): whole joint trajectories sampled from (μ_w*, Σ_w*), every
//! constraint at every step. [`PrompOptimization::verification`] is the verdict;
//! [`MarginalsResult::estimated_all_feasible`] only the moment-matched estimate of Optimisation 1.

use super::promp::{initial_marginals, refit_promp};
use super::refit::{ParameterCount, RefitOptions, RefitResult};
use super::verify::{Verification, VerifyOptions, verify_robot};
use super::{Algorithm1Options, Marginals, MarginalsResult, StepConstraints, optimize_marginals};
use crate::constraints::{ConstraintSet, TaskConstraints};
use crate::promp::ProMp;
use crate::{Error, Result};
use serde::Serialize;

/// What Algorithm 1 produced for a ProMP.
#[derive(Debug, Clone)]
pub struct PrompOptimization {
    /// The optimised ProMP (μ_w*, Σ_w*).
    pub promp: ProMp,
    /// Optimisation 1: feature steps, per-step reports, optimised marginals.
    pub marginals: MarginalsResult,
    /// Optimisation 2: the refit and its residuals.
    pub refit: RefitResult,
    /// Parameter counts (the paper's way and in full).
    pub parameters: ParameterCount,
    /// Share of the initial 2σ ranges kept by the optimised ProMP.
    pub range_kept: f64,
    /// Wall-clock time of Optimisation 1 (s).
    pub time_optimization1_s: f64,
    /// Wall-clock time of Optimisations 1 and 2 (s), the verification excluded.
    pub time_s: f64,
    /// The sampling verification of the optimised ProMP: the verdict a success rests on.
    pub verification: Verification,
}

/// The report part of [`PrompOptimization`], for files.
#[derive(Debug, Clone, Serialize)]
pub struct PrompOptimizationReport<'a> {
    /// Feature steps.
    pub feature_steps: &'a [usize],
    /// Per feature step: status, iterations, probabilities, KL.
    pub steps: &'a [super::StepReport],
    /// An estimate, not a check: true when no feature step of Optimisation 1 ended
    /// `Infeasible` or `NumericalFailure` by its moment-matched probabilities.
    pub estimated_all_feasible: bool,
    /// The sampling verification of the optimised ProMP (`passed` is the verdict).
    pub verification: &'a Verification,
    /// Refit residuals.
    pub refit: &'a RefitResult,
    /// Parameter counts.
    pub parameters: ParameterCount,
    /// Share of the initial 2σ ranges kept.
    pub range_kept: f64,
    /// Time of Optimisation 1 (s).
    pub time_optimization1_s: f64,
    /// Time of Optimisations 1 and 2 (s).
    pub time_s: f64,
}

impl PrompOptimization {
    /// The serialisable report.
    pub fn report(&self) -> PrompOptimizationReport<'_> {
        PrompOptimizationReport {
            feature_steps: &self.marginals.feature_steps,
            steps: &self.marginals.reports,
            estimated_all_feasible: self.marginals.estimated_all_feasible(),
            verification: &self.verification,
            refit: &self.refit,
            parameters: self.parameters,
            range_kept: self.range_kept,
            time_optimization1_s: self.time_optimization1_s,
            time_s: self.time_s,
        }
    }
}

/// Share of the original ranges [μ⁰ − 2σ⁰, μ⁰ + 2σ⁰] covered by [μ − 2σ, μ + 2σ], averaged over
/// all steps and dofs (1 = nothing lost).
///
/// # Errors
/// [`Error::DimensionMismatch`] when the shapes differ.
pub fn range_kept(initial: &Marginals, optimized: &Marginals) -> Result<f64> {
    if initial.mu.shape() != optimized.mu.shape() {
        return Err(Error::DimensionMismatch {
            what: "optimised marginals (n_steps × n_dofs)".into(),
            expected: initial.mu.len(),
            found: optimized.mu.len(),
        });
    }
    let mut sum = 0.0;
    for (i, (&m0, &s0)) in initial.mu.iter().zip(initial.sigma.iter()).enumerate() {
        let (m, s) = (optimized.mu[i], optimized.sigma[i]);
        let overlap =
            ((m0 + 2.0 * s0).min(m + 2.0 * s) - (m0 - 2.0 * s0).max(m - 2.0 * s)).max(0.0);
        sum += overlap / (4.0 * s0);
    }
    Ok(sum / initial.mu.len() as f64)
}

/// The verification settings of [`optimize_promp`]: [`super::verify::MIN_SAMPLES`] joint
/// trajectories (every step's forward kinematics and clearances on each), seed 1, k = 3.
pub fn default_verify_options() -> VerifyOptions {
    VerifyOptions {
        n_samples: super::verify::MIN_SAMPLES,
        ..VerifyOptions::default()
    }
}

/// Runs Algorithm 1 on `promp` under `task` (its chain must have the ProMP's dofs), then the
/// sampling verification with [`default_verify_options`].
///
/// # Errors
/// As [`optimize_promp_with`].
pub fn optimize_promp(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
) -> Result<PrompOptimization> {
    optimize_promp_with(promp, task, opts, refit_opts, &default_verify_options())
}

/// Runs Algorithm 1 on `promp` under `task`, then the sampling verification of the optimised
/// ProMP with `verify_opts` against the constraints built from the initial marginals.
///
/// # Errors
/// [`Error::DimensionMismatch`] when the task's robot has another number of dofs; every error
/// of [`TaskConstraints::for_step`] (a learned range outside the hardware limits) and of the
/// refit and of the verification (fewer than [`super::verify::MIN_SAMPLES`] samples). Steps that
/// cannot meet their constraints are reported, not errors; so is a failed verification.
pub fn optimize_promp_with(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
    verify_opts: &VerifyOptions,
) -> Result<PrompOptimization> {
    if task.chain.n_dofs() != promp.n_dofs() {
        return Err(Error::DimensionMismatch {
            what: "robot dofs vs ProMP dofs".into(),
            expected: promp.n_dofs(),
            found: task.chain.n_dofs(),
        });
    }
    if let Some(w) = task.waypoints.iter().find(|w| w.step >= promp.n_steps()) {
        return Err(Error::invalid(
            "waypoint step",
            format!(
                "step {} but the ProMP has {} steps",
                w.step,
                promp.n_steps()
            ),
        ));
    }
    let start = std::time::Instant::now();
    let initial = initial_marginals(promp)?;
    let sets = task.for_steps(&initial.mu, &initial.sigma)?;
    let step_constraints: Vec<StepConstraints<'_>> = sets
        .iter()
        .map(|s| StepConstraints::uniform(s as &dyn ConstraintSet, task.alpha))
        .collect();
    let marginals = optimize_marginals(&initial, &step_constraints, opts)?;
    let time_optimization1_s = start.elapsed().as_secs_f64();
    let (optimized, refit) = refit_promp(promp, &marginals.marginals, refit_opts)?;
    let time_s = start.elapsed().as_secs_f64();
    let range_kept = range_kept(&initial, &initial_marginals(&optimized)?)?;
    let verification = verify_robot(&optimized, task, &initial, verify_opts)?;
    Ok(PrompOptimization {
        verification,
        parameters: ParameterCount::new(
            promp.n_dofs(),
            promp.n_basis(),
            marginals.feature_steps.len(),
        ),
        promp: optimized,
        marginals,
        refit,
        range_kept,
        time_optimization1_s,
        time_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn range_kept_is_one_for_the_prior_and_half_for_a_halved_sigma() {
        let m = Marginals::new(DMatrix::zeros(3, 2), DMatrix::from_element(3, 2, 0.2)).unwrap();
        assert!((range_kept(&m, &m).unwrap() - 1.0).abs() < 1e-12);
        let half = Marginals::new(DMatrix::zeros(3, 2), DMatrix::from_element(3, 2, 0.1)).unwrap();
        assert!((range_kept(&m, &half).unwrap() - 0.5).abs() < 1e-12);
        let shifted = Marginals::new(
            DMatrix::from_element(3, 2, 0.4),
            DMatrix::from_element(3, 2, 0.2),
        )
        .unwrap();
        assert!((range_kept(&m, &shifted).unwrap() - 0.5).abs() < 1e-12);
    }
}
