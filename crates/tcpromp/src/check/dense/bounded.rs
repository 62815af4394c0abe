//! The broad phase of the dense check ([`super::sample`]): the same samples as the plain path,
//! the same minima and places, fewer distances computed.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q(s) | `q` | q_i + s (q_{i+1} − q_i), s = j / n_sub, the samples of step interval i |
//! | R_kl | `Reach::link[l][k]` | upper bound of the distance of link l's capsule axis points from dof k's axis |
//! | D_l | `d_link[l]` | Σ_k \|q_{i+1,k} − q_{i,k}\| R_kl: how far any axis point of link l moves over interval i |
//! | v_i | `PairRows::rows` | exact pair values at the step rows |
//! | lb(s) | `lower` | max(v_i − s D, v_{i+1} − (1 − s) D) ≤ the pair's value at q(s) |
//!
//! Why the bound holds: along a straight joint motion a point p on link l moves at the speed
//! |Σ_k Δq_k a_k × (p − o_k)| ≤ Σ_k |Δq_k| |p − o_k| (revolute joints, unit axes a_k through
//! o_k), and |p − o_k| is at most the chain's joint-origin offsets from dof k's frame to the
//! link plus the point's distance from its own frame origin (`Reach`, independent of q). Signed
//! distances to convex obstacles and between capsules are 1-Lipschitz in the axis points, so a
//! pair's value moves by at most D_l (D_a + D_b for a self pair) over the interval.
//!
//! The broad phase: first every step row is evaluated exactly; then the samples are visited in
//! order, and at a sub-step a pair is computed only when lb(s) does not exceed the smaller of
//! its running minimum and its smallest row value by [`SKIP_MARGIN_M`] (a skipped sample is
//! then provably larger than the final minimum, so the minimum and its first place are the
//! ones the plain sample-by-sample check finds), and the tool point's wall clearance likewise
//! against 0. A sub-step where no pair and no wall needs a value is not even put through
//! forward kinematics. Joint limits are tested at every sample. Chains with a prismatic dof, and
//! walls applied to every capsule ([`super::WallPoints::AllCapsules`]), take the plain path.

use super::{Job, PairScan, Posed, Sampled, keep_min, record_limits, sample_at, subs_of};
use crate::check::Where;
use crate::geometry::{ClearanceModel, PairQuery, RobotGeometry};
use crate::robot::{Chain, JointKind};
use nalgebra::Vector3;

/// A sample is skipped only when its lower bound exceeds the minimum by more than this (m): far
/// above the rounding of the distances.
pub const SKIP_MARGIN_M: f64 = 1e-9;

/// Per link (and the tool point), per dof: the bound R_kl of the module table (0 where the dof
/// does not move the link).
pub(super) struct Reach {
    link: Vec<Vec<f64>>,
    tool: Vec<f64>,
    /// Per link (and tool): the dofs that move it.
    link_dofs: Vec<Vec<usize>>,
    tool_dofs: Vec<usize>,
}

impl Reach {
    /// `None` for a chain with a prismatic dof (its offsets change with q).
    pub(super) fn new(chain: &Chain, geometry: &RobotGeometry) -> Option<Reach> {
        if chain.dof_joints().any(|j| j.kind == JointKind::Prismatic) {
            return None;
        }
        // cum[f]: the summed joint-origin offsets from the base frame to frame f.
        let joints = chain.joints();
        let mut cum = vec![0.0; joints.len() + 1];
        for (i, j) in joints.iter().enumerate() {
            cum[i + 1] = cum[i] + j.origin.translation.vector.norm();
        }
        let n_dofs = chain.n_dofs();
        let along = |frame: usize, extent: f64| -> (Vec<f64>, Vec<usize>) {
            let mut r = vec![0.0; n_dofs];
            let mut dofs = Vec::new();
            for (k, rk) in r.iter_mut().enumerate() {
                let a = chain.dof_frame(k);
                if frame >= a {
                    *rk = cum[frame] - cum[a] + extent;
                    dofs.push(k);
                }
            }
            (r, dofs)
        };
        let (mut link, mut link_dofs) = (Vec::new(), Vec::new());
        for l in &geometry.links {
            let extent = l
                .capsules
                .iter()
                .map(|c| c.a.norm().max(c.b.norm()))
                .fold(0.0, f64::max);
            let (r, d) = along(l.frame, extent);
            link.push(r);
            link_dofs.push(d);
        }
        let (tool, tool_dofs) = along(chain.tool_frame(), 0.0);
        Some(Reach {
            link,
            tool,
            link_dofs,
            tool_dofs,
        })
    }
}

/// One pair set on the broad-phase path: its exact values at the step rows, the links each
/// pair moves with, the pairs some sub-step of the current interval may need, and its scan.
struct PairRows {
    n: usize,
    /// n_steps × n: v_i per pair.
    rows: Vec<f64>,
    /// Per pair: its link, and the second link of a self pair.
    links: Vec<(usize, Option<usize>)>,
    candidates: Vec<usize>,
    scan: PairScan,
    /// The rows' inputs: every pair, no bound.
    all: Vec<bool>,
    unbounded: Vec<f64>,
}

impl PairRows {
    fn new(n_steps: usize, links: Vec<(usize, Option<usize>)>) -> Self {
        let n = links.len();
        PairRows {
            n,
            rows: vec![0.0; n_steps * n],
            links,
            candidates: Vec::with_capacity(n),
            scan: PairScan::new(n),
            all: vec![true; n],
            unbounded: vec![f64::INFINITY; n],
        }
    }

    /// Computes step row `step` exactly by `compute` (every pair, unbounded).
    fn compute_row(&mut self, step: usize, compute: impl FnOnce(PairQuery<'_>)) {
        let values = &mut self.rows[step * self.n..(step + 1) * self.n];
        compute(PairQuery {
            active: &self.all,
            bounds: &self.unbounded,
            values,
        });
    }

    /// After the rows: each pair's smallest row value.
    fn finish_rows(&mut self) {
        let row_min = &mut self.scan.row_min;
        row_min.iter_mut().for_each(|m| *m = f64::INFINITY);
        for r in self.rows.chunks(self.n.max(1)) {
            for (m, &v) in row_min.iter_mut().zip(r) {
                *m = m.min(v);
            }
        }
    }

    /// D of pair `p` over the interval (D_a + D_b for a self pair).
    fn travel(&self, p: usize, d_link: &[f64]) -> f64 {
        match self.links[p] {
            (a, Some(b)) => d_link[a] + d_link[b],
            (a, None) => d_link[a],
        }
    }

    /// Whether a link of pair `p` moves over the interval.
    fn moves(&self, p: usize, moved: &[bool]) -> bool {
        let (a, b) = self.links[p];
        moved[a] || b.is_some_and(|b| moved[b])
    }

    /// v_i and v_{i+1} of pair `p` for interval `step`, and the value it must reach to matter.
    fn ends(&self, p: usize, step: usize, minima: &[(f64, Where)]) -> (f64, f64, f64) {
        let limit = minima[p].0.min(self.scan.row_min[p]);
        (
            self.rows[step * self.n + p],
            self.rows[(step + 1) * self.n + p],
            limit,
        )
    }

    /// The pairs that some sub-step of interval `step` may need.
    fn select_candidates(
        &mut self,
        step: usize,
        minima: &[(f64, Where)],
        d_link: &[f64],
        moved: &[bool],
    ) {
        self.candidates.clear();
        for p in 0..self.n {
            let (v0, v1, limit) = self.ends(p, step, minima);
            if self.moves(p, moved) && !interval_clear_of(v0, v1, self.travel(p, d_link), limit) {
                self.candidates.push(p);
            }
        }
    }

    /// Marks active the candidates that sub-step s of interval `step` needs; whether any is.
    fn activate(&mut self, step: usize, s: f64, minima: &[(f64, Where)], d_link: &[f64]) -> bool {
        let mut any = false;
        self.scan.active.iter_mut().for_each(|a| *a = false);
        for i in 0..self.candidates.len() {
            let p = self.candidates[i];
            let (v0, v1, limit) = self.ends(p, step, minima);
            let active = !clear_of(v0, v1, self.travel(p, d_link), s, limit);
            self.scan.active[p] = active;
            any |= active;
        }
        any
    }
}

impl Posed<'_> {
    /// Both pair sets' exact values at step row `step` (the posed one).
    fn rows(&mut self, arm_rows: &mut PairRows, self_rows: &mut PairRows, step: usize) {
        let (placed, arm, selfc) = (&mut self.placed, self.arm, self.selfc);
        arm_rows.compute_row(step, |query| arm.clearances_below_where(placed, query));
        self_rows.compute_row(step, |query| selfc.clearances_below_where(placed, query));
    }
}

/// lb(s) > `limit` + margin: the sample at s cannot reach `limit`.
fn clear_of(v0: f64, v1: f64, d: f64, s: f64, limit: f64) -> bool {
    (v0 - s * d).max(v1 - (1.0 - s) * d) > limit + SKIP_MARGIN_M
}

/// The same for every s of the interval: the larger of the two lines is at least their mean.
fn interval_clear_of(v0: f64, v1: f64, d: f64, limit: f64) -> bool {
    0.5 * (v0 + v1 - d) > limit + SKIP_MARGIN_M
}

/// The broad-phase check of the module documentation.
pub(super) fn sample_bounded(job: &Job, reach: &Reach) -> Sampled {
    let Job {
        scene,
        trajectory,
        settings,
        arm,
        ..
    } = *job;
    let chain = scene.chain;
    let n_steps = trajectory.n_steps();
    let n_dofs = chain.n_dofs();
    let n_walls = scene.walls.len();
    let (mut out, mut posed) = job.start();
    let mut q = vec![0.0; n_dofs];
    let arm_links = (0..arm.n_pairs()).map(|p| (arm.pair(p).0, None));
    let mut arm_pairs = PairRows::new(n_steps, arm_links.collect());
    let self_links = scene.geometry.self_pairs.iter().map(|&(a, b)| (a, Some(b)));
    let mut self_pairs = PairRows::new(n_steps, self_links.collect());
    // Every step row, exactly.
    let mut rows_wall = vec![0.0; n_steps * n_walls];
    let mut rows_tool = vec![Vector3::zeros(); n_steps];
    for step in 0..n_steps {
        sample_at(trajectory, settings, step, 0, &mut q);
        let tool = posed.pose(chain, &q, &mut out);
        posed.rows(&mut arm_pairs, &mut self_pairs, step);
        rows_tool[step] = tool;
        for (w, wall) in scene.walls.iter().enumerate() {
            rows_wall[step * n_walls + w] = wall.clearance_of_point(&tool);
        }
    }
    arm_pairs.finish_rows();
    self_pairs.finish_rows();
    let n_links = scene.geometry.links.len();
    let mut d_link = vec![0.0; n_links];
    let mut moved = vec![false; n_links];
    let mut dq = vec![0.0; n_dofs];
    for step in 0..n_steps {
        let last = step + 1 == n_steps;
        if !last {
            for (k, dk) in dq.iter_mut().enumerate() {
                *dk = (trajectory.q[(step + 1, k)] - trajectory.q[(step, k)]).abs();
            }
            for l in 0..n_links {
                d_link[l] = reach.link_dofs[l]
                    .iter()
                    .map(|&k| dq[k] * reach.link[l][k])
                    .sum();
                // Not moved: its pose at every sub-step is the row's, bit for bit.
                moved[l] = reach.link_dofs[l].iter().any(|&k| dq[k] > 0.0);
            }
        }
        let d_tool: f64 = reach.tool_dofs.iter().map(|&k| dq[k] * reach.tool[k]).sum();
        let tool_moved = reach.tool_dofs.iter().any(|&k| dq[k] > 0.0);
        // The pairs (and walls) that some sub-step of this interval may need: lb(s) is at
        // least (v_i + v_{i+1} − D) / 2 for every s, and the minima only fall.
        let wall_ends = |w: usize| {
            let (c0, c1) = (
                rows_wall[step * n_walls + w],
                rows_wall[(step + 1) * n_walls + w],
            );
            (c0, c1)
        };
        let mut cand_walls = false;
        if last {
            arm_pairs.candidates.clear();
            self_pairs.candidates.clear();
        } else {
            arm_pairs.select_candidates(step, &out.obstacle_min, &d_link, &moved);
            self_pairs.select_candidates(step, &out.self_min, &d_link, &moved);
            cand_walls = tool_moved
                && (0..n_walls).any(|w| {
                    let (c0, c1) = wall_ends(w);
                    !interval_clear_of(c0, c1, d_tool, 0.0)
                });
        }
        for sub in 0..subs_of(trajectory, settings, step) {
            let at = sample_at(trajectory, settings, step, sub, &mut q);
            out.n_samples += 1;
            record_limits(chain, &q, at, &mut out.limit_worst);
            if sub == 0 {
                // A step row: its exact values.
                let tool = rows_tool[step];
                if out.n_samples == 1 {
                    out.first_tool = tool;
                }
                out.last_tool = tool;
                let (n_arm, n_self) = (arm_pairs.n, self_pairs.n);
                for (slot, &v) in out
                    .obstacle_min
                    .iter_mut()
                    .zip(&arm_pairs.rows[step * n_arm..])
                {
                    keep_min(slot, v, at);
                }
                for (slot, &v) in out
                    .self_min
                    .iter_mut()
                    .zip(&self_pairs.rows[step * n_self..])
                {
                    keep_min(slot, v, at);
                }
                out.record_walls(scene, settings, posed.kin(), &tool, at);
                continue;
            }
            if arm_pairs.candidates.is_empty() && self_pairs.candidates.is_empty() && !cand_walls {
                continue;
            }
            let s = sub as f64 / settings.sub_steps as f64;
            let any_arm = arm_pairs.activate(step, s, &out.obstacle_min, &d_link);
            let any_self = self_pairs.activate(step, s, &out.self_min, &d_link);
            let walls_active = cand_walls
                && (0..n_walls).any(|w| {
                    let (c0, c1) = wall_ends(w);
                    !clear_of(c0, c1, d_tool, s, 0.0)
                });
            if !any_arm && !any_self && !walls_active {
                continue;
            }
            let tool = posed.pose(chain, &q, &mut out);
            posed.scan(&mut arm_pairs.scan, &mut self_pairs.scan, &mut out, at);
            if walls_active {
                out.record_walls(scene, settings, posed.kin(), &tool, at);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::{CheckScene, CheckSettings};
    use crate::geometry::{ArmClearance, SelfClearance};
    use crate::geometry::{Cuboid, Cylinder, Obstacle, Sphere, Wall};
    use crate::robot::xarm7_gripper;
    use crate::trajectory::JointTrajectory;
    use nalgebra::{DMatrix, UnitQuaternion};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The broad phase against the plain check (the oracle): the same minima at the same places,
    /// the same wall and limit records, on random multi-step motions through random scenes.
    #[test]
    fn the_broad_phase_finds_what_the_plain_check_finds() {
        let chain = xarm7_gripper();
        let geometry = RobotGeometry::xarm7(&chain).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut fast_kinematics, mut plain_kinematics) = (0, 0);
        for case in 0..16 {
            // Coarse and fine motions (a fine one skips most sub-steps, a coarse one few).
            let n_steps = 6 + case % 5 + 4 * (case % 2);
            let reach_rad = if case % 2 == 0 { 0.25 } else { 0.06 };
            let home = chain.home().to_vec();
            let mut rows = vec![home.clone()];
            for _ in 1..n_steps {
                let prev = rows.last().unwrap().clone();
                rows.push(
                    prev.iter()
                        .map(|v| v + rng.random_range(-reach_rad..reach_rad))
                        .collect(),
                );
            }
            // A row repeated: a motion that does not move (bit-identical sub-steps).
            rows[2] = rows[1].clone();
            let q = DMatrix::from_fn(n_steps, 7, |r, c| rows[r][c]);
            let times: Vec<f64> = (0..n_steps).map(|i| 0.1 * i as f64).collect();
            let trajectory = JointTrajectory::new(times, q).unwrap();
            let mut r = |lo: f64, hi: f64| rng.random_range(lo..hi);
            let obstacles = vec![
                Obstacle::Cylinder(
                    Cylinder::new(r(0.2, 0.6), r(-0.4, 0.4), 0.0, r(0.1, 0.5), r(0.02, 0.08))
                        .unwrap(),
                ),
                Obstacle::Cylinder(Cylinder::unbounded(r(0.2, 0.6), r(-0.4, 0.4), 0.03).unwrap()),
                Obstacle::Sphere(
                    Sphere::new(Vector3::new(r(0.2, 0.6), r(-0.3, 0.3), r(0.1, 0.6)), 0.05)
                        .unwrap(),
                ),
                Obstacle::Box(Cuboid {
                    center: Vector3::new(r(0.2, 0.6), r(-0.3, 0.3), r(0.0, 0.4)),
                    half_extents: Vector3::new(0.04, 0.06, 0.08),
                    rotation: UnitQuaternion::from_euler_angles(0.1, 0.2, r(0.0, 3.0)),
                }),
            ];
            let walls = vec![Wall::new(Vector3::z(), r(0.3, 0.8)).unwrap()];
            let scene = CheckScene::without_ends(&chain, &geometry, &obstacles, &walls);
            let settings = CheckSettings::default();
            let all: Vec<usize> = (0..geometry.links.len()).collect();
            let arm = ArmClearance::with_links(geometry.clone(), obstacles.clone(), all).unwrap();
            let selfc = SelfClearance::new(geometry.clone());
            let reach = Reach::new(&chain, &geometry).unwrap();
            let job = Job {
                scene: &scene,
                trajectory: &trajectory,
                settings: &settings,
                arm: &arm,
                selfc: &selfc,
            };
            let fast = sample_bounded(&job, &reach);
            let plain = job.sample_every();
            assert_eq!(fast.n_samples, plain.n_samples);
            assert_eq!(fast.obstacle_min, plain.obstacle_min, "case {case}");
            assert_eq!(fast.self_min, plain.self_min, "case {case}");
            assert_eq!(fast.limit_worst, plain.limit_worst, "case {case}");
            assert_eq!(fast.wall_worst, plain.wall_worst, "case {case}");
            assert_eq!(fast.first_tool, plain.first_tool);
            assert_eq!(fast.last_tool, plain.last_tool);
            fast_kinematics += fast.n_kinematics;
            plain_kinematics += plain.n_kinematics;
        }
        // The broad phase did skip sub-steps (the comparison above is not vacuous).
        assert!(
            fast_kinematics < plain_kinematics,
            "{fast_kinematics} vs {plain_kinematics}"
        );
    }
}
