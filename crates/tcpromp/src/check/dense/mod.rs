//! The dense sampling of the ground-truth check ([`super::check_trajectory`]): every step
//! interval at `CheckSettings::sub_steps` samples, linear in joint space, the last row once.
//! This file holds what both paths share and the plain path (every pair at every sample, the
//! oracle); `bounded.rs` the broad phase, which visits the same samples and finds the same
//! minima at the same places while computing fewer distances. [`sample`] takes the broad phase
//! where its bound holds (revolute chains, walls on the tool point).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q(s) | `q` | q_i + s (q_{i+1} − q_i), s = j / n_sub, the samples of step interval i ([`sample_at`]) |
//! | d_p | `Sampled::obstacle_min`, `Sampled::self_min` | running minimum of pair p's value and its first place |
//! | b_p | `PairScan::bounds` | min(d_p, smallest row value of p + [`SKIP_MARGIN_M`]): only values below it can change d_p |

mod bounded;

pub use bounded::SKIP_MARGIN_M;

use super::{CheckScene, CheckSettings, WallPoints, Where, exceeds, keep_min};
use crate::geometry::{
    ArmClearance, ClearanceModel, PairQuery, PlacedCapsules, SelfClearance, distance_capsule_wall,
};
use crate::robot::{Chain, Kinematics};
use crate::trajectory::JointTrajectory;
use nalgebra::Vector3;

/// What the samples give, before it is turned into a report.
pub(super) struct Sampled {
    pub(super) obstacle_min: Vec<(f64, Where)>,
    pub(super) self_min: Vec<(f64, Where)>,
    pub(super) limit_worst: Vec<Option<(f64, f64, Where)>>,
    /// Per (wall, part): the largest depth; part 0 = tool, 1 + l = link l.
    pub(super) wall_worst: Vec<Option<(f64, Where)>>,
    pub(super) first_tool: Vector3<f64>,
    pub(super) last_tool: Vector3<f64>,
    pub(super) n_samples: usize,
    /// Samples put through forward kinematics (all of them on the plain path).
    pub(super) n_kinematics: usize,
}

/// One sample's pass over one set of pairs (the links against the obstacles, or the self
/// pairs), on either path: the `active` pairs are computed below their bounds b_p (module
/// table) and their values kept as minima.
struct PairScan {
    /// Per pair: its smallest value at the step rows (∞ on the plain path, which has none).
    row_min: Vec<f64>,
    /// Per pair: computed at this sample (every pair on the plain path).
    active: Vec<bool>,
    bounds: Vec<f64>,
    values: Vec<f64>,
}

impl PairScan {
    /// `n_pairs` pairs, all active, no row values.
    fn new(n_pairs: usize) -> Self {
        PairScan {
            row_min: vec![f64::INFINITY; n_pairs],
            active: vec![true; n_pairs],
            bounds: vec![0.0; n_pairs],
            values: vec![0.0; n_pairs],
        }
    }

    /// Computes the active pairs at the sample `at` by `compute` (a pair set's
    /// `clearances_below_where`) and keeps their values in `minima`.
    fn scan(
        &mut self,
        minima: &mut [(f64, Where)],
        at: Where,
        compute: impl FnOnce(PairQuery<'_>),
    ) {
        // A value at or above its smallest row value (plus the margin) is never a new minimum
        // either: it need not be exact.
        for ((b, slot), r) in self.bounds.iter_mut().zip(minima.iter()).zip(&self.row_min) {
            *b = slot.0.min(r + SKIP_MARGIN_M);
        }
        compute(PairQuery {
            active: &self.active,
            bounds: &self.bounds,
            values: &mut self.values,
        });
        for (p, slot) in minima.iter_mut().enumerate() {
            if self.active[p] {
                keep_min(slot, self.values[p], at);
            }
        }
    }
}

/// The sample of step `step`, sub-step `sub` (s = sub / n_sub) into `q`; its place.
pub(super) fn sample_at(
    trajectory: &JointTrajectory,
    settings: &CheckSettings,
    step: usize,
    sub: usize,
    q: &mut [f64],
) -> Where {
    let n_steps = trajectory.n_steps();
    let s = sub as f64 / settings.sub_steps as f64;
    let row = trajectory.q.row(step);
    for (k, qk) in q.iter_mut().enumerate() {
        *qk = if step + 1 == n_steps {
            row[k]
        } else {
            row[k] + s * (trajectory.q[(step + 1, k)] - row[k])
        };
    }
    let t = if step + 1 == n_steps {
        trajectory.times[step]
    } else {
        trajectory.times[step] + s * (trajectory.times[step + 1] - trajectory.times[step])
    };
    Where {
        step,
        sub_step: sub,
        t,
    }
}

/// Sub-steps of step `step` (1 for the last row).
pub(super) fn subs_of(
    trajectory: &JointTrajectory,
    settings: &CheckSettings,
    step: usize,
) -> usize {
    if step + 1 == trajectory.n_steps() {
        1
    } else {
        settings.sub_steps
    }
}

impl Sampled {
    /// Records the wall depths of the tool point (and, for [`WallPoints::AllCapsules`], of every
    /// moving link's capsules, placed by `kin`) at the sample `at`.
    fn record_walls(
        &mut self,
        scene: &CheckScene,
        settings: &CheckSettings,
        kin: &Kinematics,
        tool: &Vector3<f64>,
        at: Where,
    ) {
        let n_parts = 1 + scene.geometry.links.len();
        for (w, wall) in scene.walls.iter().enumerate() {
            let mut record = |part: usize, depth: f64| {
                let slot = &mut self.wall_worst[w * n_parts + part];
                if exceeds(depth, 0.0) && slot.is_none_or(|(d, _)| depth > d) {
                    *slot = Some((depth, at));
                }
            };
            record(0, -wall.clearance_of_point(tool));
            if settings.wall_points == WallPoints::AllCapsules {
                for (l, link) in scene.geometry.links.iter().enumerate() {
                    if !link.moves {
                        continue;
                    }
                    let pose = &kin.frames[link.frame];
                    for c in &link.capsules {
                        record(
                            1 + l,
                            -distance_capsule_wall(&c.transformed(pose), wall).distance,
                        );
                    }
                }
            }
        }
    }
}

/// One sample's pose and the two pair sets measured at it: the forward kinematics and the links'
/// world capsules in `placed`, shared by both sets.
struct Posed<'a> {
    placed: PlacedCapsules,
    arm: &'a ArmClearance,
    selfc: &'a SelfClearance,
}

impl<'a> Posed<'a> {
    fn new(job: &Job<'a>) -> Self {
        Posed {
            placed: PlacedCapsules::new(job.scene.chain, job.scene.geometry),
            arm: job.arm,
            selfc: job.selfc,
        }
    }

    /// Puts `q` through forward kinematics (counted in `out`); returns the tool position.
    fn pose(&mut self, chain: &Chain, q: &[f64], out: &mut Sampled) -> Vector3<f64> {
        self.placed.pose(chain, q);
        out.n_kinematics += 1;
        self.kin().tool().translation.vector
    }

    /// The posed configuration's forward kinematics.
    fn kin(&self) -> &Kinematics {
        self.placed.kinematics()
    }

    /// Both pair sets' scans at the sample `at` (the posed one).
    fn scan(
        &mut self,
        arm_scan: &mut PairScan,
        self_scan: &mut PairScan,
        out: &mut Sampled,
        at: Where,
    ) {
        let (placed, arm, selfc) = (&mut self.placed, self.arm, self.selfc);
        arm_scan.scan(&mut out.obstacle_min, at, |query| {
            arm.clearances_below_where(placed, query)
        });
        self_scan.scan(&mut out.self_min, at, |query| {
            selfc.clearances_below_where(placed, query)
        });
    }
}

/// What one dense sampling works on, the same for both paths: `arm` holds every link and
/// `selfc` the self pairs of `scene.geometry`.
#[derive(Clone, Copy)]
pub(super) struct Job<'a> {
    pub(super) scene: &'a CheckScene<'a>,
    pub(super) trajectory: &'a JointTrajectory,
    pub(super) settings: &'a CheckSettings,
    pub(super) arm: &'a ArmClearance,
    pub(super) selfc: &'a SelfClearance,
}

impl<'a> Job<'a> {
    /// Samples the trajectory densely (see the module documentation): the broad phase where
    /// its bound holds, the plain check elsewhere.
    pub(super) fn sample(&self) -> Sampled {
        let (scene, settings) = (self.scene, self.settings);
        let reach = bounded::Reach::new(scene.chain, scene.geometry)
            .filter(|_| settings.wall_points == WallPoints::ToolPoint || scene.walls.is_empty());
        match reach {
            Some(reach) => bounded::sample_bounded(self, &reach),
            None => self.sample_every(),
        }
    }

    /// No sample yet: every minimum ∞ (placed at the first row), no record, and the pose
    /// buffers the samples are measured with.
    fn start(&self) -> (Sampled, Posed<'a>) {
        let Job {
            scene,
            trajectory,
            arm,
            selfc,
            ..
        } = *self;
        let start_at = Where {
            step: 0,
            sub_step: 0,
            t: trajectory.times[0],
        };
        let empty = Sampled {
            obstacle_min: vec![(f64::INFINITY, start_at); arm.n_pairs()],
            self_min: vec![(f64::INFINITY, start_at); selfc.n_pairs()],
            limit_worst: vec![None; scene.chain.n_dofs()],
            wall_worst: vec![None; scene.walls.len() * (1 + scene.geometry.links.len())],
            first_tool: Vector3::zeros(),
            last_tool: Vector3::zeros(),
            n_samples: 0,
            n_kinematics: 0,
        };
        (empty, Posed::new(self))
    }

    /// The plain check: every pair at every sample (with the running minima as bounds).
    pub(super) fn sample_every(&self) -> Sampled {
        let Job {
            scene,
            trajectory,
            settings,
            arm,
            selfc,
        } = *self;
        let chain = scene.chain;
        let (mut out, mut posed) = self.start();
        let mut arm_pairs = PairScan::new(arm.n_pairs());
        let mut self_pairs = PairScan::new(selfc.n_pairs());
        let mut q = vec![0.0; chain.n_dofs()];
        for step in 0..trajectory.n_steps() {
            for sub in 0..subs_of(trajectory, settings, step) {
                let at = sample_at(trajectory, settings, step, sub, &mut q);
                out.n_samples += 1;
                record_limits(chain, &q, at, &mut out.limit_worst);
                let tool = posed.pose(chain, &q, &mut out);
                if out.n_samples == 1 {
                    out.first_tool = tool;
                }
                out.last_tool = tool;
                // Only values below the running minima matter: the rest may be skipped.
                posed.scan(&mut arm_pairs, &mut self_pairs, &mut out, at);
                out.record_walls(scene, settings, posed.kin(), &tool, at);
            }
        }
        out
    }
}

pub(super) fn record_limits(
    chain: &Chain,
    q: &[f64],
    at: Where,
    limit_worst: &mut [Option<(f64, f64, Where)>],
) {
    for (k, (&qk, &(lo, hi))) in q.iter().zip(chain.limits()).enumerate() {
        let excess = (lo - qk).max(qk - hi);
        if exceeds(excess, 0.0) && limit_worst[k].is_none_or(|(e, _, _)| excess > e) {
            limit_worst[k] = Some((excess, qk, at));
        }
    }
}
