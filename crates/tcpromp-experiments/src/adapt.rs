//! `experiment adapt`: Algorithm 2 on the paper's scenes (§4.1, §4.2, Figure 5) and on the varied
//! configurations of Tables 4–5, every execution through the ground-truth check.
//!
//! Writes `adapt.json`: per shipped scene the plan summary (per segment and mode: feature steps,
//! threshold, separable, training counts, exclusion reason), the executions (successes, accepted
//! modes per segment, attempts, threshold accepts and false accepts, online / check times), and
//! per varied scenario the success over its configurations with every failure's reason.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | executions | `n_executions` | 100 per scene (10 with `--quick`) |
//! | configurations | `n_configurations` | 30 per varied scenario (2 with `--quick`) |

use crate::scenarios::{VARIED_CONFIGURATIONS, VariedScenario, varied_scene};
use crate::{ExperimentOptions, ExperimentSummary, Outputs, Result};
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use tcpromp::adapt::{AdaptOptions, AdaptScene, Demonstrations, Executor, NoObserver, Plan, plan};
use tcpromp::demo::DEFAULT_N_STEPS;
use tcpromp::scene::Scene;

/// The shipped scenes, with the paper section they stand for.
pub const SCENES: [(&str, &str, &str); 6] = [
    (
        "single_obstacle",
        "§4.1, Figure 3",
        include_str!("../../../scenes/single_obstacle.toml"),
    ),
    (
        "three_obstacles",
        "§4.2, Figure 4",
        include_str!("../../../scenes/three_obstacles.toml"),
    ),
    (
        "infinitely_high",
        "Figure 5c",
        include_str!("../../../scenes/infinitely_high.toml"),
    ),
    (
        "infinitely_high_pair",
        "Figure 5c (pair)",
        include_str!("../../../scenes/infinitely_high_pair.toml"),
    ),
    (
        "varying_between",
        "Figure 5a",
        include_str!("../../../scenes/varying_between.toml"),
    ),
    (
        "varying_above",
        "Figure 5b",
        include_str!("../../../scenes/varying_above.toml"),
    ),
];

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn plan_summary(p: &Plan) -> Value {
    json!(p.segments.iter().map(|s| json!({
        "index": s.index, "end_kind": s.end_kind, "offline_s": s.offline_s,
        "modes": s.modes.iter().map(|m| json!({
            "mode": m.mode, "excluded": m.excluded, "feature_steps": m.feature_steps.len(),
            "threshold": m.excluded.is_none().then_some(m.threshold), "separable": m.separable,
            "grid_false_accepts": m.grid_false_accepts, "training": m.training,
            "sweep_clear": m.sweep.iter().filter(|p| p.clear).count(), "sweep": m.sweep.len(),
            "offline_s": m.offline_s, "grid_scale": m.grid_scale,
        })).collect::<Vec<_>>(),
    })).collect::<Vec<_>>())
}

/// Plans `scene` and runs `n` executions with seeds `seed..seed + n`.
fn run_scene(scene: &Scene, n: usize, seed: u64, opts: &AdaptOptions) -> Result<Value> {
    let s = AdaptScene::from_scene(scene)?;
    let demos = Demonstrations::synthetic(7, DEFAULT_N_STEPS)?;
    let p = match plan(&s, &demos, opts, &NoObserver) {
        Ok(p) => p,
        Err(tcpromp::Error::NoSolution(reason)) => {
            return Ok(json!({"success": 0, "n": n, "no_plan": reason}));
        }
        Err(e) => return Err(e.into()),
    };
    let ex = Executor::new(&s, &p)?;
    let mut modes: Vec<BTreeMap<String, usize>> = vec![BTreeMap::new(); p.segments.len()];
    let (mut successes, mut attempts, mut accepts, mut false_accepts) = (0, 0, 0, 0);
    let (mut online, mut check) = (Vec::new(), Vec::new());
    let mut failures = Vec::new();
    for i in 0..n {
        let e = ex.execute(seed + i as u64)?;
        online.push(e.online_s);
        check.push(e.check_s);
        accepts += e.threshold_accepts;
        false_accepts += e.threshold_false_accepts;
        for (k, seg) in e.segments.iter().enumerate() {
            attempts += seg.resamples + usize::from(seg.mode.is_some());
            if let Some(m) = seg.mode {
                *modes[k].entry(m.name().to_string()).or_default() += 1;
            }
        }
        if e.success {
            successes += 1;
        } else {
            failures.push(json!({"seed": seed + i as u64, "reason": e.reason}));
        }
    }
    Ok(json!({
        "success": successes, "n": n, "success_rate": successes as f64 / n as f64,
        "offline_s": p.offline_s, "online_s_total": online.iter().sum::<f64>(),
        "online_s_median": median(online), "check_s_median": median(check),
        "attempts": attempts, "threshold_accepts": accepts, "threshold_false_accepts": false_accepts,
        "modes_per_segment": modes, "plan": plan_summary(&p), "failures": failures,
    }))
}

/// Runs the experiment (see the module documentation).
///
/// # Errors
/// Errors of the scene files, the plan and the executions (bad data, not "no safe movement",
/// which is a counted failure).
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    let n_exec = if opts.quick { 10 } else { 100 };
    let n_conf = opts
        .configurations
        .unwrap_or(if opts.quick { 2 } else { VARIED_CONFIGURATIONS });
    let adapt_opts = AdaptOptions::default();
    let mut text = String::new();
    let mut scenes = serde_json::Map::new();
    let _ = writeln!(
        text,
        "scene                 paper             success  offline_s  online_ms(median)  false_accepts/accepts"
    );
    for (name, paper, toml) in SCENES {
        let scene = Scene::from_toml_str(toml, name, std::path::Path::new("."))?;
        let r = run_scene(&scene, n_exec, opts.seed, &adapt_opts)?;
        let _ = writeln!(
            text,
            "{name:<21} {paper:<17} {:>3}/{:<3} {:>9.2}  {:>17.3}  {}/{}",
            r["success"],
            r["n"],
            r["offline_s"].as_f64().unwrap_or(f64::NAN),
            r["online_s_median"].as_f64().unwrap_or(f64::NAN) * 1e3,
            r["threshold_false_accepts"],
            r["threshold_accepts"]
        );
        scenes.insert(name.into(), r);
    }
    let mut varied = serde_json::Map::new();
    for sc in VariedScenario::ALL {
        let mut ok = 0;
        let mut failures = Vec::new();
        for c in 0..n_conf {
            let scene = varied_scene(sc, c, opts.seed)?;
            let r = run_scene(&scene, 1, opts.seed, &adapt_opts)?;
            if r["success"] == 1 {
                ok += 1;
            } else {
                failures.push(json!({"configuration": c, "no_plan": r.get("no_plan"), "failures": r.get("failures")}));
            }
        }
        let _ = writeln!(
            text,
            "varied {:<15} {ok}/{n_conf} configurations succeeded",
            sc.name()
        );
        varied.insert(
            sc.name().into(),
            json!({"success": ok, "n": n_conf, "success_rate": ok as f64 / n_conf.max(1) as f64, "failures": failures}),
        );
    }
    let mut out = Outputs::new(&opts.out_dir);
    let doc = json!({"n_executions": n_exec, "n_configurations": n_conf, "seed": opts.seed,
        "scenes": scenes, "varied": varied});
    out.write(
        "adapt.json",
        serde_json::to_string_pretty(&doc)
            .map_err(|e| tcpromp::Error::invalid("adapt.json", e.to_string()))?,
    )?;
    Ok(ExperimentSummary {
        files: out.into_files(),
        text,
    })
}
