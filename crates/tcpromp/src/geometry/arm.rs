//! Whole-arm clearances: every (link, obstacle) pair and every self-collision pair, with joint
//! gradients, as [`ClearanceModel`]s (method.md §5 repellers, §7 check).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | d_lm(q) | `values[l · n_obstacles + m]` | min over link l's capsules of the signed distance to obstacle m |
//! | ∂d/∂q | `grads[pair · n_dofs + k]` | nᵀ J(p) with p the witness on the capsule axis |
//! | d_ij(q) | `SelfClearance` values | signed distance between links i and j (min over capsule pairs) |
//!
//! The hot path allocates nothing: capsules are moved into the world on a stack array, Jacobian
//! columns go to a stack buffer (chains up to [`MAX_DOFS`] dofs; longer chains fall back to a
//! heap buffer per call).

use super::clearance::ClearanceModel;
use super::distance::{
    CapsuleDistance, CapsulePairDistance, distance_capsule_capsule, distance_capsule_obstacle_below,
};
use super::robot_geometry::{LinkGeometry, MAX_CAPSULES_PER_LINK, RobotGeometry};
use super::shapes::{Capsule, Obstacle};
use crate::robot::{Chain, Kinematics};
use crate::{Error, Result};
use nalgebra::Vector3;

/// Chains up to this many dofs use a stack buffer for Jacobian columns.
pub const MAX_DOFS: usize = 16;

/// Link `link`'s capsules moved into the world; returns how many were written.
fn world_capsules(
    link: &LinkGeometry,
    kin: &Kinematics,
    out: &mut [Capsule; MAX_CAPSULES_PER_LINK],
) -> usize {
    let pose = &kin.frames[link.frame];
    // One rotation matrix per link is cheaper than a quaternion rotation per capsule end.
    let rot = pose.rotation.to_rotation_matrix();
    let t = pose.translation.vector;
    for (o, c) in out.iter_mut().zip(&link.capsules) {
        *o = Capsule {
            a: rot * c.a + t,
            b: rot * c.b + t,
            radius: c.radius,
        };
    }
    link.capsules.len()
}

/// Writes `grad[k] = nᵀ ∂p/∂q_k` (added with `sign`) for a witness `p` on `frame`.
fn accumulate_gradient(
    kin: &Kinematics,
    frame: usize,
    p: &Vector3<f64>,
    n: &Vector3<f64>,
    sign: f64,
    grad: &mut [f64],
) {
    let n_dofs = kin.n_dofs();
    let mut stack = [Vector3::zeros(); MAX_DOFS];
    let mut heap = Vec::new();
    let cols: &mut [Vector3<f64>] = if n_dofs <= MAX_DOFS {
        &mut stack[..n_dofs]
    } else {
        heap.resize(n_dofs, Vector3::zeros());
        &mut heap
    };
    kin.point_jacobian_into(frame, p, cols);
    for (g, col) in grad.iter_mut().zip(cols.iter()) {
        *g += sign * n.dot(col);
    }
}

/// A lower bound of the distance of two capsules: the gap between their bounding spheres.
fn bounding_sphere_gap(a: &Capsule, b: &Capsule) -> f64 {
    let (ma, mb) = ((a.a + a.b) * 0.5, (b.a + b.b) * 0.5);
    (ma - mb).norm() - 0.5 * ((a.b - a.a).norm() + (b.b - b.a).norm()) - a.radius - b.radius
}

/// The closest capsule pair of two links, or `None` when none is below `bound` (capsule pairs
/// whose bounding spheres are farther apart are skipped).
fn pair_below(ci: &[Capsule], cj: &[Capsule], bound: f64) -> Option<CapsulePairDistance> {
    let mut best: Option<CapsulePairDistance> = None;
    for a in ci {
        for b in cj {
            let limit = best.map_or(bound, |x| x.distance.min(bound));
            if bounding_sphere_gap(a, b) >= limit {
                continue;
            }
            let r = distance_capsule_capsule(a, b);
            if r.distance < limit || best.is_none() && r.distance.is_nan() {
                best = Some(r);
            }
        }
    }
    best
}

fn placeholder_capsule() -> Capsule {
    Capsule {
        a: Vector3::zeros(),
        b: Vector3::zeros(),
        radius: 0.0,
    }
}

/// Clearances between chosen links of a robot and a list of obstacles: one pair per
/// (link, obstacle), link-major (`pair = link_slot · n_obstacles + obstacle`), the value being the
/// minimum over the link's capsules.
#[derive(Debug, Clone)]
pub struct ArmClearance {
    geometry: RobotGeometry,
    obstacles: Vec<Obstacle>,
    links: Vec<usize>,
}

impl ArmClearance {
    /// Clearances of every moving link ([`RobotGeometry::moving_links`]) to every obstacle.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for an invalid obstacle.
    pub fn new(geometry: RobotGeometry, obstacles: Vec<Obstacle>) -> Result<Self> {
        let links = geometry.moving_links();
        Self::with_links(geometry, obstacles, links)
    }

    /// Clearances of the given links (indices into `geometry.links`) to every obstacle.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for an invalid obstacle or a link index out of range.
    pub fn with_links(
        geometry: RobotGeometry,
        obstacles: Vec<Obstacle>,
        links: Vec<usize>,
    ) -> Result<Self> {
        for (i, o) in obstacles.iter().enumerate() {
            o.validate()
                .map_err(|e| Error::invalid(format!("obstacle {i}"), e.to_string()))?;
        }
        if let Some(&l) = links.iter().find(|&&l| l >= geometry.links.len()) {
            return Err(Error::invalid(
                "clearance links",
                format!(
                    "link index {l} out of range (geometry has {} links)",
                    geometry.links.len()
                ),
            ));
        }
        Ok(ArmClearance {
            geometry,
            obstacles,
            links,
        })
    }

    /// The geometry.
    pub fn geometry(&self) -> &RobotGeometry {
        &self.geometry
    }

    /// The obstacles.
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// The constrained links (indices into `geometry().links`), in pair order.
    pub fn links(&self) -> &[usize] {
        &self.links
    }

    /// (link index into `geometry().links`, obstacle index) of pair `i`.
    pub fn pair(&self, i: usize) -> (usize, usize) {
        let n = self.obstacles.len();
        (self.links[i / n], i % n)
    }

    /// The closest witness of link slot `slot` to obstacle `m` at `kin` (min over its capsules).
    pub fn closest(&self, kin: &Kinematics, slot: usize, m: usize) -> CapsuleDistance {
        let link = &self.geometry.links[self.links[slot]];
        let mut caps = [placeholder_capsule(); MAX_CAPSULES_PER_LINK];
        let n = world_capsules(link, kin, &mut caps);
        closest_of(&caps[..n], &self.obstacles[m])
    }
}

fn closest_of(caps: &[Capsule], obstacle: &Obstacle) -> CapsuleDistance {
    closest_below(caps, obstacle, f64::INFINITY).expect("every distance is below +inf")
}

/// The closest capsule of `caps` to `obstacle`, or `None` when none is below `bound`.
fn closest_below(caps: &[Capsule], obstacle: &Obstacle, bound: f64) -> Option<CapsuleDistance> {
    let mut best: Option<CapsuleDistance> = None;
    for c in caps {
        let limit = best.map_or(bound, |b| b.distance.min(bound));
        if let Some(r) = distance_capsule_obstacle_below(c, obstacle, limit) {
            if r.distance < limit || best.is_none() && r.distance.is_nan() {
                best = Some(r);
            }
        }
    }
    best
}

/// One configuration's forward kinematics and the world capsules of every link of a geometry at
/// it, each link moved into the world on first use (the dense check's obstacle and
/// self-collision pairs share them). It holds the kinematics itself, so its capsules always
/// belong to the configuration it holds.
#[derive(Debug, Clone)]
pub struct PlacedCapsules {
    kin: Kinematics,
    caps: Vec<[Capsule; MAX_CAPSULES_PER_LINK]>,
    n: Vec<usize>,
    ready: Vec<bool>,
}

impl PlacedCapsules {
    /// An empty buffer for `chain` with `geometry`'s links, at no configuration yet (pose it with
    /// [`Self::pose`] before use).
    pub fn new(chain: &Chain, geometry: &RobotGeometry) -> Self {
        let n_links = geometry.links.len();
        PlacedCapsules {
            kin: Kinematics::new(chain),
            caps: vec![[placeholder_capsule(); MAX_CAPSULES_PER_LINK]; n_links],
            n: vec![0; n_links],
            ready: vec![false; n_links],
        }
    }

    /// Moves to configuration `q` of `chain` (the chain it was made for): forward kinematics,
    /// and every link's capsules are placed again on their next use.
    pub fn pose(&mut self, chain: &Chain, q: &[f64]) {
        chain.fk_into(q, &mut self.kin);
        self.ready.iter_mut().for_each(|r| *r = false);
    }

    /// The forward kinematics of the configuration it holds.
    pub fn kinematics(&self) -> &Kinematics {
        &self.kin
    }

    /// Link `l`'s capsules in the world (moved once per [`Self::pose`]).
    ///
    /// # Panics
    /// When `l` is not a link of the geometry the buffer was made for.
    pub fn link(&mut self, geometry: &RobotGeometry, l: usize) -> &[Capsule] {
        if !self.ready[l] {
            self.n[l] = world_capsules(&geometry.links[l], &self.kin, &mut self.caps[l]);
            self.ready[l] = true;
        }
        &self.caps[l][..self.n[l]]
    }
}

/// Which pairs a `clearances_below_where` computes and where it writes: pair `i` when
/// `active[i]`, exact below `bounds[i]` (else +∞), into `values[i]`; the other entries of
/// `values` are left as they are. All three have one entry per pair.
#[derive(Debug)]
pub struct PairQuery<'a> {
    /// The pairs to compute.
    pub active: &'a [bool],
    /// Per-pair bounds (m): a value at or above its bound is written as +∞.
    pub bounds: &'a [f64],
    /// The values (m), written for the active pairs.
    pub values: &'a mut [f64],
}

impl ArmClearance {
    /// [`ArmClearance::clearances_below`] for the pairs `q` selects, at `placed`'s
    /// configuration, with the links' world capsules taken from (and put into) `placed`.
    pub fn clearances_below_where(&self, placed: &mut PlacedCapsules, q: PairQuery<'_>) {
        let n_obs = self.obstacles.len();
        for (slot, &l) in self.links.iter().enumerate() {
            let pairs = slot * n_obs..(slot + 1) * n_obs;
            if !q.active[pairs.clone()].iter().any(|&a| a) {
                continue;
            }
            let caps = placed.link(&self.geometry, l);
            for (m, obstacle) in self.obstacles.iter().enumerate() {
                let pair = slot * n_obs + m;
                if q.active[pair] {
                    q.values[pair] = closest_below(caps, obstacle, q.bounds[pair])
                        .map_or(f64::INFINITY, |r| r.distance);
                }
            }
        }
    }

    /// Like [`ClearanceModel::clearances`] without gradients, for callers that only need values
    /// below per-pair bounds (e.g. a running minimum): `values[i]` is exact when it is below
    /// `bounds[i]`, and otherwise only known to be ≥ `bounds[i]` (it is then set to +∞). Skips
    /// the finite cylinder's rim search where a lower bound already reaches the bound.
    pub fn clearances_below(&self, kin: &Kinematics, bounds: &[f64], values: &mut [f64]) {
        let n_obs = self.obstacles.len();
        let mut caps = [placeholder_capsule(); MAX_CAPSULES_PER_LINK];
        for (slot, &l) in self.links.iter().enumerate() {
            let n_caps = world_capsules(&self.geometry.links[l], kin, &mut caps);
            for (m, obstacle) in self.obstacles.iter().enumerate() {
                let pair = slot * n_obs + m;
                values[pair] = closest_below(&caps[..n_caps], obstacle, bounds[pair])
                    .map_or(f64::INFINITY, |r| r.distance);
            }
        }
    }
}

impl ClearanceModel for ArmClearance {
    fn n_pairs(&self) -> usize {
        self.links.len() * self.obstacles.len()
    }

    fn pair_label(&self, i: usize) -> String {
        let (l, m) = self.pair(i);
        format!("{}/obstacle{m}", self.geometry.links[l].name)
    }

    fn clearances(&self, kin: &Kinematics, values: &mut [f64], mut grads: Option<&mut [f64]>) {
        let n_obs = self.obstacles.len();
        let n_dofs = kin.n_dofs();
        debug_assert_eq!(values.len(), self.n_pairs());
        let mut caps = [placeholder_capsule(); MAX_CAPSULES_PER_LINK];
        for (slot, &l) in self.links.iter().enumerate() {
            let link = &self.geometry.links[l];
            let n_caps = world_capsules(link, kin, &mut caps);
            for (m, obstacle) in self.obstacles.iter().enumerate() {
                let pair = slot * n_obs + m;
                let best = closest_of(&caps[..n_caps], obstacle);
                values[pair] = best.distance;
                if let Some(g) = grads.as_deref_mut() {
                    let row = &mut g[pair * n_dofs..(pair + 1) * n_dofs];
                    row.fill(0.0);
                    accumulate_gradient(kin, link.frame, &best.point, &best.normal, 1.0, row);
                }
            }
        }
    }
}

/// Self-collision distances of a robot's configured pairs ([`RobotGeometry::self_pairs`]),
/// each the minimum over the two links' capsule pairs.
#[derive(Debug, Clone)]
pub struct SelfClearance {
    geometry: RobotGeometry,
}

impl SelfClearance {
    /// Self-collision distances for `geometry.self_pairs`.
    pub fn new(geometry: RobotGeometry) -> Self {
        SelfClearance { geometry }
    }

    /// The geometry.
    pub fn geometry(&self) -> &RobotGeometry {
        &self.geometry
    }

    /// The closest witnesses of self pair `i` at `kin`.
    pub fn closest(&self, kin: &Kinematics, i: usize) -> CapsulePairDistance {
        self.closest_below(kin, i, f64::INFINITY)
            .expect("every distance is below +inf")
    }

    /// The closest witnesses of self pair `i`, or `None` when the distance is not below `bound`
    /// (capsule pairs whose bounding spheres are farther apart are skipped).
    fn closest_below(&self, kin: &Kinematics, i: usize, bound: f64) -> Option<CapsulePairDistance> {
        let (li, lj) = self.geometry.self_pairs[i];
        let (gi, gj) = (&self.geometry.links[li], &self.geometry.links[lj]);
        let mut ci = [placeholder_capsule(); MAX_CAPSULES_PER_LINK];
        let mut cj = [placeholder_capsule(); MAX_CAPSULES_PER_LINK];
        let ni = world_capsules(gi, kin, &mut ci);
        let nj = world_capsules(gj, kin, &mut cj);
        pair_below(&ci[..ni], &cj[..nj], bound)
    }

    /// [`SelfClearance::clearances_below`] for the pairs `q` selects, the links' world
    /// capsules shared through `placed` (see [`ArmClearance::clearances_below_where`]).
    pub fn clearances_below_where(&self, placed: &mut PlacedCapsules, q: PairQuery<'_>) {
        let mut cj = [placeholder_capsule(); MAX_CAPSULES_PER_LINK];
        for (i, &(li, lj)) in self.geometry.self_pairs.iter().enumerate() {
            if !q.active[i] {
                continue;
            }
            let b = placed.link(&self.geometry, lj);
            let nj = b.len();
            cj[..nj].copy_from_slice(b);
            let a = placed.link(&self.geometry, li);
            q.values[i] =
                pair_below(a, &cj[..nj], q.bounds[i]).map_or(f64::INFINITY, |r| r.distance);
        }
    }

    /// Values only, exact where below `bounds[i]`, else +∞ (see
    /// [`ArmClearance::clearances_below`]).
    pub fn clearances_below(&self, kin: &Kinematics, bounds: &[f64], values: &mut [f64]) {
        for (i, v) in values.iter_mut().enumerate() {
            *v = self
                .closest_below(kin, i, bounds[i])
                .map_or(f64::INFINITY, |r| r.distance);
        }
    }
}

impl ClearanceModel for SelfClearance {
    fn n_pairs(&self) -> usize {
        self.geometry.self_pairs.len()
    }

    fn pair_label(&self, i: usize) -> String {
        let (a, b) = self.geometry.self_pairs[i];
        format!(
            "{}/{}",
            self.geometry.links[a].name, self.geometry.links[b].name
        )
    }

    fn clearances(&self, kin: &Kinematics, values: &mut [f64], mut grads: Option<&mut [f64]>) {
        let n_dofs = kin.n_dofs();
        for (i, &(li, lj)) in self.geometry.self_pairs.iter().enumerate() {
            let r = self.closest(kin, i);
            values[i] = r.distance;
            if let Some(g) = grads.as_deref_mut() {
                let row = &mut g[i * n_dofs..(i + 1) * n_dofs];
                row.fill(0.0);
                let (fi, fj) = (self.geometry.links[li].frame, self.geometry.links[lj].frame);
                accumulate_gradient(kin, fi, &r.point1, &r.normal, 1.0, row);
                accumulate_gradient(kin, fj, &r.point2, &r.normal, -1.0, row);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Cylinder;
    use crate::robot::xarm7_gripper;

    fn finite_difference_check(model: &dyn ClearanceModel, q: &[f64]) {
        let chain = xarm7_gripper();
        let kin = chain.fk(q).unwrap();
        let n = model.n_pairs();
        let mut v = vec![0.0; n];
        let mut g = vec![0.0; n * 7];
        model.clearances(&kin, &mut v, Some(&mut g));
        let h = 1e-6;
        for k in 0..7 {
            let (mut qp, mut qm) = (q.to_vec(), q.to_vec());
            qp[k] += h;
            qm[k] -= h;
            let (mut vp, mut vm) = (vec![0.0; n], vec![0.0; n]);
            model.clearances(&chain.fk(&qp).unwrap(), &mut vp, None);
            model.clearances(&chain.fk(&qm).unwrap(), &mut vm, None);
            for i in 0..n {
                let fd = (vp[i] - vm[i]) / (2.0 * h);
                assert!(
                    (fd - g[i * 7 + k]).abs() < 1e-6,
                    "{} dof {k}: fd {fd} vs {}",
                    model.pair_label(i),
                    g[i * 7 + k]
                );
            }
        }
    }

    #[test]
    fn no_self_collision_at_the_home_keyframe() {
        // MuJoCo Menagerie's xArm7 "home" keyframe (xarm7_kinematics.md).
        let chain = xarm7_gripper();
        let selfc = SelfClearance::new(RobotGeometry::xarm7(&chain).unwrap());
        for q in [
            [0.0, -0.247, 0.0, 0.909, 0.0, 1.15644, 0.0],
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        ] {
            let kin = chain.fk(&q).unwrap();
            let mut v = vec![0.0; selfc.n_pairs()];
            selfc.clearances(&kin, &mut v, None);
            for (i, d) in v.iter().enumerate() {
                eprintln!("q = {q:?}: {} {d:.4} m", selfc.pair_label(i));
            }
            if q[3] > 0.5 {
                assert!(v.iter().all(|&d| d > 0.0), "{v:?}");
            }
        }
    }

    #[test]
    fn arm_and_self_gradients_match_central_differences() {
        let chain = xarm7_gripper();
        let geometry = RobotGeometry::xarm7(&chain).unwrap();
        let obstacles = vec![
            Obstacle::Cylinder(Cylinder::new(0.45, 0.1, 0.0, 0.2, 0.036).unwrap()),
            Obstacle::Cylinder(Cylinder::unbounded(0.3, -0.3, 0.05).unwrap()),
        ];
        let arm = ArmClearance::new(geometry.clone(), obstacles).unwrap();
        assert_eq!(arm.n_pairs(), 16);
        assert_eq!(arm.pair_label(15), "xarm_gripper_base_link/obstacle1");
        let q = [0.3, -0.2, 0.1, 1.2, -0.3, 1.0, 0.4];
        finite_difference_check(&arm, &q);
        finite_difference_check(&SelfClearance::new(geometry), &q);
    }
}
