//! The online stage of Algorithm 2 (paper §3.1 "task execution", Algorithm 2's repeat loop,
//! method.md §7), with the ground-truth check of every executed trajectory.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | k ~ modes | `active[rng]` | a non-excluded mode, uniformly |
//! | p_via ~ N(μ_xyz, σ_xyz) | `via` | the sampled feature via-point |
//! | success number | [`ExecutionSegment::success_number`] | feature steps whose bounded IK converged |
//! | threshold | [`ExecutionSegment::threshold`] | accept when success number ≥ threshold |
//!
//! Per segment and attempt: generalise the mode's template through the sampled via-point,
//! fine-tune, solve IK at every inner step within the plan's band from its initial value carried
//! by the previous step's null-space offset ([`CONTINUITY_DECAY`]; a step whose bounded IK fails
//! falls back to the hardware limits, warm-started from the previous step, and does not count;
//! each solve has [`ONLINE_IK_ITERATIONS`] iterations, a banded one ends early on a plateau held
//! by its band, [`ONLINE_HELD_STOP`]);
//! the first and last steps are the shared boundary configurations; the IK of an attempt stops
//! as soon as its success number can no longer reach the threshold. The mode of an attempt is
//! chosen by [`ModeChoice`] (default: keep the previous segment's mode, cheapest first). An
//! attempt whose success number reaches the threshold goes through the ground-truth check; a
//! rejection there counts as a resample and as a false accept of the threshold. A mode whose
//! threshold did not separate the sweep applies threshold 0 once more than half of the resample
//! budget is spent (`applied_threshold`: the check alone decides). The joined
//! trajectory is checked densely end to end before it is returned as a success.

use super::fine_tune::tool_trajectory;
use super::ik::{SegmentScene, ik_targets};
use super::plan::{AdaptScene, Plan};
use crate::check::{CheckScene, CheckSettings, check_trajectory};
use crate::demo::Mode;
use crate::geometry::Cylinder;
use crate::robot::{Chain, IkOptions, IkSolver};
use crate::trajectory::JointTrajectory;
use crate::{Error, Result};
use nalgebra::{DMatrix, Isometry3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use std::time::Instant;

mod bounded;
mod records;

pub use bounded::{CONTINUITY_DECAY, ONLINE_HELD_STOP, ONLINE_IK_ITERATIONS};
pub(crate) use bounded::{ModeRuntime, Online, bounded_ik};
pub use records::{Exclusion, Execution, ExecutionSegment, MODE_BLOCK_ATTEMPTS, ModeChoice};

struct SegmentRuntime {
    start: Vector3<f64>,
    end: Vector3<f64>,
    orientations: (UnitQuaternion<f64>, UnitQuaternion<f64>),
    q_start: Vec<f64>,
    q_end: Vec<f64>,
    active: Vec<ModeRuntime>,
    excluded: Vec<Exclusion>,
    times_s: Vec<f64>,
}

/// Online execution of a plan on its scene. Build once, execute many times.
pub struct Executor<'a> {
    scene: &'a AdaptScene,
    footprints: Vec<Cylinder>,
    segments: Vec<SegmentRuntime>,
    /// Resamples per segment before an execution gives up (from the plan).
    pub max_resamples: usize,
    /// How attempts pick their mode (default [`ModeChoice::Efficient`]).
    pub mode_choice: ModeChoice,
    /// Per mode (above, left, right): in how many segments it is usable.
    usable_in: [usize; 3],
}

/// The threshold an attempt applies: the mode's own, except for a mode whose threshold did not
/// separate the sweep's successes from its failures once more than half of the resample budget
/// is spent without an accepted attempt: then 0, and the ground-truth check alone decides. A
/// threshold that the sweep could not separate is a poor predictor on a marginal mode (seed 7,
/// hazardous configuration 3, segment 1: one of 64 swept via-points passed the check, at
/// success number 6; every online attempt that reached 6 failed the check, while attempts
/// below it could pass), and after half the budget the cost of checking every attempt is
/// smaller than that of failing the execution. Attempts in the first half, and every attempt
/// of a separable mode, are as before.
fn applied_threshold(
    threshold: usize,
    separable: bool,
    attempt: usize,
    max_resamples: usize,
) -> usize {
    if !separable && attempt > max_resamples / 2 {
        0
    } else {
        threshold
    }
}

fn mode_index(m: Mode) -> usize {
    match m {
        Mode::Above => 0,
        Mode::Left => 1,
        Mode::Right => 2,
    }
}

fn quat(q: [f64; 4]) -> Result<UnitQuaternion<f64>> {
    crate::io::unit_quaternion_wxyz(q, 1e-6)
        .map_err(|n| Error::invalid("plan orientation", format!("quaternion norm {n}, not 1")))
}

impl<'a> Executor<'a> {
    /// The executor of `plan` on `scene`.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the plan was made for another scene or is inconsistent.
    pub fn new(scene: &'a AdaptScene, plan: &Plan) -> Result<Self> {
        plan.validate("given to Executor")?;
        plan.check_scene(scene, "given to Executor")?;
        let n_dofs = scene.chain.n_dofs();
        let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
        let segments = plan
            .segments
            .iter()
            .map(|s| {
                let mut active = Vec::new();
                let mut excluded = Vec::new();
                let mut times_s = Vec::new();
                for m in &s.modes {
                    match &m.excluded {
                        Some(reason) => excluded.push(Exclusion {
                            mode: m.mode,
                            reason: reason.clone(),
                        }),
                        None => {
                            times_s.clone_from(&m.times_s);
                            active.push(ModeRuntime::new(m, n_dofs)?);
                        }
                    }
                }
                Ok(SegmentRuntime {
                    start: v(s.start),
                    end: v(s.end),
                    orientations: (
                        quat(s.start_orientation_wxyz)?,
                        quat(s.end_orientation_wxyz)?,
                    ),
                    q_start: s.start_q.clone(),
                    q_end: s.end_q.clone(),
                    active,
                    excluded,
                    times_s,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut usable_in = [0; 3];
        for seg in &segments {
            for m in &seg.active {
                usable_in[mode_index(m.mode)] += 1;
            }
        }
        Ok(Executor {
            scene,
            footprints: scene.footprints(),
            segments,
            max_resamples: plan.max_resamples,
            mode_choice: ModeChoice::default(),
            usable_in,
        })
    }

    /// Modes usable in each segment.
    pub fn active_modes(&self) -> Vec<Vec<Mode>> {
        self.segments
            .iter()
            .map(|s| s.active.iter().map(|m| m.mode).collect())
            .collect()
    }

    /// One execution with the random stream of `seed` (ChaCha8; one stream per segment).
    ///
    /// # Errors
    /// Errors of the generaliser, IK and check for inconsistent data; "no safe movement" is an
    /// unsuccessful [`Execution`] with its reason, not an error.
    pub fn execute(&self, seed: u64) -> Result<Execution> {
        let clock = Instant::now();
        let mut check_s = 0.0;
        let chain: &Chain = &self.scene.chain;
        let ik_opts = IkOptions {
            max_iterations: ONLINE_IK_ITERATIONS,
            ..IkOptions::default()
        };
        let mut solver = IkSolver::new(chain, ik_opts)?;
        let hardware = chain.limits().to_vec();
        let mut reports = Vec::with_capacity(self.segments.len());
        let mut pieces: Vec<(Vec<f64>, DMatrix<f64>)> = Vec::new();
        let mut reason = None;
        for (i, seg) in self.segments.iter().enumerate() {
            let mut rep = ExecutionSegment {
                mode: None,
                via_point: None,
                feature_steps: 0,
                threshold: None,
                success_number: None,
                resamples: 0,
                below_threshold: 0,
                ik_failures: 0,
                threshold_accepts: 0,
                threshold_false_accepts: 0,
                excluded_modes: seg.excluded.clone(),
            };
            if seg.active.is_empty() {
                let why: Vec<&str> = seg.excluded.iter().map(|e| e.reason.as_str()).collect();
                reason = Some(format!(
                    "segment {i}: every mode is excluded ({})",
                    why.join("; ")
                ));
                reports.push(rep);
                break;
            }
            let mut rng = ChaCha8Rng::seed_from_u64(
                seed ^ ((i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15)),
            );
            let seg_scene = SegmentScene {
                chain,
                geometry: &self.scene.geometry,
                obstacles: &self.scene.obstacles,
                walls: &self.scene.walls,
                start: seg.start,
                end: seg.end,
            };
            let previous = reports.last().and_then(|r: &ExecutionSegment| r.mode);
            let order = self.mode_order(seg, previous);
            let mut accepted = None;
            for attempt in 0..=self.max_resamples {
                let m = match self.mode_choice {
                    ModeChoice::Uniform => &seg.active[rng.random_range(0..seg.active.len())],
                    ModeChoice::Efficient => {
                        &seg.active[order[(attempt / MODE_BLOCK_ATTEMPTS) % order.len()]]
                    }
                };
                let noise = Vector3::from_fn(|_, _| rng.sample::<f64, _>(StandardNormal));
                let via = m.mean + m.std.component_mul(&noise);
                let Some(template) = &m.template else {
                    continue;
                };
                let tool = tool_trajectory(
                    m.mode,
                    &self.footprints,
                    template,
                    &seg.start,
                    &seg.end,
                    seg.orientations,
                    m.via_step,
                    &via,
                )?;
                let targets = ik_targets(&tool, &seg.orientations.0)?;
                let threshold =
                    applied_threshold(m.threshold, m.separable, attempt, self.max_resamples);
                let solved = bounded_ik(
                    &mut solver,
                    &hardware,
                    &targets,
                    m,
                    &seg.q_start,
                    &seg.q_end,
                    Some(Online {
                        give_up_below: threshold,
                        held_stop: ONLINE_HELD_STOP,
                    }),
                )?;
                let sn = solved.success_number;
                if solved.gave_up {
                    rep.below_threshold += 1;
                    continue;
                }
                let Some(q) = solved.q else {
                    rep.ik_failures += 1;
                    continue;
                };
                if sn < threshold {
                    rep.below_threshold += 1;
                    continue;
                }
                rep.threshold_accepts += 1;
                let t0 = Instant::now();
                let check = seg_scene.check(&tool.times_s, &q)?;
                check_s += t0.elapsed().as_secs_f64();
                if !check.clear {
                    rep.threshold_false_accepts += 1;
                    continue;
                }
                rep.mode = Some(m.mode);
                rep.via_point = Some([via.x, via.y, via.z]);
                rep.feature_steps = m.n_feature;
                rep.threshold = Some(threshold);
                rep.success_number = Some(sn);
                rep.resamples = attempt;
                accepted = Some((tool.times_s, q));
                break;
            }
            match accepted {
                Some(piece) => pieces.push(piece),
                None => {
                    rep.resamples = self.max_resamples + 1;
                    reason = Some(format!(
                        "segment {i}: the resample budget ({} attempts) is spent: {} below the threshold, {} without a joint solution, {} rejected by the ground-truth check",
                        self.max_resamples + 1,
                        rep.below_threshold,
                        rep.ik_failures,
                        rep.threshold_false_accepts
                    ));
                }
            }
            let failed = reason.is_some();
            reports.push(rep);
            if failed {
                break;
            }
        }
        let threshold_accepts = reports.iter().map(|r| r.threshold_accepts).sum();
        let threshold_false_accepts = reports.iter().map(|r| r.threshold_false_accepts).sum();
        let mut out = Execution {
            success: false,
            reason,
            segments: reports,
            trajectory: None,
            check: None,
            min_clearance_m: None,
            online_s: 0.0,
            check_s,
            final_check_s: 0.0,
            threshold_accepts,
            threshold_false_accepts,
        };
        if out.reason.is_some() {
            out.online_s = clock.elapsed().as_secs_f64() - check_s;
            return Ok(out);
        }
        let joined = join(&pieces)?;
        out.online_s = clock.elapsed().as_secs_f64() - check_s;
        let t0 = Instant::now();
        let check = check_trajectory(
            &CheckScene {
                chain,
                geometry: &self.scene.geometry,
                obstacles: &self.scene.obstacles,
                walls: &self.scene.walls,
                start: self.scene.start.position,
                end: self.scene.end.position,
            },
            &joined,
            &CheckSettings::default(),
        )?;
        out.final_check_s = t0.elapsed().as_secs_f64();
        out.check_s += out.final_check_s;
        out.min_clearance_m = Some(
            check
                .obstacle_clearances
                .iter()
                .map(|p| p.min_clearance_m)
                .fold(f64::INFINITY, f64::min),
        );
        out.success = check.clear;
        if !check.clear {
            out.reason = Some(format!(
                "the joined trajectory fails the ground-truth check: {}",
                check.violations.join("; ")
            ));
        }
        out.check = Some(check);
        out.trajectory = Some(joined);
        Ok(out)
    }

    /// The order in which [`ModeChoice::Efficient`] tries the usable modes of `seg` (indices
    /// into its active modes), after a previous segment that executed `previous`.
    fn mode_order(&self, seg: &SegmentRuntime, previous: Option<Mode>) -> Vec<usize> {
        let modes: Vec<(Mode, f64)> = seg.active.iter().map(|m| (m.mode, m.cost)).collect();
        efficient_order(&modes, &self.usable_in, previous)
    }

    /// Step times of each segment's template (s).
    pub fn segment_times(&self) -> Vec<Vec<f64>> {
        self.segments.iter().map(|s| s.times_s.clone()).collect()
    }
}

/// The [`ModeChoice::Efficient`] order of a segment's usable `modes` (mode, expected 1/η), as
/// indices into `modes`: the `previous` segment's mode first, then modes usable in more segments
/// (`usable_in`, indexed above / left / right), then lower expected cost, then plan order.
fn efficient_order(
    modes: &[(Mode, f64)],
    usable_in: &[usize; 3],
    previous: Option<Mode>,
) -> Vec<usize> {
    let mut order: Vec<usize> = (0..modes.len()).collect();
    order.sort_by(|&a, &b| {
        let ((ma, ca), (mb, cb)) = (modes[a], modes[b]);
        let sticky = |m: Mode| previous != Some(m);
        sticky(ma)
            .cmp(&sticky(mb))
            .then(usable_in[mode_index(mb)].cmp(&usable_in[mode_index(ma)]))
            .then(ca.total_cmp(&cb))
            .then(a.cmp(&b))
    });
    order
}

/// Joins segment trajectories: each later segment's first row is the previous one's last row
/// (the shared boundary configuration), so it is dropped; times continue from the previous end.
fn join(pieces: &[(Vec<f64>, DMatrix<f64>)]) -> Result<JointTrajectory> {
    let n_dofs = pieces[0].1.ncols();
    let mut times = Vec::new();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut offset = 0.0;
    for (k, (t, q)) in pieces.iter().enumerate() {
        let skip = usize::from(k > 0);
        let t0 = t[0];
        for (r, tr) in t.iter().enumerate().skip(skip) {
            times.push(offset + tr - t0);
            rows.push(q.row(r).iter().copied().collect());
        }
        offset = *times.last().unwrap_or(&0.0);
    }
    let q = DMatrix::from_fn(rows.len(), n_dofs, |r, c| rows[r][c]);
    JointTrajectory::new(times, q)
}

/// The tool pose of every row of a joint trajectory.
///
/// # Errors
/// Those of forward kinematics (wrong length, NaN).
pub fn tool_poses(chain: &Chain, trajectory: &JointTrajectory) -> Result<Vec<Isometry3<f64>>> {
    (0..trajectory.n_steps())
        .map(|i| Ok(*chain.fk(&trajectory.step(i))?.tool()))
        .collect()
}

#[cfg(test)]
mod tests;
