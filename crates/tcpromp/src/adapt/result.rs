//! The result record of one `adapt` run (the CLI's `result.json`, the Python binding's result
//! dict): the plan's segments and modes beside the first execution, and the summary over all
//! executions. One function, so that every front end writes the same record.
//!
//! | key | meaning |
//! |---|---|
//! | `success`, `reason` | the first execution's verdict (ground-truth check included) |
//! | `segments[i]` | the plan's segment i and how the first execution went through it |
//! | `timing` | offline (0 when the plan was reused), online and check times of the first execution, s (`check_s` every check of it, `final_check_s` the dense check of the joined trajectory alone) |
//! | `executions` | count, successes, medians and failures over all executions (seeds S, S+1, …) |

use super::{Execution, Plan};
use serde_json::{Value, json};

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// The result record of a run on `scene` (its file name or name) whose executions used the seeds
/// `seed`, `seed + 1`, …; `first` is `all[0]`.
pub fn result_json(
    scene: &str,
    seed: u64,
    plan: &Plan,
    plan_reused: bool,
    first: &Execution,
    all: &[Execution],
) -> Value {
    let segments: Vec<Value> = plan
        .segments
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let e = first.segments.get(i);
            let modes: Vec<Value> = s
                .modes
                .iter()
                .map(|m| {
                    json!({"mode": m.mode, "excluded": m.excluded, "feature_steps": m.feature_steps.len(),
                        "threshold": m.excluded.is_none().then_some(m.threshold),
                        "separable": m.separable, "grid_false_accepts": m.grid_false_accepts,
                        "training": m.training, "sweep_clear": m.sweep.iter().filter(|p| p.clear).count(),
                        "sweep": m.sweep.len(), "estimated_all_feasible": m.optimization.estimated_all_feasible, "sampling_verified": m.optimization.sampling_verified,
                        "range_kept": m.optimization.range_kept, "offline_s": m.offline_s})
                })
                .collect();
            let excluded: Vec<Value> = s
                .modes
                .iter()
                .filter_map(|m| m.excluded.as_ref().map(|r| json!({"mode": m.mode, "reason": r})))
                .collect();
            json!({
                "index": i, "start": s.start, "end": s.end, "end_kind": s.end_kind,
                "mode": e.and_then(|e| e.mode),
                "via_point": e.and_then(|e| e.via_point),
                "feature_steps": e.map(|e| e.feature_steps),
                "threshold": e.and_then(|e| e.threshold),
                "success_number": e.and_then(|e| e.success_number),
                "resamples": e.map(|e| e.resamples),
                "below_threshold": e.map(|e| e.below_threshold),
                "ik_failures": e.map(|e| e.ik_failures),
                "threshold_accepts": e.map(|e| e.threshold_accepts),
                "threshold_false_accepts": e.map(|e| e.threshold_false_accepts),
                "excluded_modes": excluded,
                "modes": modes,
                "offline_s": s.offline_s,
            })
        })
        .collect();
    let successes = all.iter().filter(|e| e.success).count();
    let accepts: usize = all.iter().map(|e| e.threshold_accepts).sum();
    let false_accepts: usize = all.iter().map(|e| e.threshold_false_accepts).sum();
    json!({
        "success": first.success,
        "reason": first.reason,
        "scene": scene,
        "seed": seed,
        "plan_reused": plan_reused,
        "segments": segments,
        "min_clearance_m": first.min_clearance_m,
        "timing": {
            "offline_s": if plan_reused { 0.0 } else { plan.offline_s },
            "plan_offline_s": plan.offline_s,
            "online_s": first.online_s,
            "check_s": first.check_s,
            "final_check_s": first.final_check_s,
        },
        "threshold_accepts": first.threshold_accepts,
        "threshold_false_accepts": first.threshold_false_accepts,
        "executions": {
            "n": all.len(),
            "successes": successes,
            "success_rate": successes as f64 / all.len().max(1) as f64,
            "online_s_median": median(all.iter().map(|e| e.online_s).collect()),
            "check_s_median": median(all.iter().map(|e| e.check_s).collect()),
            "final_check_s_median": median(all.iter().filter(|e| e.trajectory.is_some()).map(|e| e.final_check_s).collect()),
            "threshold_accepts": accepts,
            "threshold_false_accepts": false_accepts,
            "threshold_false_accept_rate": if accepts > 0 { Some(false_accepts as f64 / accepts as f64) } else { None },
            "failures": all.iter().enumerate().filter(|(_, e)| !e.success)
                .map(|(i, e)| json!({"seed": seed + i as u64, "reason": e.reason})).collect::<Vec<_>>(),
        },
    })
}

/// The result record of a run whose offline stage found no safe movement (`reason`).
pub fn no_solution_json(scene: &str, reason: &str) -> Value {
    json!({"success": false, "reason": reason, "scene": scene,
        "segments": [], "min_clearance_m": null,
        "timing": {"offline_s": null, "online_s": null, "check_s": null},
        "threshold_false_accepts": 0})
}
