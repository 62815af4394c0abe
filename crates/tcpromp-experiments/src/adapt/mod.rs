//! `experiment adapt`: Algorithm 2 on the paper's scenes (§4.1, §4.2, Figure 5) and on the varied
//! configurations of Tables 4–5, every execution through the ground-truth check.
//!
//! Each shipped scene is planned once and executed twice over: with the paper's mode choice
//! ([`ModeChoice::Uniform`]: every attempt samples a non-excluded mode uniformly; the per-mode
//! counts of Figure 3b) and with the library's default ([`ModeChoice::Efficient`]), seeds
//! `seed..seed + n` each. Writes `adapt.json`: per shipped scene the plan summary (per segment and
//! mode: feature steps, threshold, the grid sweep with its executed and clear counts — the
//! paper's "executed out of 100 feature via-points" —, training counts, exclusion reason), both
//! runs (successes, accepted modes per segment, attempts, threshold accepts and false accepts,
//! online / check / total times, every failure with its reason), and per varied scenario the
//! success over its configurations with every failure's reason; and the figures
//! `fig3c_single_obstacle.svg` (executed tool paths per mode), `fig4c_three_obstacles_<mode>.svg`
//! (success number against the ground truth over the sweep, threshold line),
//! `fig4d_three_obstacles.svg` (executed paths per segment) and `fig5_<scene>.svg`.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | executions | `n_executions` | 100 per scene and mode choice ([`QUICK_EXECUTIONS`] with `--quick`) |
//! | configurations | `n_configurations` | 30 per varied scenario (none with `--quick` unless `--configurations`) |
//! | executed | `sweep_executed` | grid via-points with every step solved and success number ≥ threshold |
//! | clear | `sweep_executed_clear` | of those, the ones the ground-truth check passes |

mod figures;

use crate::scenarios::{VARIED_CONFIGURATIONS, VariedScenario, varied_scene};
use crate::{ExperimentOptions, ExperimentSummary, Outputs, Result};
use serde_json::{Value, json};
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::sync::{Arc, Mutex, OnceLock};
use tcpromp::adapt::execute::tool_poses;
use tcpromp::adapt::{
    AdaptOptions, AdaptScene, Demonstrations, Executor, ModeChoice, NoObserver, Plan, plan,
};
use tcpromp::demo::{DEFAULT_N_STEPS, Mode};
use tcpromp::scene::Scene;

/// The shipped scenes, with the paper section they stand for.
pub const SCENES: [(&str, &str, &str); 6] = [
    (
        "single_obstacle",
        "§4.1, Figure 3",
        include_str!("../../../../scenes/single_obstacle.toml"),
    ),
    (
        "three_obstacles",
        "§4.2, Figure 4",
        include_str!("../../../../scenes/three_obstacles.toml"),
    ),
    (
        "infinitely_high",
        "Figure 5c",
        include_str!("../../../../scenes/infinitely_high.toml"),
    ),
    (
        "infinitely_high_pair",
        "Figure 5c (pair)",
        include_str!("../../../../scenes/infinitely_high_pair.toml"),
    ),
    (
        "varying_between",
        "Figure 5a",
        include_str!("../../../../scenes/varying_between.toml"),
    ),
    (
        "varying_above",
        "Figure 5b",
        include_str!("../../../../scenes/varying_above.toml"),
    ),
];

/// The scenes of `--quick` (§4.1 and §4.2; their nominal plans are shared with Table 4's
/// Algorithm-2 column in `experiment paper --quick`).
pub const QUICK_SCENES: [&str; 2] = ["single_obstacle", "three_obstacles"];
/// Executions per scene and mode choice of the full run (the paper's 100).
pub const EXECUTIONS: usize = 100;
/// Executions per scene and mode choice of `--quick`.
pub const QUICK_EXECUTIONS: usize = 10;
/// Grid values per axis of `--quick` plans (the default is [`AdaptOptions::default`]'s 4).
pub const QUICK_GRID_PER_AXIS: usize = 3;
/// Seed of the synthetic demonstrations of every plan of the experiments ([`plan_cached`]).
pub const DEMO_SEED: u64 = 7;
/// Executions whose tool paths a figure draws at most.
pub const FIGURE_PATHS: usize = 100;

/// The offline options of the experiments: the library's defaults, with a smaller grid
/// ([`QUICK_GRID_PER_AXIS`]) for `--quick`.
pub fn adapt_options(quick: bool) -> AdaptOptions {
    let mut o = AdaptOptions::default();
    if quick {
        o.grid_per_axis = QUICK_GRID_PER_AXIS;
    }
    o
}

/// A plan, or the reason the offline stage found no safe movement.
pub type PlanOutcome = std::result::Result<Arc<Plan>, String>;

/// A cached outcome and the wall-clock time (s) its offline stage took when it was made.
type PlanCache = Mutex<HashMap<String, (PlanOutcome, f64)>>;

fn cache() -> &'static PlanCache {
    static CACHE: OnceLock<PlanCache> = OnceLock::new();
    CACHE.get_or_init(|| Mutex::new(HashMap::new()))
}

/// The offline plan of `scene` with `opts`, made once per process for the same scene and grid:
/// `experiment paper` plans the nominal scenes for Table 4's Algorithm-2 column and for this
/// experiment, and the second use takes the first's plan (its `offline_s` is the first run's).
/// "No safe movement" is `Ok(Err(reason))`; the flag says whether the plan came from the cache.
///
/// # Errors
/// Bad data in the scene (not "no safe movement").
pub fn plan_cached(scene: &AdaptScene, opts: &AdaptOptions) -> Result<(PlanOutcome, bool)> {
    plan_cached_timed(scene, opts).map(|(p, cached, _)| (p, cached))
}

/// As [`plan_cached`], with the wall-clock time (s) of the offline stage (the synthetic
/// demonstrations and [`plan()`]) when the outcome was made, also for a reused outcome and for
/// "no safe movement" (Table 5's `offline_time_s`).
///
/// # Errors
/// As [`plan_cached`].
pub fn plan_cached_timed(
    scene: &AdaptScene,
    opts: &AdaptOptions,
) -> Result<(PlanOutcome, bool, f64)> {
    let key = format!(
        "{}|grid {}|basis {}|resamples {}",
        scene.fingerprint, opts.grid_per_axis, opts.n_basis, opts.max_resamples
    );
    if let Some((p, t)) = cache().lock().ok().and_then(|c| c.get(&key).cloned()) {
        return Ok((p, true, t));
    }
    let clock = std::time::Instant::now();
    let demos = Demonstrations::synthetic(DEMO_SEED, DEFAULT_N_STEPS)?;
    let outcome = match plan(scene, &demos, opts, &NoObserver) {
        Ok(p) => Ok(Arc::new(p)),
        Err(tcpromp::Error::NoSolution(reason)) => Err(reason),
        Err(e) => return Err(e.into()),
    };
    let took = clock.elapsed().as_secs_f64();
    if let Ok(mut c) = cache().lock() {
        c.insert(key, (outcome.clone(), took));
    }
    Ok((outcome, false, took))
}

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
        "modes": s.modes.iter().map(|m| {
            let executed: Vec<_> = m.sweep.iter()
                .filter(|p| m.excluded.is_none() && p.executable && p.success_number >= m.threshold)
                .collect();
            json!({
                "mode": m.mode, "excluded": m.excluded, "feature_steps": m.feature_steps.len(),
                "threshold": m.excluded.is_none().then_some(m.threshold), "separable": m.separable,
                "grid_false_accepts": m.grid_false_accepts, "training": m.training,
                "sweep_clear": m.sweep.iter().filter(|p| p.clear).count(), "sweep": m.sweep.len(),
                "sweep_executed": executed.len(),
                "sweep_executed_clear": executed.iter().filter(|p| p.clear).count(),
                "sweep_points": m.sweep.iter().map(|p| json!({
                    "via": p.via, "success_number": p.success_number,
                    "executable": p.executable, "clear": p.clear,
                })).collect::<Vec<_>>(),
                "offline_s": m.offline_s, "grid_scale": m.grid_scale,
            })
        }).collect::<Vec<_>>(),
    })).collect::<Vec<_>>())
}

/// One successful execution's tool path, for the figures: per segment its accepted mode, its
/// via-point and its tool positions (m).
#[derive(Debug, Clone)]
pub struct ToolPath {
    /// Per segment: (mode, via-point, tool positions).
    pub segments: Vec<(Mode, [f64; 3], Vec<[f64; 3]>)>,
}

/// `n` executions of `p` on `s` with seeds `seed..seed + n` and the mode choice `choice`: the
/// run's record, and the tool paths of up to [`FIGURE_PATHS`] successful executions.
///
/// # Errors
/// Errors of the executions (bad data, not "no safe movement", which is a counted failure).
pub fn execute_many(
    s: &AdaptScene,
    p: &Plan,
    n: usize,
    seed: u64,
    choice: ModeChoice,
) -> Result<(Value, Vec<ToolPath>)> {
    let mut ex = Executor::new(s, p)?;
    ex.mode_choice = choice;
    let lengths: Vec<usize> = ex.segment_times().iter().map(Vec::len).collect();
    let mut modes: Vec<BTreeMap<String, usize>> = vec![BTreeMap::new(); p.segments.len()];
    let mut accepted = vec![0usize; p.segments.len()];
    let (mut successes, mut attempts, mut accepts, mut false_accepts) = (0, 0, 0, 0);
    let (mut online, mut check) = (Vec::new(), Vec::new());
    let (mut failures, mut paths) = (Vec::new(), Vec::new());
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
                accepted[k] += 1;
            }
        }
        if e.success {
            successes += 1;
            if let (Some(traj), true) = (&e.trajectory, paths.len() < FIGURE_PATHS) {
                let tool: Vec<[f64; 3]> = tool_poses(&s.chain, traj)?
                    .iter()
                    .map(|t| [t.translation.x, t.translation.y, t.translation.z])
                    .collect();
                let mut segments = Vec::new();
                let mut from = 0;
                for (k, seg) in e.segments.iter().enumerate() {
                    let len = lengths[k].saturating_sub(usize::from(k > 0));
                    let to = (from + len).min(tool.len());
                    // Each piece starts at the previous one's last point, so the drawn pieces join.
                    let piece = tool[from.saturating_sub(1)..to].to_vec();
                    if let (Some(m), Some(v)) = (seg.mode, seg.via_point) {
                        segments.push((m, v, piece));
                    }
                    from = to;
                }
                paths.push(ToolPath { segments });
            }
        } else {
            failures.push(json!({"seed": seed + i as u64, "reason": e.reason}));
        }
    }
    let (online_total, check_total) = (online.iter().sum::<f64>(), check.iter().sum::<f64>());
    let choice_name = match choice {
        ModeChoice::Uniform => "uniform",
        ModeChoice::Efficient => "efficient",
    };
    Ok((
        json!({
            "mode_choice": choice_name,
            "success": successes, "n": n, "success_rate": successes as f64 / n.max(1) as f64,
            "online_s_total": online_total, "check_s_total": check_total,
            "online_s_median": median(online), "check_s_median": median(check),
            "total_s": p.offline_s + online_total + check_total,
            "attempts": attempts, "threshold_accepts": accepts,
            "threshold_false_accepts": false_accepts,
            "modes_per_segment": modes, "accepted_per_segment": accepted, "failures": failures,
        }),
        paths,
    ))
}

/// A scene's record and its (uniform-run) tool paths.
struct SceneRun {
    record: Value,
    adapt_scene: Option<AdaptScene>,
    plan: Option<Arc<Plan>>,
    paths: Vec<ToolPath>,
}

fn run_scene(scene: &Scene, n: usize, seed: u64, opts: &AdaptOptions) -> Result<SceneRun> {
    let s = AdaptScene::from_scene(scene)?;
    let (outcome, cached) = plan_cached(&s, opts)?;
    let p = match outcome {
        Ok(p) => p,
        Err(reason) => {
            return Ok(SceneRun {
                record: json!({"success": 0, "n": n, "no_plan": reason}),
                adapt_scene: Some(s),
                plan: None,
                paths: Vec::new(),
            });
        }
    };
    let (uniform, paths) = execute_many(&s, &p, n, seed, ModeChoice::Uniform)?;
    let (efficient, _) = execute_many(&s, &p, n, seed, ModeChoice::Efficient)?;
    let mut record = json!({
        "n": n, "offline_s": p.offline_s, "plan_reused": cached, "plan": plan_summary(&p),
        "uniform": uniform, "efficient": efficient,
    });
    // The top level keeps the library default's verdict, as before.
    for k in [
        "success",
        "success_rate",
        "online_s_median",
        "check_s_median",
        "threshold_accepts",
        "threshold_false_accepts",
    ] {
        record[k] = record["efficient"][k].clone();
    }
    Ok(SceneRun {
        record,
        adapt_scene: Some(s),
        plan: Some(p),
        paths,
    })
}

/// Runs the experiment (see the module documentation).
///
/// # Errors
/// Errors of the scene files, the plan and the executions (bad data, not "no safe movement",
/// which is a counted failure).
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    let n_exec = if opts.quick {
        QUICK_EXECUTIONS
    } else {
        EXECUTIONS
    };
    let n_conf = opts
        .configurations
        .unwrap_or(if opts.quick { 0 } else { VARIED_CONFIGURATIONS });
    let adapt_opts = adapt_options(opts.quick);
    let mut out = Outputs::new(&opts.out_dir);
    let mut text = String::new();
    let mut scenes = serde_json::Map::new();
    let _ = writeln!(
        text,
        "scene                 paper             uniform  default  offline_s  online_ms(median)  false_accepts/accepts"
    );
    for (name, paper, toml) in SCENES {
        if opts.quick && !QUICK_SCENES.contains(&name) {
            continue;
        }
        let scene = Scene::from_toml_str(toml, name, std::path::Path::new("."))?;
        let run = run_scene(&scene, n_exec, opts.seed, &adapt_opts)?;
        let r = &run.record;
        let _ = writeln!(
            text,
            "{name:<21} {paper:<17} {:>3}/{:<3}  {:>3}/{:<3} {:>9.2}  {:>17.3}  {}/{}{}",
            r["uniform"]["success"].as_u64().unwrap_or(0),
            n_exec,
            r["success"],
            r["n"],
            r["offline_s"].as_f64().unwrap_or(f64::NAN),
            r["online_s_median"].as_f64().unwrap_or(f64::NAN) * 1e3,
            r["threshold_false_accepts"],
            r["threshold_accepts"],
            r["no_plan"]
                .as_str()
                .map(|s| format!("  no plan: {s}"))
                .unwrap_or_default()
        );
        if let (Some(s), Some(p)) = (&run.adapt_scene, &run.plan) {
            for (file, fig) in figures::scene_figures(name, paper, s, p, &run.paths) {
                out.write(&file, fig.to_svg())?;
            }
        }
        let mut record = run.record;
        record["paper"] = json!(paper);
        scenes.insert(name.into(), record);
    }
    let mut varied = serde_json::Map::new();
    for sc in VariedScenario::ALL {
        if n_conf == 0 {
            break;
        }
        let mut ok = 0;
        let mut failures = Vec::new();
        for c in 0..n_conf {
            let scene = varied_scene(sc, c, opts.seed)?;
            let s = AdaptScene::from_scene(&scene)?;
            let r = match plan_cached(&s, &adapt_opts)?.0 {
                Ok(p) => execute_many(&s, &p, 1, opts.seed, ModeChoice::Efficient)?.0,
                Err(reason) => json!({"success": 0, "no_plan": reason}),
            };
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
    let doc = json!({"n_executions": n_exec, "n_configurations": n_conf, "seed": opts.seed,
        "grid_per_axis": adapt_opts.grid_per_axis, "quick": opts.quick,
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
