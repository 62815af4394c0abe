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
//! After the refit, Algorithm 1 is applied again to its own result ([`super::passes`], settings in
//! [`Algorithm1Options::redetect`]): a step the refit moved out of its constraints (one that was
//! not a feature step, or one left at α) is re-detected at the refitted marginals, optimised from
//! there, and the ProMP refitted, until no step violates. The constraints (ranges learned from the
//! initial ProMP) stay those of the first pass.
//!
//! Every result ends with the sampling verification of the optimised ProMP
//! ([`super::verify::verify_robot`]): whole joint trajectories sampled from (μ_w*, Σ_w*), every
//! constraint at every step. [`PrompOptimization::verification`] is the verdict;
//! [`MarginalsResult::estimated_all_feasible`] only the moment-matched estimate of Optimisation 1.

use super::passes::{PassProblem, PassStop, run_passes};
use super::promp::{initial_marginals, refit_promp};
use super::refit::{ParameterCount, RefitOptions, RefitResult};
use super::verify::{Verification, VerifyOptions, verify_robot};
use super::{Algorithm1Options, Marginals, MarginalsResult};
use crate::constraints::{self, ConstraintSet, TaskConstraints};
use crate::promp::ProMp;
use crate::{Error, Result};
use serde::Serialize;

/// What Algorithm 1 produced for a ProMP, with its sampling verification.
pub type PrompOptimization = RobotOptimization<Verification>;

/// What Algorithm 1 produced for a ProMP; `V` is the verification's verdict
/// ([`PrompOptimization`]) or [`NotVerified`] ([`UnverifiedOptimization`]).
#[derive(Debug, Clone)]
pub struct RobotOptimization<V> {
    /// The optimised ProMP (μ_w*, Σ_w*).
    pub promp: ProMp,
    /// Optimisation 1: the steps optimised in some pass (ascending), the per-step reports of
    /// every pass (pass by pass), and the first pass's optimised marginals.
    pub marginals: MarginalsResult,
    /// Optimisation 2: the last refit and its residuals.
    pub refit: RefitResult,
    /// Number of steps optimised in each pass (length 1 without re-detection).
    pub steps_per_pass: Vec<usize>,
    /// Why the re-detection passes ended.
    pub redetect_stop: PassStop,
    /// Wall-clock time of the refits, summed over the passes (s).
    pub time_refit_s: f64,
    /// Wall-clock time of the re-detection tests, summed over the passes (s).
    pub time_detection_s: f64,
    /// Parameter counts (the paper's way and in full).
    pub parameters: ParameterCount,
    /// Share of the initial 2σ ranges kept by the optimised ProMP.
    pub range_kept: f64,
    /// Wall-clock time of Optimisation 1 (s), summed over the passes.
    pub time_optimization1_s: f64,
    /// Wall-clock time of Optimisations 1 and 2 and the re-detection passes (s), the
    /// verification excluded.
    pub time_s: f64,
    /// Wall-clock time of the sampling verification (s; 0 before it ran).
    pub time_verification_s: f64,
    /// The sampling verification of the optimised ProMP: the verdict a success rests on
    /// ([`NotVerified`] until [`RobotOptimization::verify`] ran).
    pub verification: V,
}

/// Algorithm 1's result before the sampling verification ([`optimize_promp_unverified`]): the
/// optimised ProMP and what the passes did, with no verdict on the ProMP. Its type says so, and
/// [`RobotOptimization::verify`] turns it into a [`PrompOptimization`]. For callers that use the
/// optimised ProMP only as a prior and check what they execute themselves (Algorithm 2's bands
/// and initial values, every execution through the ground-truth check).
pub type UnverifiedOptimization = RobotOptimization<NotVerified>;

/// The verification slot of an [`UnverifiedOptimization`]: nothing has been sampled yet; it keeps
/// the initial marginals the verification's constraints are built from.
#[derive(Debug, Clone)]
pub struct NotVerified {
    initial: Marginals,
}

impl UnverifiedOptimization {
    /// Runs the sampling verification of the optimised ProMP with `verify_opts` against `task`'s
    /// constraints built from the initial marginals (the same `task` the optimisation ran on).
    ///
    /// # Errors
    /// Every error of [`verify_robot`] (fewer than [`super::verify::MIN_SAMPLES`] samples).
    pub fn verify(
        self,
        task: &TaskConstraints,
        verify_opts: &VerifyOptions,
    ) -> Result<PrompOptimization> {
        let t0 = std::time::Instant::now();
        let verification =
            verify_robot(&self.promp, task, &self.verification.initial, verify_opts)?;
        Ok(PrompOptimization {
            verification,
            time_verification_s: t0.elapsed().as_secs_f64(),
            promp: self.promp,
            marginals: self.marginals,
            refit: self.refit,
            steps_per_pass: self.steps_per_pass,
            redetect_stop: self.redetect_stop,
            time_refit_s: self.time_refit_s,
            time_detection_s: self.time_detection_s,
            parameters: self.parameters,
            range_kept: self.range_kept,
            time_optimization1_s: self.time_optimization1_s,
            time_s: self.time_s,
        })
    }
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
    /// Refit residuals (the last refit).
    pub refit: &'a RefitResult,
    /// Steps optimised in each re-detection pass.
    pub steps_per_pass: &'a [usize],
    /// Why the passes ended.
    pub redetect_stop: PassStop,
    /// Parameter counts.
    pub parameters: ParameterCount,
    /// Share of the initial 2σ ranges kept.
    pub range_kept: f64,
    /// Time of Optimisation 1 (s), summed over the passes.
    pub time_optimization1_s: f64,
    /// Time of the refits (s), summed over the passes.
    pub time_refit_s: f64,
    /// Time of Optimisations 1 and 2 with the passes (s), the verification excluded.
    pub time_s: f64,
    /// Time of the sampling verification (s).
    pub time_verification_s: f64,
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
            steps_per_pass: &self.steps_per_pass,
            redetect_stop: self.redetect_stop,
            parameters: self.parameters,
            range_kept: self.range_kept,
            time_optimization1_s: self.time_optimization1_s,
            time_refit_s: self.time_refit_s,
            time_s: self.time_s,
            time_verification_s: self.time_verification_s,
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
    optimize_promp_unverified(promp, task, opts, refit_opts)?.verify(task, verify_opts)
}

/// Runs Algorithm 1 on `promp` under `task` without the sampling verification: the optimised
/// ProMP is not called feasible by anything in the result ([`UnverifiedOptimization::verify`]
/// gives the verdict).
///
/// # Errors
/// As [`optimize_promp_with`], except the verification's.
pub fn optimize_promp_unverified(
    promp: &ProMp,
    task: &TaskConstraints,
    opts: &Algorithm1Options,
    refit_opts: &RefitOptions,
) -> Result<UnverifiedOptimization> {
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
    if !(task.alpha > 0.0 && task.alpha < 1.0) {
        return Err(Error::invalid(
            "alpha",
            format!("{} is not a probability in (0, 1)", task.alpha),
        ));
    }
    let start = std::time::Instant::now();
    let mut opts = opts.clone();
    opts.step.line_search_evaluations = opts.robot_line_search_evaluations;
    opts.step.max_evaluations = opts.robot_max_evaluations;
    opts.step.lbfgs.grad_tol = opts.robot_grad_tol;
    opts.step.budget_lookahead = opts.robot_budget_lookahead;
    let opts = &opts;
    let initial = initial_marginals(promp)?;
    let sets = task.for_steps(&initial.mu, &initial.sigma)?;
    let mut problem = RobotPasses {
        alpha: sets
            .iter()
            .map(|s| vec![task.alpha; s.n_constraints()])
            .collect(),
        sets: &sets,
        refit_opts,
    };
    let out = run_passes(
        &mut problem,
        promp.clone(),
        initial.clone(),
        opts,
        &opts.redetect,
    )?;
    let time_s = start.elapsed().as_secs_f64();
    let optimized = out.model;
    let range_kept = range_kept(&initial, &initial_marginals(&optimized)?)?;
    let mut feature_steps: Vec<usize> = out.reports.iter().map(|r| r.step).collect();
    feature_steps.sort_unstable();
    feature_steps.dedup();
    Ok(UnverifiedOptimization {
        verification: NotVerified { initial },
        time_verification_s: 0.0,
        parameters: ParameterCount::new(promp.n_dofs(), promp.n_basis(), out.reports.len()),
        promp: optimized,
        marginals: MarginalsResult {
            marginals: out.first_pass_marginals,
            feature_steps,
            reports: out.reports,
        },
        refit: out.refit,
        steps_per_pass: out.steps_per_pass,
        redetect_stop: out.stop,
        range_kept,
        time_optimization1_s: out.time_optimization1_s,
        time_refit_s: out.time_refit_s,
        time_detection_s: out.time_detection_s,
        time_s,
    })
}

/// The robot's problem as seen by the re-detection passes: the constraint sets of the initial
/// ProMP in every pass, the refit of [`refit_promp`].
struct RobotPasses<'a> {
    sets: &'a [constraints::StepConstraints],
    alpha: Vec<Vec<f64>>,
    refit_opts: &'a RefitOptions,
}

impl PassProblem for RobotPasses<'_> {
    type Model = ProMp;

    fn n_steps(&self) -> usize {
        self.sets.len()
    }

    fn begin_pass(&mut self, _initial: &Marginals) {}

    fn set(&self, t: usize) -> (&dyn ConstraintSet, &[f64]) {
        (&self.sets[t], &self.alpha[t])
    }

    fn refit(&self, model: &ProMp, targets: &Marginals) -> Result<(ProMp, RefitResult)> {
        refit_promp(model, targets, self.refit_opts)
    }

    fn marginals(&self, model: &ProMp) -> Option<Marginals> {
        initial_marginals(model).ok()
    }

    fn stop_on_repeated_infeasible(&self) -> bool {
        true
    }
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
