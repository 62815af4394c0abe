//! Table 4 (paper §4.3.2): Algorithm 1 ("ours") against the constrained ProMPs of ref. \[22\]
//! ("cpromp"), from the same initial ProMP under the same task constraints, on the
//! single-obstacle scene and the three segments of the three-obstacle scene
//! ([`crate::problems`] builds one problem per varied configuration).
//!
//! Per method and scenario: optimised parameters (the paper's count: n_basis + n_basis(n_basis+1)/2
//! plus 2·7 per feature step for ours, the same 665 for ref. \[22\]; the full counts are in the
//! details file), optimisation time (wall clock, both methods on the same 2 cores), success rate
//! (share of [`SUCCESS_SAMPLES`] joint trajectories sampled, seeded, from the optimised ProMP that
//! pass the ground-truth check of method.md §7, pooled over the configurations) and range kept
//! (share of the initial 2σ joint ranges kept, method.md §8).
//!
//! Writes `table4.json` (rows `{scenario, method, optimized_parameters,
//! optimization_time_s_mean, optimization_time_s_std, success_rate, range_kept_mean,
//! range_kept_std, n}` plus extra fields), `table4.csv`, `table4_problems.json` (per problem:
//! trajectory counts, feature steps, per-method details), `table4_monte_carlo.json` (per
//! scenario, configuration 0: every constraint's moment-matched probability and its Monte-Carlo
//! estimate from [`MC_SAMPLES`] samples at each feature step after optimisation) and
//! `fig4b_<scenario>.svg` (initial vs optimised joint mean ± 2σ, feature steps marked).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (μ_w⁰, Σ_w⁰) | `problem.promp` | initial ProMP |
//! | (μ_t*, σ_t*) | `MarginalsResult::marginals` | optimised marginals (Optimisation 1) |
//! | (μ_w*, Σ_w*) | `PrompOptimization::promp`, `CpRun::promp` | optimised ProMPs |
//! | F_{k,t} | `StepReport::probabilities` | moment-matched constraint probabilities |

pub use tcpromp_baselines::cpromp_robot;

pub use cpromp_robot::{CpRun, REPELLER_OFFSET_M, RobotUt};

use crate::plot::{Figure, MarkerShape, Markers, Panel, Series, Stroke};
use crate::problems::{self, BuildOptions, Problem, SCENARIOS};
use crate::scenarios::N_STEPS;
use crate::table2::mean_std;
use crate::{ExperimentOptions, ExperimentSummary, Result};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use std::fmt::Write;
use tcpromp::constraints::monte_carlo;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::promp::initial_marginals;
use tcpromp::optimize::refit::RefitOptions;
use tcpromp::optimize::robot::{PrompOptimization, optimize_promp, range_kept};
use tcpromp::progress::{NoProgress, Observe, Progress};
use tcpromp::promp::ProMp;
use tcpromp_baselines::cpromp::{CpOptions, CpStatus};

/// Configurations per scenario of the full run (the paper's 30; `--configurations` overrides).
pub const CONFIGURATIONS: usize = 30;
/// Configurations per scenario on which ref. \[22\] runs in the full run (the first ones of each
/// scenario; ours runs on all): all 30, as the paper. At its default budget (10 rounds × ≤ 500
/// L-BFGS iterations) one problem takes 17–36 s of CPU on this 2-core machine, so the full
/// Table 4 takes about 70 minutes; `--cpromp-configurations 10` gives a 25-minute run, and every
/// row states its own n.
pub const CPROMP_CONFIGURATIONS: usize = CONFIGURATIONS;
/// Configurations per scenario of `--quick`.
pub const QUICK_CONFIGURATIONS: usize = 1;
/// Trajectories sampled from each optimised ProMP for the success rate.
pub const SUCCESS_SAMPLES: usize = 100;
/// Samples of `--quick`.
pub const QUICK_SUCCESS_SAMPLES: usize = 20;
/// Monte-Carlo samples per feature step in the side check.
pub const MC_SAMPLES: usize = 100_000;
/// Monte-Carlo samples of `--quick`.
pub const QUICK_MC_SAMPLES: usize = 10_000;

/// The paper's Table 4: (scenario, method, parameters, time, success, range kept).
pub const PAPER: [(&str, &str, &str, &str, &str, &str); 8] = [
    (
        "single",
        "cpromp",
        "665",
        "20.4586 s ± 4.2367 s",
        "96.67%",
        "85.46% ± 3.24%",
    ),
    (
        "single",
        "ours",
        "679 ± 14",
        "1.7904 s ± 0.1986 s",
        "100%",
        "98.74% ± 0.16%",
    ),
    (
        "segment_1",
        "cpromp",
        "665",
        "1204.32 s ± 48.52 s",
        "63.33%",
        "64.72% ± 5.79%",
    ),
    (
        "segment_1",
        "ours",
        "749 ± 56",
        "346.08 s ± 86.34 s",
        "93.33%",
        "85.48% ± 3.56%",
    ),
    (
        "segment_2",
        "cpromp",
        "665",
        "1365.38 s ± 49.37 s",
        "73.33%",
        "62.62% ± 4.28%",
    ),
    (
        "segment_2",
        "ours",
        "805 ± 70",
        "479.28 s ± 65.28 s",
        "90.00%",
        "79.49% ± 4.68%",
    ),
    (
        "segment_3",
        "cpromp",
        "665",
        "864.37 s ± 32.58 s",
        "80.00%",
        "73.52% ± 5.62%",
    ),
    (
        "segment_3",
        "ours",
        "707 ± 42",
        "273.58 s ± 57.42 s",
        "96.67%",
        "89.37% ± 3.56%",
    ),
];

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

fn promp_marginals(p: &ProMp) -> tcpromp::promp::FullMarginals {
    p.marginals()
}

fn ours_outcome(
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

fn cpromp_outcome(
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
fn monte_carlo_check(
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

/// Figure 4b: initial vs optimised (ours) joint mean ± 2σ over the steps, for the four joints
/// whose mean moves most at the feature steps.
fn figure(problem: &Problem, r: &PrompOptimization) -> Figure {
    let m0 = promp_marginals(&problem.promp);
    let m1 = promp_marginals(&r.promp);
    let n_dofs = problem.promp.n_dofs();
    let feats = &r.marginals.feature_steps;
    let mut change: Vec<(f64, usize)> = (0..n_dofs)
        .map(|k| {
            let c = feats
                .iter()
                .map(|&t| {
                    (m1.mu[t][k] - m0.mu[t][k]).abs() + (m1.sigma[t][k] - m0.sigma[t][k]).abs()
                })
                .fold(0.0, f64::max);
            (c, k)
        })
        .collect();
    change.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut joints: Vec<usize> = change.iter().take(4).map(|c| c.1).collect();
    joints.sort_unstable();
    let band = |m: &tcpromp::promp::FullMarginals, k: usize, s: f64| -> Vec<(f64, f64)> {
        (0..m.n_steps())
            .map(|t| (t as f64, m.mu[t][k] + s * 2.0 * m.sigma[t][k]))
            .collect()
    };
    let blue = "#1f77b4".to_string();
    let green = "#2ca02c".to_string();
    let panels = joints
        .iter()
        .map(|&k| {
            let mut series = Vec::new();
            for (m, color, name) in [(&m0, &blue, "initial"), (&m1, &green, "optimised (ours)")] {
                series.push(Series {
                    label: format!("{name} mean"),
                    points: band(m, k, 0.0),
                    color: color.clone(),
                    width: 2.5,
                    stroke: Stroke::Solid,
                });
                for s in [-1.0, 1.0] {
                    series.push(Series {
                        label: if s > 0.0 {
                            format!("{name} ±2σ")
                        } else {
                            String::new()
                        },
                        points: band(m, k, s),
                        color: color.clone(),
                        width: 1.0,
                        stroke: Stroke::Dashed,
                    });
                }
            }
            Panel {
                title: format!("joint {}", k + 1),
                x_label: "step".into(),
                y_label: "q (rad)".into(),
                series,
                markers: vec![Markers {
                    label: "feature steps".into(),
                    points: feats.iter().map(|&t| (t as f64, m1.mu[t][k])).collect(),
                    color: "#d62728".into(),
                    shape: MarkerShape::Dot,
                }],
                ..Panel::default()
            }
        })
        .collect();
    Figure {
        title: format!(
            "Fig. 4b: {} configuration {} — initial vs optimised ProMP (mean ± 2σ)",
            problem.spec.scenario, problem.spec.configuration
        ),
        panels,
    }
}

fn to_json<T: serde::Serialize>(v: &T) -> Result<String> {
    serde_json::to_string_pretty(v)
        .map_err(|e| tcpromp::Error::invalid("table4 JSON", e.to_string()).into())
}

fn fmt_pct(v: f64) -> String {
    format!("{:.2}%", 100.0 * v)
}

/// Runs Table 4.
///
/// # Errors
/// Problem building, optimisation or writing errors.
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    run_observed(opts, &mut NoProgress)
}

/// Runs Table 4, reporting each finished problem (scenario, configuration, feature steps and
/// both methods' times in `stage`) to `observer`; `total` is the number of problems.
///
/// # Errors
/// As [`run`].
pub fn run_observed(
    opts: &ExperimentOptions,
    observer: &mut dyn Observe,
) -> Result<ExperimentSummary> {
    let started = std::time::Instant::now();
    let n_configs = opts.configurations.unwrap_or(if opts.quick {
        QUICK_CONFIGURATIONS
    } else {
        CONFIGURATIONS
    });
    let samples = if opts.quick {
        QUICK_SUCCESS_SAMPLES
    } else {
        SUCCESS_SAMPLES
    };
    let mc_samples = if opts.quick {
        QUICK_MC_SAMPLES
    } else {
        MC_SAMPLES
    };
    let build = BuildOptions {
        grid_per_axis: if opts.quick {
            3
        } else {
            problems::SINGLE_GRID_PER_AXIS
        },
        segment_heights: if opts.quick {
            8
        } else {
            problems::SEGMENT_HEIGHTS
        },
        ..BuildOptions::default()
    };
    let mut ours_opts = Algorithm1Options::default();
    let mut refit_opts = RefitOptions::default();
    let mut cp_opts = CpOptions::default();
    if opts.quick {
        // A smoke test of the pipeline in the dev profile, not a measurement: short budgets.
        ours_opts.step.max_outer = 10;
        refit_opts.lbfgs.max_iters = 20;
        cp_opts.max_rounds = 1;
        cp_opts.lbfgs.max_iters = 5;
    }
    let n_cp = opts
        .cpromp_configurations
        .unwrap_or(CPROMP_CONFIGURATIONS)
        .min(n_configs);
    // (ours, ref. [22]) times on the problems both ran, for the same-run speed ratio.
    let mut paired_times: Vec<(f64, f64)> = Vec::new();
    // Per problem, ours: Optimisation 1, refits, detection, total (s), verification (s), steps
    // Infeasible at F ≈ 0, of them satisfiable by the sampling check, passes.
    let mut splits: Vec<[f64; 8]> = Vec::new();
    let mut rows = Vec::new();
    let mut records = Vec::new();
    let mut mc_checks = Vec::new();
    let mut files = Vec::new();
    let write = |name: &str, text: String, files: &mut Vec<std::path::PathBuf>| -> Result<()> {
        let path = opts.out_dir.join(name);
        tcpromp::io::write_atomic(&path, text.as_bytes())?;
        files.push(path);
        Ok(())
    };
    let (mut done, total) = (0, SCENARIOS.len() * n_configs);
    for scenario in SCENARIOS {
        let mut per_method: Vec<Vec<MethodOutcome>> = vec![Vec::new(), Vec::new()];
        let mut n_feats = Vec::new();
        // The problems are independent: build them in parallel; the methods then run one
        // problem at a time so that their timings do not share the cores with each other.
        let built: Vec<problems::Problem> = (0..n_configs)
            .into_par_iter()
            .map(|c| problems::build(problems::spec(scenario, c, opts.seed, &build)?, &build))
            .collect::<Result<_>>()?;
        for (c, problem) in built.into_iter().enumerate() {
            let seed = opts.seed.wrapping_add(1000 * c as u64 + 17);
            let context = |method: &str, e: String| {
                tcpromp::Error::invalid(
                    format!("table4 {scenario} configuration {c} ({method})"),
                    e,
                )
            };
            let ours = optimize_promp(&problem.promp, &problem.task, &ours_opts, &refit_opts)
                .map_err(|e| context("ours", e.to_string()))?;
            let (stuck, stuck_ok) = infeasible_at_zero(&ours);
            splits.push([
                ours.time_optimization1_s,
                ours.time_refit_s,
                ours.time_detection_s,
                ours.time_s,
                ours.time_verification_s,
                stuck as f64,
                stuck_ok as f64,
                ours.steps_per_pass.len() as f64,
            ]);
            let cp = if c < n_cp {
                Some(
                    cpromp_robot::run(&problem.promp, &problem.task, &cp_opts)
                        .map_err(|e| context("cpromp", e.to_string()))?,
                )
            } else {
                None
            };
            let stage = match &cp {
                Some(cp) => {
                    paired_times.push((ours.time_s, cp.time_s));
                    format!(
                        "table4 {scenario} c{c}: {} feature steps; ours {:.3} s, ref. [22] {:.2} s ({:?})",
                        problem.feature_steps.len(),
                        ours.time_s,
                        cp.time_s,
                        cp.result.status
                    )
                }
                None => format!(
                    "table4 {scenario} c{c}: {} feature steps; ours {:.3} s",
                    problem.feature_steps.len(),
                    ours.time_s
                ),
            };
            done += 1;
            observer.observe(&Progress {
                stage: &stage,
                done,
                total,
            });
            let o = ours_outcome(&problem, &ours, samples, seed)?;
            let p = cp
                .as_ref()
                .map(|cp| cpromp_outcome(&problem, cp, samples, seed))
                .transpose()?;
            if c == 0 {
                mc_checks.push(monte_carlo_check(&problem, &ours, mc_samples, opts.seed)?);
                write(
                    &format!("fig4b_{scenario}.svg"),
                    figure(&problem, &ours).to_svg(),
                    &mut files,
                )?;
            }
            n_feats.push(problem.feature_steps.len() as f64);
            let initial_success = success(&problem, &problem.promp, samples, seed)?;
            records.push(ProblemRecord {
                scenario: scenario.into(),
                configuration: c,
                mode: format!("{:?}", problem.spec.mode).to_lowercase(),
                via_points: problem.spec.via_points.len(),
                trajectories: problem.joint_trajectories.len(),
                ik_failures: problem.ik_failures,
                tool_unsafe: problem.tool_unsafe,
                danger_link_hits: problem.danger_link_hits,
                ik_max_position_error_m: problem.ik_max_position_error_m,
                feature_steps: problem.feature_steps.clone(),
                danger_feature_steps: problem.danger_feature_steps.clone(),
                initial_success_rate: initial_success as f64 / samples as f64,
                methods: std::iter::once(o.clone()).chain(p.clone()).collect(),
            });
            per_method[0].push(o);
            per_method[1].extend(p);
        }
        let (feat_mean, _) = mean_std(&n_feats);
        for outcomes in per_method.iter().filter(|o| !o.is_empty()) {
            let f = |g: &dyn Fn(&MethodOutcome) -> f64| {
                mean_std(&outcomes.iter().map(g).collect::<Vec<_>>())
            };
            let (params, params_std) = f(&|o| o.optimized_parameters as f64);
            let (full, _) = f(&|o| o.optimized_parameters_full as f64);
            let (t, t_std) = f(&|o| o.time_s);
            let (kept, kept_std) = f(&|o| o.range_kept);
            let (kept_before, _) = f(&|o| o.range_kept_before_refit);
            let (feasible, _) = f(&|o| f64::from(u8::from(o.feasible)));
            let ok: usize = outcomes.iter().map(|o| o.successes).sum();
            let total: usize = outcomes.iter().map(|o| o.samples).sum();
            rows.push(Row {
                scenario: scenario.into(),
                method: outcomes[0].method.clone(),
                optimized_parameters: params,
                optimized_parameters_std: params_std,
                optimized_parameters_full: full,
                optimization_time_s_mean: t,
                optimization_time_s_std: t_std,
                success_rate: ok as f64 / total.max(1) as f64,
                feasible_rate: feasible,
                range_kept_mean: kept,
                range_kept_std: kept_std,
                range_kept_before_refit_mean: kept_before,
                feature_steps_mean: feat_mean,
                n: outcomes.len(),
                samples_per_configuration: samples,
            });
        }
    }
    write("table4.json", to_json(&rows)?, &mut files)?;
    let mut csv = String::from(
        "scenario,method,optimized_parameters,optimization_time_s_mean,optimization_time_s_std,success_rate,range_kept_mean,range_kept_std,n\n",
    );
    for r in &rows {
        let _ = writeln!(
            csv,
            "{},{},{:.1},{:.6},{:.6},{:.4},{:.4},{:.4},{}",
            r.scenario,
            r.method,
            r.optimized_parameters,
            r.optimization_time_s_mean,
            r.optimization_time_s_std,
            r.success_rate,
            r.range_kept_mean,
            r.range_kept_std,
            r.n
        );
    }
    write("table4.csv", csv, &mut files)?;
    write("table4_problems.json", to_json(&records)?, &mut files)?;
    write("table4_monte_carlo.json", to_json(&mc_checks)?, &mut files)?;
    let which = if n_cp == n_configs {
        "both methods".to_string()
    } else {
        format!("ours, the first {n_cp} for ref. [22]")
    };
    let mut text = format!(
        "Table 4 — {n_configs} configuration(s) per scenario for {which} (the paper: 30), {samples} sampled trajectories per optimised ProMP checked by the ground-truth check; ref. [22] budget: {} rounds × ≤ {} L-BFGS iterations{}; total {:.1} s\n",
        cp_opts.max_rounds,
        cp_opts.lbfgs.max_iters,
        if opts.quick {
            " (quick smoke budgets for both methods)"
        } else {
            " (ref. [22]'s default: 10 × 500)"
        },
        started.elapsed().as_secs_f64()
    );
    let _ = writeln!(
        text,
        "{:<10} {:<7} {:>16} {:>22} {:>8} {:>16} | paper: params, time, success, range kept",
        "scenario", "method", "params", "time (s)", "success", "range kept"
    );
    for r in &rows {
        let paper = PAPER
            .iter()
            .find(|p| p.0 == r.scenario && p.1 == r.method)
            .map(|p| format!("{}, {}, {}, {}", p.2, p.3, p.4, p.5))
            .unwrap_or_default();
        let _ = writeln!(
            text,
            "{:<10} {:<7} {:>9.0} ± {:<4.0} {:>10.4} ± {:<9.4} {:>8} {:>7} ± {:<6} | {paper}",
            r.scenario,
            r.method,
            r.optimized_parameters,
            r.optimized_parameters_std,
            r.optimization_time_s_mean,
            r.optimization_time_s_std,
            fmt_pct(r.success_rate),
            fmt_pct(r.range_kept_mean),
            fmt_pct(r.range_kept_std),
        );
    }
    if !paired_times.is_empty() {
        let (ours_t, cp_t): (Vec<f64>, Vec<f64>) = paired_times.iter().copied().unzip();
        let (mo, _) = mean_std(&ours_t);
        let (mc, _) = mean_std(&cp_t);
        let ratio_min = paired_times
            .iter()
            .map(|(o, c)| c / o)
            .fold(f64::INFINITY, f64::min);
        let _ = writeln!(
            text,
            "Same problems, same run ({} problems): ours {mo:.3} s, ref. [22] {mc:.2} s on average — ref. [22] / ours = {:.0}× (lowest per problem {ratio_min:.0}×)",
            paired_times.len(),
            mc / mo
        );
    }
    if !splits.is_empty() {
        let col = |i: usize| splits.iter().map(|r| r[i]).collect::<Vec<_>>();
        let mean = |i: usize| mean_std(&col(i)).0;
        let sum = |i: usize| col(i).iter().sum::<f64>();
        let _ = writeln!(
            text,
            "Ours, mean per problem ({} problems): {:.1} ms = Optimisation 1 {:.1} ms + refits {:.1} ms + re-detection {:.1} ms ({:.1} passes); verification (not in the time) {:.1} ms",
            splits.len(),
            1e3 * mean(3),
            1e3 * mean(0),
            1e3 * mean(1),
            1e3 * mean(2),
            mean(7),
            1e3 * mean(4),
        );
        let _ = writeln!(
            text,
            "Ours, steps ending Infeasible at F < {F_ZERO:e}: {} in {} problems, of them satisfied in the sampling check: {}",
            sum(5),
            splits.iter().filter(|r| r[5] > 0.0).count(),
            sum(6),
        );
    }
    for m in &mc_checks {
        let _ = writeln!(
            text,
            "Monte-Carlo ({} samples/step) {} c0: feature steps {}, min MC probability after refit {:.4}, constraints below α − 0.005: {}",
            m["samples_per_step"],
            m["scenario"].as_str().unwrap_or(""),
            m["feature_steps"].as_array().map_or(0, Vec::len),
            m["min_monte_carlo_after_refit"]
                .as_f64()
                .unwrap_or(f64::NAN),
            m["constraints_below_alpha_minus_0.005_after_refit"]
        );
    }
    Ok(ExperimentSummary { files, text })
}
