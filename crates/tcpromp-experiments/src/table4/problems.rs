//! Table 4's per-problem evaluation: the sampled success count, the moment-matched
//! probabilities after optimisation, each method's [`MethodOutcome`] and the Monte-Carlo side check.

use super::CpRun;
use super::records::MethodOutcome;
use crate::Result;
use crate::problems::Problem;
use crate::scenarios::N_STEPS;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use tcpromp::constraints::monte_carlo;
use tcpromp::optimize::promp::initial_marginals;
use tcpromp::optimize::robot::{PrompOptimization, range_kept};
use tcpromp::promp::ProMp;
use tcpromp_baselines::cpromp::CpStatus;

/// How many of `samples` joint trajectories sampled (seeded) from `promp` pass the ground-truth
/// check of `problem`'s scene (method.md §7).
///
/// # Errors
/// The check's errors.
pub fn success(problem: &Problem, promp: &ProMp, samples: usize, seed: u64) -> Result<usize> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut ok = 0;
    for q in promp.sample_trajectories(samples, N_STEPS, &mut rng) {
        if problem.check(&q)?.clear {
            ok += 1;
        }
    }
    Ok(ok)
}

fn after(problem: &Problem, promp: &ProMp) -> Result<(f64, Vec<usize>)> {
    // The constraints keep the initial learned ranges: evaluate with the initial marginals'
    // constraint sets at the optimised marginals.
    let m0 = promp_marginals(&problem.promp);
    let m1 = promp_marginals(promp);
    let mut min_p = f64::INFINITY;
    let mut below = Vec::new();
    for t in 0..m0.n_steps() {
        let c = problem.task.for_step(t, &m0.mu[t], &m0.sigma[t])?;
        let mut e = tcpromp::constraints::Evaluation::default();
        tcpromp::constraints::ConstraintSet::evaluate(&c, &m1.mu[t], &m1.sigma[t], false, &mut e);
        let lo = e
            .probabilities
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min);
        min_p = min_p.min(lo);
        if lo < problem.task.alpha {
            below.push(t);
        }
    }
    Ok((min_p, below))
}

pub(super) fn promp_marginals(p: &ProMp) -> tcpromp::promp::FullMarginals {
    p.marginals()
}

pub(super) fn ours_outcome(
    problem: &Problem,
    r: &PrompOptimization,
    samples: usize,
    seed: u64,
) -> Result<MethodOutcome> {
    let (min_p, below) = after(problem, &r.promp)?;
    Ok(MethodOutcome {
        method: "ours".into(),
        optimized_parameters: r.parameters.paper_way,
        optimized_parameters_full: r.parameters.refit + r.parameters.per_step,
        time_s: r.time_s,
        successes: success(problem, &r.promp, samples, seed)?,
        samples,
        range_kept: r.range_kept,
        range_kept_before_refit: range_kept(
            &initial_marginals(&problem.promp)?,
            &r.marginals.marginals,
        )?,
        feasible: r.marginals.estimated_all_feasible(),
        min_probability_after: min_p,
        steps_below_alpha_after: below,
        details: serde_json::json!({
            "time_optimization1_s": r.time_optimization1_s,
            "time_refit_s": r.time_refit_s,
            "time_detection_s": r.time_detection_s,
            "time_verification_s": r.time_verification_s,
            "steps_per_pass": r.steps_per_pass,
            "redetect_stop": r.redetect_stop,
            "infeasible_at_zero": infeasible_at_zero(r),
            "verification_passed": r.verification.passed,
            "verification_shortfalls": r.verification.shortfalls.len(),
            "obstacle_union_violation_rate": r.verification.obstacle_union_violation_rate,
            "refit": {
                "mean_residual_max": r.refit.mean_residual_max,
                "mean_residual_rms": r.refit.mean_residual_rms,
                "sigma_residual_max": r.refit.sigma_residual_max,
                "sigma_residual_rel_max": r.refit.sigma_residual_rel_max,
                "iterations": r.refit.iterations,
                "status": r.refit.status,
            },
            "steps": r.marginals.reports.iter().map(|s| serde_json::json!({
                "step": s.step,
                "status": s.status,
                "outer_iterations": s.outer_iterations,
                "inner_iterations": s.inner_iterations,
                "min_probability": s.probabilities.iter().copied().fold(f64::INFINITY, f64::min),
                "kl": s.kl,
            })).collect::<Vec<_>>(),
        }),
    })
}

/// Below this moment-matched F a step counts as "at F ≈ 0" (the prior's probability underflowed).
pub const F_ZERO: f64 = 1e-20;

/// Steps of ours whose last report ended `Infeasible` with some F_j < [`F_ZERO`], and how many of
/// those the sampling verification of the final ProMP shows to hold (no shortfall at the step):
/// the underflow dead ends of issue 10 item 3.
pub fn infeasible_at_zero(r: &PrompOptimization) -> (usize, usize) {
    let reports = &r.marginals.reports;
    let stuck: Vec<usize> = reports
        .iter()
        .enumerate()
        .filter(|(i, rep)| {
            !reports[i + 1..].iter().any(|later| later.step == rep.step)
                && rep.status == tcpromp::optimize::StepStatus::Infeasible
                && rep.probabilities.iter().any(|p| *p < F_ZERO)
        })
        .map(|(_, rep)| rep.step)
        .collect();
    let satisfiable = stuck
        .iter()
        .filter(|&&t| !r.verification.shortfalls.iter().any(|s| s.step == t))
        .count();
    (stuck.len(), satisfiable)
}

pub(super) fn cpromp_outcome(
    problem: &Problem,
    r: &CpRun,
    samples: usize,
    seed: u64,
) -> Result<MethodOutcome> {
    let (min_p, below) = after(problem, &r.promp)?;
    let n_b = problem.promp.n_basis();
    let kept = range_kept(
        &initial_marginals(&problem.promp)?,
        &initial_marginals(&r.promp)?,
    )?;
    let max_g: Vec<f64> = r
        .result
        .g
        .iter()
        .map(|g| g.iter().copied().fold(f64::NEG_INFINITY, f64::max))
        .collect();
    Ok(MethodOutcome {
        method: "cpromp".into(),
        optimized_parameters: n_b + n_b * (n_b + 1) / 2,
        optimized_parameters_full: r.result.optimized_parameters,
        time_s: r.time_s,
        successes: success(problem, &r.promp, samples, seed)?,
        samples,
        range_kept: kept,
        range_kept_before_refit: kept,
        feasible: r.result.status == CpStatus::Feasible,
        min_probability_after: min_p,
        steps_below_alpha_after: below,
        details: serde_json::json!({
            "status": r.result.status,
            "rounds": r.result.rounds,
            "iterations": r.result.iterations,
            "evaluations": r.result.evaluations,
            "kl": r.result.kl,
            "verification_passed": r.verification.passed,
            "verification_shortfalls": r.verification.shortfalls.len(),
            "obstacle_union_violation_rate": r.verification.obstacle_union_violation_rate,
            "max_g_per_step": max_g,
        }),
    })
}

/// The Monte-Carlo side check of one problem: at every feature step, each constraint's
/// moment-matched probability at the optimised marginals (Optimisation 1 and after the refit)
/// and its Monte-Carlo estimate.
pub(super) fn monte_carlo_check(
    problem: &Problem,
    r: &PrompOptimization,
    n_samples: usize,
    seed: u64,
) -> Result<serde_json::Value> {
    let m0 = promp_marginals(&problem.promp);
    let m_refit = promp_marginals(&r.promp);
    let opt = &r.marginals.marginals;
    let mut steps = Vec::new();
    let (mut worst_mc, mut below) = (f64::INFINITY, 0usize);
    for &t in &r.marginals.feature_steps {
        let c = problem.task.for_step(t, &m0.mu[t], &m0.sigma[t])?;
        let (mu1, s1) = (opt.mu_at(t), opt.sigma_at(t));
        let mut e = tcpromp::constraints::Evaluation::default();
        tcpromp::constraints::ConstraintSet::evaluate(&c, &mu1, &s1, false, &mut e);
        let mc = monte_carlo(&c, &mu1, &s1, n_samples, seed.wrapping_add(t as u64))?;
        let mc_refit = monte_carlo(
            &c,
            &m_refit.mu[t],
            &m_refit.sigma[t],
            n_samples,
            seed.wrapping_add(1000 + t as u64),
        )?;
        for &p in &mc_refit {
            worst_mc = worst_mc.min(p);
            if p < problem.task.alpha - 0.005 {
                below += 1;
            }
        }
        let labels: Vec<String> = (0..tcpromp::constraints::ConstraintSet::n_constraints(&c))
            .map(|j| tcpromp::constraints::ConstraintSet::label(&c, j))
            .collect();
        steps.push(serde_json::json!({
            "step": t,
            "labels": labels,
            "moment_matched": e.probabilities,
            "monte_carlo": mc,
            "monte_carlo_after_refit": mc_refit,
        }));
    }
    Ok(serde_json::json!({
        "scenario": problem.spec.scenario,
        "configuration": problem.spec.configuration,
        "samples_per_step": n_samples,
        "alpha": problem.task.alpha,
        "feature_steps": r.marginals.feature_steps,
        "min_monte_carlo_after_refit": if worst_mc.is_finite() { worst_mc } else { 1.0 },
        "constraints_below_alpha_minus_0.005_after_refit": below,
        "steps": steps,
    }))
}
