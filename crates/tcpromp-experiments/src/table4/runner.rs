//! Table 4's runner: builds the problems, runs both methods and writes the files.

use super::problems::{
    cpromp_outcome, infeasible_at_zero, monte_carlo_check, ours_outcome, success,
};
use super::records::{MethodOutcome, ProblemRecord, Row};
use super::{
    CONFIGURATIONS, CPROMP_CONFIGURATIONS, F_ZERO, MC_SAMPLES, QUICK_CONFIGURATIONS,
    QUICK_MC_SAMPLES, QUICK_SUCCESS_SAMPLES, SUCCESS_SAMPLES, alg2, cpromp_robot, output,
};
use crate::problems::{self, BuildOptions, SCENARIOS};
use crate::table2::mean_std;
use crate::{ExperimentOptions, ExperimentSummary, Result};
use rayon::prelude::*;
use std::fmt::Write;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::refit::RefitOptions;
use tcpromp::optimize::robot::optimize_promp;
use tcpromp::progress::{NoProgress, Observe, Progress};
use tcpromp_baselines::cpromp::CpOptions;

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
                    output::figure(&problem, &ours).to_svg(),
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
                alg2_success_rate: None,
                alg2_executions: 0,
                alg2_not_reached: 0,
                alg2_no_plan_configurations: 0,
            });
        }
    }
    // The paper's own success measure for ours: executions through Algorithm 2.
    let n_alg2 = if opts.quick {
        alg2::QUICK_EXECUTIONS
    } else {
        alg2::EXECUTIONS
    };
    let alg2_started = std::time::Instant::now();
    let (alg2_rates, alg2_records) = alg2::run(n_configs, n_alg2, opts.seed, opts.quick, &build)?;
    let alg2_s = alg2_started.elapsed().as_secs_f64();
    for r in rows.iter_mut().filter(|r| r.method == "ours") {
        if let Some(a) = SCENARIOS
            .iter()
            .position(|s| *s == r.scenario)
            .map(|i| &alg2_rates[i])
        {
            r.alg2_success_rate = a.rate();
            r.alg2_executions = a.reached;
            r.alg2_not_reached = a.not_reached;
            r.alg2_no_plan_configurations = a.no_plan;
        }
    }
    let alg2_doc = serde_json::json!({
        "executions_per_configuration": n_alg2,
        "mode_choice": "uniform",
        "configurations": n_configs,
        "time_s": alg2_s,
        "rates": SCENARIOS.iter().zip(&alg2_rates).map(|(s, a)| serde_json::json!({
            "scenario": s, "success_rate": a.rate(), "successes": a.successes,
            "reached": a.reached, "not_reached": a.not_reached,
            "configurations": a.configurations, "no_plan": a.no_plan,
        })).collect::<Vec<_>>(),
        "records": alg2_records,
    });
    write("table4.json", output::to_json(&rows)?, &mut files)?;
    write("table4_alg2.json", output::to_json(&alg2_doc)?, &mut files)?;
    write("table4.csv", output::csv(&rows), &mut files)?;
    write(
        "table4_problems.json",
        output::to_json(&records)?,
        &mut files,
    )?;
    write(
        "table4_monte_carlo.json",
        output::to_json(&mc_checks)?,
        &mut files,
    )?;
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
    output::table_text(&rows, &mut text);
    let _ = writeln!(
        text,
        "Algorithm 2 (ours, the paper's success measure): {n_alg2} executions per configuration, modes sampled uniformly, each through the ground-truth check; {alg2_s:.1} s"
    );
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
