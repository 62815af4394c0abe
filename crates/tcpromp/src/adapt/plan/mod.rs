//! The offline stage of Algorithm 2 and its plan file (paper §3.1–3.2, method.md §7).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | N | [`ModePlan::training`] | safe tool trajectories that survive IK and the tool filter |
//! | (μ_w⁰, Σ_w⁰) → (μ_w*, Σ_w*) | `optimize_promp` | Algorithm 1 and the refit |
//! | (μ*_t ± 2σ*_t) ∩ limits | [`ModePlan::bounds`] | IK band per step, T × n_dofs × [lo, hi] |
//! | q_t⁰ | [`ModePlan::initial_q`] | Ψ_tᵀ μ_w*, T × n_dofs |
//! | threshold | [`ModePlan::threshold`] | from the sweep of the grid ([`ModePlan::sweep`]) |
//!
//! The threshold: every grid via-point is executed as online (generalise, fine-tune, bounded IK)
//! and checked by the ground-truth check. The threshold is the smallest success number above
//! which no swept trajectory failed ([`ModePlan::separable`]); when no threshold separates them,
//! the one that accepts the most successes minus failures (the online ground-truth check then
//! rejects the rest, and the result counts them). A mode is excluded, with its reason, when it
//! cannot pass the obstacle (above an obstacle too high for the walls), when fewer than two
//! training trajectories survive, or when no swept via-point passes the check — the last two
//! after one retry with the grid's ranges ×[`WIDER_GRID_SCALE`] (the remedy the paper's discussion suggests).
//!
//! Boundary configurations are first the clear IK solutions nearest to the tracked warm start
//! (one IK branch along the task). When some segment then has every mode excluded, the
//! boundaries are made again preferring [`BOUNDARY_CLEARANCE_M`] of obstacle clearance (a
//! configuration that clears an obstacle by a millimetre leaves every trajectory into it
//! colliding), and that plan is kept when fewer segments are left without a mode; the observer
//! then sees [`AdaptEvent::RetryWiderBoundaries`] and every mode again (a (segment, mode) whose
//! two boundary configurations did not change keeps its first plan: same inputs, same plan).
//!
//! | file | what |
//! |---|---|
//! | `setup` | options, demonstrations, the scene, the observer |
//! | `file` | the plan records and the plan file (versioned JSON, validation) |
//! | [`boundary`] | segment boundary configurations (IK, collision-free search, clearance ascent); also the Table 4 builder's |
//! | `prepare` | one (segment, mode): training set, ProMP, Algorithm 1, bands, sweep, threshold |

pub mod boundary;
mod file;
mod prepare;
mod setup;

pub use file::{
    ModePlan, OptimizationSummary, PLAN_FORMAT, PLAN_VERSION, Plan, SegmentPlan, SweepPoint,
    TrainingCounts,
};
pub use prepare::{SAMPLING_STD_FLOOR, WIDER_GRID_SCALE, sampling_gaussian};
pub use setup::{AdaptEvent, AdaptObserver, AdaptOptions, AdaptScene, Demonstrations, NoObserver};

use super::segments::segments;
use crate::demo::Mode;
use crate::{Error, Result};
pub use boundary::BOUNDARY_CLEARANCE_M;
use boundary::{
    BoundaryPolicy, boundary_configuration, point_inside, tracked_warm_start, wxyz, xyz,
};
use prepare::{ModeJob, prepare_mode};
use rayon::prelude::*;
use std::time::Instant;

/// Runs the offline stage of Algorithm 2 on `scene` (see the module documentation): segments,
/// their shared boundary configurations, then every (segment, mode) in parallel.
///
/// # Errors
/// [`Error::NoSolution`] when the task has no safe movement before any mode is tried (the start
/// or end inside an obstacle or out of reach, no segment boundary); the errors of the
/// generaliser, IK, ProMP fit, Algorithm 1 and the check for bad inputs. Excluded modes are data
/// in the plan, not errors.
pub fn plan(
    scene: &AdaptScene,
    demos: &Demonstrations,
    opts: &AdaptOptions,
    observer: &dyn AdaptObserver,
) -> Result<Plan> {
    let clock = Instant::now();
    if opts.grid_per_axis < 2 {
        return Err(Error::invalid(
            "grid_per_axis",
            "needs at least 2 values per axis",
        ));
    }
    let (start, end) = (scene.start.position, scene.end.position);
    for (what, p) in [("start", &start), ("end", &end)] {
        if let Some(reason) = point_inside(scene, what, p) {
            return Err(Error::NoSolution(reason));
        }
    }
    let footprints = scene.footprints();
    let bounds = segments(&footprints, &start, &end, &scene.walls)?;
    observer.event(&AdaptEvent::Segments {
        n_segments: bounds.len(),
    });
    // Boundary orientations and configurations, in order (each warm-starts the next).
    let mut poses = vec![(start, scene.start.orientation, 0.0)];
    for b in &bounds {
        let o = scene
            .start
            .orientation
            .slerp(&scene.end.orientation, b.end_along);
        poses.push((b.end, o, b.end_along));
    }
    let boundary_configs = |policy: BoundaryPolicy| -> Result<Vec<Vec<f64>>> {
        let mut configs: Vec<Vec<f64>> = Vec::with_capacity(poses.len());
        for (k, (p, o, _)) in poses.iter().enumerate() {
            let what = match k {
                0 => "start".to_string(),
                k if k == poses.len() - 1 => "end".to_string(),
                k => format!("boundary {k}"),
            };
            if k > 0 && k < poses.len() - 1 {
                if let Some(reason) = point_inside(scene, &what, p) {
                    return Err(Error::NoSolution(reason));
                }
            }
            let initial = match configs.last() {
                None => scene.chain.home().to_vec(),
                Some(prev) => {
                    let (p0, o0, _) = &poses[k - 1];
                    tracked_warm_start(scene, (p0, o0), (p, o), prev)?
                }
            };
            let check_scene = crate::check::CheckScene {
                chain: &scene.chain,
                geometry: &scene.geometry,
                obstacles: &scene.obstacles,
                walls: &scene.walls,
                start,
                end,
            };
            match boundary_configuration(&check_scene, &what, p, o, &initial, policy)? {
                Ok(q) => configs.push(q),
                Err(reason) => return Err(Error::NoSolution(reason)),
            }
        }
        Ok(configs)
    };
    let jobs: Vec<(usize, Mode)> = (0..bounds.len())
        .flat_map(|s| Mode::ALL.into_iter().map(move |m| (s, m)))
        .collect();
    // `reuse`: the plans of the same jobs made with other boundary configurations; a job whose
    // own two boundary configurations are unchanged gets its earlier plan back (the same inputs
    // give the same plan).
    let prepare_all =
        |configs: &[Vec<f64>], reuse: Option<(&[Vec<f64>], &[ModePlan])>| -> Vec<ModePlan> {
            jobs.par_iter()
                .enumerate()
                .map(|(j, &(s, mode))| {
                    if let Some((old, plans)) = reuse {
                        if old[s] == configs[s] && old[s + 1] == configs[s + 1] {
                            observer.event(&AdaptEvent::ModeDone {
                                segment: s,
                                mode: &plans[j],
                            });
                            return plans[j].clone();
                        }
                    }
                    let b = &bounds[s];
                    let ctx = ModeJob {
                        scene,
                        footprints: &footprints,
                        obstacle: b.obstacle,
                        start: b.start,
                        end: b.end,
                        orientations: (poses[s].1, poses[s + 1].1),
                        q_start: &configs[s],
                        q_end: &configs[s + 1],
                        opts,
                    };
                    // A numerical failure of one mode (a fit without a Cholesky factor, an Algorithm 1
                    // error) excludes that mode with the error as its reason; it is not the task's end.
                    let attempt = |scale: f64| {
                        prepare_mode(&ctx, mode, demos.get(mode), scale).unwrap_or_else(|e| {
                            let why = match e {
                                Error::NoSolution(m) => m,
                                other => format!("the ProMP fit failed: {other}"),
                            };
                            ModePlan::excluded(mode, format!("{}: {why}", mode.name()))
                        })
                    };
                    let mut m = attempt(1.0);
                    // The paper's remedy when its grid holds no safe trajectory ("increasing the
                    // via-point number"): one retry with the grid's ranges doubled. Modes that cannot
                    // pass for geometric reasons (above out of reach) are not retried.
                    if m.excluded.is_some() && m.training.grid > 0 && WIDER_GRID_SCALE > 1.0 {
                        let wider = attempt(WIDER_GRID_SCALE);
                        if wider.excluded.is_none() {
                            m = wider;
                        } else if let Some(r) = &mut m.excluded {
                            r.push_str(&format!(
                                "; also with the grid's ranges ×{WIDER_GRID_SCALE}"
                            ));
                        }
                    }
                    observer.event(&AdaptEvent::ModeDone {
                        segment: s,
                        mode: &m,
                    });
                    m
                })
                .collect()
        };
    let all_excluded = |done: &[ModePlan]| {
        done.chunks(Mode::ALL.len())
            .filter(|c| c.iter().all(|m| m.excluded.is_some()))
            .count()
    };
    let mut configs = boundary_configs(BoundaryPolicy::Near)?;
    let mut done = prepare_all(&configs, None);
    // A segment with every mode excluded may owe it to a boundary configuration that clears an
    // obstacle by millimetres (every trajectory into it collides just before the boundary):
    // the boundaries are made again with the clearance preference, and that plan is kept when it
    // leaves fewer segments without a mode.
    let without_mode = all_excluded(&done);
    if without_mode > 0 {
        let wide = boundary_configs(BoundaryPolicy::Wide)?;
        if wide != configs {
            observer.event(&AdaptEvent::RetryWiderBoundaries {
                segments_without_mode: without_mode,
            });
            let again = prepare_all(&wide, Some((&configs, &done)));
            if all_excluded(&again) < without_mode {
                configs = wide;
                done = again;
            }
        }
    }
    let mut modes = done.into_iter();
    let segments = bounds
        .iter()
        .enumerate()
        .map(|(s, b)| {
            let modes: Vec<ModePlan> = modes.by_ref().take(Mode::ALL.len()).collect();
            SegmentPlan {
                index: s,
                obstacle: b.obstacle,
                start: xyz(&b.start),
                end: xyz(&b.end),
                start_orientation_wxyz: wxyz(&poses[s].1),
                end_orientation_wxyz: wxyz(&poses[s + 1].1),
                end_kind: b.end_kind,
                start_q: configs[s].clone(),
                end_q: configs[s + 1].clone(),
                offline_s: modes.iter().map(|m| m.offline_s).sum(),
                modes,
            }
        })
        .collect();
    let plan = Plan {
        format: PLAN_FORMAT.into(),
        version: PLAN_VERSION,
        scene: scene.fingerprint.clone(),
        robot: scene.chain.name().to_string(),
        n_dofs: scene.chain.n_dofs(),
        max_resamples: opts.max_resamples,
        segments,
        offline_s: clock.elapsed().as_secs_f64(),
    };
    plan.validate("made by plan()")?;
    Ok(plan)
}
