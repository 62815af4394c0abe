//! The dense sampling of the ground-truth check ([`super::check_trajectory`]) and its broad
//! phase: the same samples, the same minima and places, fewer distances computed.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q(s) | `q` | q_i + s (q_{i+1} − q_i), s = j / n_sub, the samples of step interval i |
//! | R_kl | `Reach::link[l][k]` | upper bound of the distance of link l's capsule axis points from dof k's axis |
//! | D_l | `d_link[l]` | Σ_k \|q_{i+1,k} − q_{i,k}\| R_kl: how far any axis point of link l moves over interval i |
//! | v_i | `rows_arm`, `rows_self` | exact pair values at the step rows |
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
//! walls applied to every capsule ([`WallPoints::AllCapsules`]), take the plain path.

use super::{CheckScene, CheckSettings, WallPoints, Where, exceeds, keep_min};
use crate::geometry::{
    ArmClearance, ClearanceModel, PlacedCapsules, RobotGeometry, SelfClearance,
    distance_capsule_wall,
};
use crate::robot::{Chain, JointKind, Kinematics};
use crate::trajectory::JointTrajectory;
use nalgebra::Vector3;

/// A sample is skipped only when its lower bound exceeds the minimum by more than this (m): far
/// above the rounding of the distances.
pub const SKIP_MARGIN_M: f64 = 1e-9;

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

/// Per link (and the tool point), per dof: the bound R_kl of the module table (0 where the dof
/// does not move the link).
struct Reach {
    link: Vec<Vec<f64>>,
    tool: Vec<f64>,
    /// Per link (and tool): the dofs that move it.
    link_dofs: Vec<Vec<usize>>,
    tool_dofs: Vec<usize>,
}

impl Reach {
    /// `None` for a chain with a prismatic dof (its offsets change with q).
    fn new(chain: &Chain, geometry: &RobotGeometry) -> Option<Reach> {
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

/// The sample of step `step`, sub-step `sub` (s = sub / n_sub) into `q`; its place.
fn sample_at(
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
fn subs_of(trajectory: &JointTrajectory, settings: &CheckSettings, step: usize) -> usize {
    if step + 1 == trajectory.n_steps() {
        1
    } else {
        settings.sub_steps
    }
}

/// Records the wall depths of the tool point (and, for [`WallPoints::AllCapsules`], of every
/// moving link's capsules) at one sample.
#[allow(clippy::too_many_arguments)]
fn record_walls(
    scene: &CheckScene,
    settings: &CheckSettings,
    kin: &Kinematics,
    tool: &Vector3<f64>,
    at: Where,
    n_parts: usize,
    wall_worst: &mut [Option<(f64, Where)>],
) {
    for (w, wall) in scene.walls.iter().enumerate() {
        let mut record = |part: usize, depth: f64| {
            let slot = &mut wall_worst[w * n_parts + part];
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

/// Samples `trajectory` densely (see the module documentation); `arm` holds every link and
/// `selfc` the self pairs of `scene.geometry`.
pub(super) fn sample(
    scene: &CheckScene,
    trajectory: &JointTrajectory,
    settings: &CheckSettings,
    arm: &ArmClearance,
    selfc: &SelfClearance,
) -> Sampled {
    let reach = Reach::new(scene.chain, scene.geometry)
        .filter(|_| settings.wall_points == WallPoints::ToolPoint || scene.walls.is_empty());
    match reach {
        Some(reach) => sample_bounded(scene, trajectory, settings, arm, selfc, &reach),
        None => sample_every(scene, trajectory, settings, arm, selfc),
    }
}

fn empty(
    scene: &CheckScene,
    trajectory: &JointTrajectory,
    arm: &ArmClearance,
    selfc: &SelfClearance,
) -> Sampled {
    let start_at = Where {
        step: 0,
        sub_step: 0,
        t: trajectory.times[0],
    };
    Sampled {
        obstacle_min: vec![(f64::INFINITY, start_at); arm.n_pairs()],
        self_min: vec![(f64::INFINITY, start_at); selfc.n_pairs()],
        limit_worst: vec![None; scene.chain.n_dofs()],
        wall_worst: vec![None; scene.walls.len() * (1 + scene.geometry.links.len())],
        first_tool: Vector3::zeros(),
        last_tool: Vector3::zeros(),
        n_samples: 0,
        n_kinematics: 0,
    }
}

fn record_limits(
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

/// The plain check: every pair at every sample (with the running minima as bounds).
fn sample_every(
    scene: &CheckScene,
    trajectory: &JointTrajectory,
    settings: &CheckSettings,
    arm: &ArmClearance,
    selfc: &SelfClearance,
) -> Sampled {
    let chain = scene.chain;
    let mut out = empty(scene, trajectory, arm, selfc);
    let n_parts = 1 + scene.geometry.links.len();
    let mut kin = Kinematics::new(chain);
    let mut placed = PlacedCapsules::new(scene.geometry);
    let (all_arm, all_self) = (vec![true; arm.n_pairs()], vec![true; selfc.n_pairs()]);
    let mut values = vec![0.0; arm.n_pairs()];
    let mut self_values = vec![0.0; selfc.n_pairs()];
    let mut bounds = vec![0.0; arm.n_pairs()];
    let mut self_bounds = vec![0.0; selfc.n_pairs()];
    let mut q = vec![0.0; chain.n_dofs()];
    for step in 0..trajectory.n_steps() {
        for sub in 0..subs_of(trajectory, settings, step) {
            let at = sample_at(trajectory, settings, step, sub, &mut q);
            out.n_samples += 1;
            record_limits(chain, &q, at, &mut out.limit_worst);
            chain.fk_into(&q, &mut kin);
            out.n_kinematics += 1;
            placed.reset();
            let tool = kin.tool().translation.vector;
            if out.n_samples == 1 {
                out.first_tool = tool;
            }
            out.last_tool = tool;
            // Only values below the running minima matter: the rest may be skipped.
            for (b, slot) in bounds.iter_mut().zip(&out.obstacle_min) {
                *b = slot.0;
            }
            arm.clearances_below_where(&kin, &mut placed, &all_arm, &bounds, &mut values);
            for (slot, &v) in out.obstacle_min.iter_mut().zip(&values) {
                keep_min(slot, v, at);
            }
            for (b, slot) in self_bounds.iter_mut().zip(&out.self_min) {
                *b = slot.0;
            }
            selfc.clearances_below_where(
                &kin,
                &mut placed,
                &all_self,
                &self_bounds,
                &mut self_values,
            );
            for (slot, &v) in out.self_min.iter_mut().zip(&self_values) {
                keep_min(slot, v, at);
            }
            record_walls(
                scene,
                settings,
                &kin,
                &tool,
                at,
                n_parts,
                &mut out.wall_worst,
            );
        }
    }
    out
}

/// The broad-phase check of the module documentation.
fn sample_bounded(
    scene: &CheckScene,
    trajectory: &JointTrajectory,
    settings: &CheckSettings,
    arm: &ArmClearance,
    selfc: &SelfClearance,
    reach: &Reach,
) -> Sampled {
    let chain = scene.chain;
    let n_steps = trajectory.n_steps();
    let n_dofs = chain.n_dofs();
    let (n_arm, n_self, n_walls) = (arm.n_pairs(), selfc.n_pairs(), scene.walls.len());
    let n_parts = 1 + scene.geometry.links.len();
    let mut out = empty(scene, trajectory, arm, selfc);
    let mut kin = Kinematics::new(chain);
    let mut placed = PlacedCapsules::new(scene.geometry);
    let mut q = vec![0.0; n_dofs];
    // Every step row, exactly.
    let (all_arm, all_self) = (vec![true; n_arm], vec![true; n_self]);
    let (inf_arm, inf_self) = (vec![f64::INFINITY; n_arm], vec![f64::INFINITY; n_self]);
    let mut rows_arm = vec![0.0; n_steps * n_arm];
    let mut rows_self = vec![0.0; n_steps * n_self];
    let mut rows_wall = vec![0.0; n_steps * n_walls];
    let mut rows_tool = vec![Vector3::zeros(); n_steps];
    for step in 0..n_steps {
        sample_at(trajectory, settings, step, 0, &mut q);
        chain.fk_into(&q, &mut kin);
        out.n_kinematics += 1;
        placed.reset();
        arm.clearances_below_where(
            &kin,
            &mut placed,
            &all_arm,
            &inf_arm,
            &mut rows_arm[step * n_arm..(step + 1) * n_arm],
        );
        selfc.clearances_below_where(
            &kin,
            &mut placed,
            &all_self,
            &inf_self,
            &mut rows_self[step * n_self..(step + 1) * n_self],
        );
        let tool = kin.tool().translation.vector;
        rows_tool[step] = tool;
        for (w, wall) in scene.walls.iter().enumerate() {
            rows_wall[step * n_walls + w] = wall.clearance_of_point(&tool);
        }
    }
    let mut row_min_arm = vec![f64::INFINITY; n_arm];
    for r in rows_arm.chunks(n_arm.max(1)) {
        for (m, &v) in row_min_arm.iter_mut().zip(r) {
            *m = m.min(v);
        }
    }
    let mut row_min_self = vec![f64::INFINITY; n_self];
    for r in rows_self.chunks(n_self.max(1)) {
        for (m, &v) in row_min_self.iter_mut().zip(r) {
            *m = m.min(v);
        }
    }
    // Per arm pair, its link (index into the geometry's links).
    let pair_link: Vec<usize> = (0..n_arm).map(|p| arm.pair(p).0).collect();
    let self_links = &scene.geometry.self_pairs;
    let mut active_arm = vec![false; n_arm];
    let mut active_self = vec![false; n_self];
    let mut bounds = vec![0.0; n_arm];
    let mut self_bounds = vec![0.0; n_self];
    let mut values = vec![0.0; n_arm];
    let mut self_values = vec![0.0; n_self];
    let n_links = scene.geometry.links.len();
    let mut d_link = vec![0.0; n_links];
    let mut moved = vec![false; n_links];
    let mut dq = vec![0.0; n_dofs];
    let (mut cand_arm, mut cand_self) = (Vec::with_capacity(n_arm), Vec::with_capacity(n_self));
    // lb(s) > `limit` + margin: the sample cannot reach `limit`.
    let clear_of = |v0: f64, v1: f64, d: f64, s: f64, limit: f64| {
        (v0 - s * d).max(v1 - (1.0 - s) * d) > limit + SKIP_MARGIN_M
    };
    // The same for every s of the interval: the larger of the two lines is at least their mean.
    let interval_clear_of =
        |v0: f64, v1: f64, d: f64, limit: f64| 0.5 * (v0 + v1 - d) > limit + SKIP_MARGIN_M;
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
        cand_arm.clear();
        cand_self.clear();
        let mut cand_walls = false;
        if !last {
            let (r0, r1) = (step * n_arm, (step + 1) * n_arm);
            cand_arm.extend((0..n_arm).filter(|&p| {
                let l = pair_link[p];
                let limit = out.obstacle_min[p].0.min(row_min_arm[p]);
                moved[l] && !interval_clear_of(rows_arm[r0 + p], rows_arm[r1 + p], d_link[l], limit)
            }));
            let (r0, r1) = (step * n_self, (step + 1) * n_self);
            cand_self.extend((0..n_self).filter(|&i| {
                let (a, b) = self_links[i];
                let limit = out.self_min[i].0.min(row_min_self[i]);
                let d = d_link[a] + d_link[b];
                (moved[a] || moved[b])
                    && !interval_clear_of(rows_self[r0 + i], rows_self[r1 + i], d, limit)
            }));
            cand_walls = tool_moved
                && (0..n_walls).any(|w| {
                    let (c0, c1) = (
                        rows_wall[step * n_walls + w],
                        rows_wall[(step + 1) * n_walls + w],
                    );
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
                for (slot, &v) in out.obstacle_min.iter_mut().zip(&rows_arm[step * n_arm..]) {
                    keep_min(slot, v, at);
                }
                for (slot, &v) in out.self_min.iter_mut().zip(&rows_self[step * n_self..]) {
                    keep_min(slot, v, at);
                }
                record_walls(
                    scene,
                    settings,
                    &kin,
                    &tool,
                    at,
                    n_parts,
                    &mut out.wall_worst,
                );
                continue;
            }
            if cand_arm.is_empty() && cand_self.is_empty() && !cand_walls {
                continue;
            }
            let s = sub as f64 / settings.sub_steps as f64;
            let (r0, r1) = (step * n_arm, (step + 1) * n_arm);
            let mut any = false;
            active_arm.iter_mut().for_each(|a| *a = false);
            for &p in &cand_arm {
                let l = pair_link[p];
                let limit = out.obstacle_min[p].0.min(row_min_arm[p]);
                active_arm[p] = !clear_of(rows_arm[r0 + p], rows_arm[r1 + p], d_link[l], s, limit);
                any |= active_arm[p];
            }
            let (r0, r1) = (step * n_self, (step + 1) * n_self);
            active_self.iter_mut().for_each(|a| *a = false);
            for &i in &cand_self {
                let (a, b) = self_links[i];
                let limit = out.self_min[i].0.min(row_min_self[i]);
                active_self[i] = !clear_of(
                    rows_self[r0 + i],
                    rows_self[r1 + i],
                    d_link[a] + d_link[b],
                    s,
                    limit,
                );
                any |= active_self[i];
            }
            let walls_active = cand_walls
                && (0..n_walls).any(|w| {
                    !clear_of(
                        rows_wall[step * n_walls + w],
                        rows_wall[(step + 1) * n_walls + w],
                        d_tool,
                        s,
                        0.0,
                    )
                });
            if !any && !walls_active {
                continue;
            }
            chain.fk_into(&q, &mut kin);
            out.n_kinematics += 1;
            placed.reset();
            // A value at or above its smallest row value (plus the margin) is never a new
            // minimum either: it need not be exact.
            for ((b, slot), r) in bounds.iter_mut().zip(&out.obstacle_min).zip(&row_min_arm) {
                *b = slot.0.min(r + SKIP_MARGIN_M);
            }
            arm.clearances_below_where(&kin, &mut placed, &active_arm, &bounds, &mut values);
            for p in (0..n_arm).filter(|&p| active_arm[p]) {
                keep_min(&mut out.obstacle_min[p], values[p], at);
            }
            for ((b, slot), r) in self_bounds.iter_mut().zip(&out.self_min).zip(&row_min_self) {
                *b = slot.0.min(r + SKIP_MARGIN_M);
            }
            selfc.clearances_below_where(
                &kin,
                &mut placed,
                &active_self,
                &self_bounds,
                &mut self_values,
            );
            for i in (0..n_self).filter(|&i| active_self[i]) {
                keep_min(&mut out.self_min[i], self_values[i], at);
            }
            if walls_active {
                let tool = kin.tool().translation.vector;
                record_walls(
                    scene,
                    settings,
                    &kin,
                    &tool,
                    at,
                    n_parts,
                    &mut out.wall_worst,
                );
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{Cuboid, Cylinder, Obstacle, Sphere, Wall};
    use crate::robot::xarm7_gripper;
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
            let scene = CheckScene {
                chain: &chain,
                geometry: &geometry,
                obstacles: &obstacles,
                walls: &walls,
                start: Vector3::zeros(),
                end: Vector3::zeros(),
            };
            let settings = CheckSettings::default();
            let all: Vec<usize> = (0..geometry.links.len()).collect();
            let arm = ArmClearance::with_links(geometry.clone(), obstacles.clone(), all).unwrap();
            let selfc = SelfClearance::new(geometry.clone());
            let reach = Reach::new(&chain, &geometry).unwrap();
            let fast = sample_bounded(&scene, &trajectory, &settings, &arm, &selfc, &reach);
            let plain = sample_every(&scene, &trajectory, &settings, &arm, &selfc);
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
