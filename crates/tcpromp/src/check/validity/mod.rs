//! Fast validity of single configurations and of straight joint-space motions, with the model and
//! the verdicts of the ground-truth check ([`super::check_trajectory`]): the planners' inner loop.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q | `q` | joint positions (rad), length `n_dofs` |
//! | q(s) | | q_a + s (q_b − q_a), s ∈ [0, 1], a straight motion in joint space |
//! | δ | `resolution_rad` | largest change of any joint between two checked configurations |
//! | margin | `CheckSettings::clearance_margin_m` | required obstacle clearance (m) |
//!
//! A configuration is valid exactly when the ground-truth check finds nothing at it: every joint
//! within its limits, the wall points on the allowed side, every link capsule (the base included)
//! at least the margin from every obstacle, every self-collision pair apart. The difference is
//! speed: the tests run cheapest first (limits, walls, obstacles, self-collision), each pair is
//! culled first by the links' bounding spheres (squared distances, no square root), then by the
//! capsules' (a link's capsules are moved into the world only when its sphere is not clear), and
//! the first violation ends the test. The static
//! links (the base) are tested once, when the checker is built. A motion is tested at
//! ⌈max_k |q_b,k − q_a,k| / δ⌉ equal intervals in bisection order (midpoint first), so a colliding
//! motion is usually rejected after a few configurations.

use super::{CheckScene, CheckSettings, WallPoints};
use crate::geometry::distance::distance_capsule_obstacle_below;
use crate::geometry::robot_geometry::MAX_CAPSULES_PER_LINK;
use crate::geometry::{Capsule, Obstacle, Wall, distance_capsule_capsule, distance_capsule_wall};
use crate::robot::{Chain, Kinematics};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use std::fmt;

/// The first thing found wrong with a configuration.
#[derive(Debug, Clone, PartialEq)]
pub enum Violation {
    /// A joint beyond its limits (or NaN).
    JointLimit {
        /// Joint name.
        joint: String,
        /// Its position (rad or m).
        position: f64,
    },
    /// A wall point on the forbidden side of a wall.
    Wall {
        /// Wall index.
        wall: usize,
        /// "tool" or a link name.
        part: String,
    },
    /// A link closer to an obstacle than the margin.
    Obstacle {
        /// Link name.
        link: String,
        /// Obstacle index.
        obstacle: usize,
        /// The capsule's signed clearance (m).
        clearance_m: f64,
    },
    /// Two links of a self-collision pair overlap.
    SelfCollision {
        /// First link name.
        link_a: String,
        /// Second link name.
        link_b: String,
    },
}

impl fmt::Display for Violation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Violation::JointLimit { joint, position } => {
                write!(f, "joint {joint} at {position:.4} is outside its limits")
            }
            Violation::Wall { wall, part } => write!(f, "{part} beyond wall {wall}"),
            Violation::Obstacle {
                link,
                obstacle,
                clearance_m,
            } => write!(
                f,
                "{link} clearance {clearance_m:.4} m to obstacle {obstacle} is below the margin"
            ),
            Violation::SelfCollision { link_a, link_b } => {
                write!(f, "self-collision {link_a}/{link_b}")
            }
        }
    }
}

/// One link's capsules in its own frame, with bounding spheres.
#[derive(Debug, Clone)]
struct LinkCapsules {
    name: String,
    frame: usize,
    moves: bool,
    n: usize,
    local: [Capsule; MAX_CAPSULES_PER_LINK],
    /// Each capsule's bounding sphere radius (half length + radius).
    rho: [f64; MAX_CAPSULES_PER_LINK],
    /// Centre (link frame) and radius of a sphere enclosing all the link's capsules.
    center: Vector3<f64>,
    radius: f64,
}

impl LinkCapsules {
    fn new(name: &str, frame: usize, moves: bool, capsules: &[Capsule]) -> Self {
        let mut local = [placeholder(); MAX_CAPSULES_PER_LINK];
        local[..capsules.len()].copy_from_slice(capsules);
        let mut rho = [0.0; MAX_CAPSULES_PER_LINK];
        for (r, c) in rho.iter_mut().zip(capsules) {
            *r = 0.5 * (c.b - c.a).norm() + c.radius;
        }
        let center = capsules
            .iter()
            .map(|c| c.a + c.b)
            .fold(Vector3::zeros(), |s, v| s + v)
            / (2.0 * capsules.len().max(1) as f64);
        // A capsule lies in the ball around `center` reaching its farther end plus its radius.
        let radius = capsules
            .iter()
            .map(|c| (c.a - center).norm().max((c.b - center).norm()) + c.radius)
            .fold(0.0, f64::max);
        LinkCapsules {
            name: name.to_string(),
            frame,
            moves,
            n: capsules.len(),
            local,
            rho,
            center,
            radius,
        }
    }
}

/// One link placed in the world at the current configuration; its capsules are moved only when
/// a bounding sphere test needs them.
#[derive(Debug, Clone, Copy)]
struct Placed {
    rot: Matrix3<f64>,
    t: Vector3<f64>,
    center: Vector3<f64>,
    ready: bool,
    caps: [Capsule; MAX_CAPSULES_PER_LINK],
}

fn placeholder() -> Capsule {
    Capsule {
        a: Vector3::zeros(),
        b: Vector3::zeros(),
        radius: 0.0,
    }
}

/// Whether a sphere (centre `m`, radius `rho`) is at least `margin` from the obstacle: then so is
/// everything inside it. `false` means "not known", never "closer".
fn sphere_clear_of(m: &Vector3<f64>, rho: f64, obstacle: &Obstacle, margin: f64) -> bool {
    let reach = rho + margin;
    match obstacle {
        Obstacle::Cylinder(cy) => {
            let (dx, dy) = (m.x - cy.x, m.y - cy.y);
            let r = cy.radius + reach;
            dx * dx + dy * dy >= r * r || m.z - cy.z_max >= reach || cy.z_min - m.z >= reach
        }
        Obstacle::Sphere(s) => {
            let r = s.radius + reach;
            (m - s.center).norm_squared() >= r * r
        }
        Obstacle::Box(b) => {
            let r = b.half_extents.norm() + reach;
            (m - b.center).norm_squared() >= r * r
        }
    }
}

/// Early-exit validity tests of configurations and motions for one scene (see the module doc).
/// Holds its own forward-kinematics buffer: use one checker per thread (it is `Clone`).
#[derive(Debug, Clone)]
pub struct ValidityChecker {
    chain: Chain,
    links: Vec<LinkCapsules>,
    obstacles: Vec<Obstacle>,
    walls: Vec<Wall>,
    self_pairs: Vec<(usize, usize)>,
    margin: f64,
    wall_points: WallPoints,
    static_violation: Option<Violation>,
    kin: Kinematics,
    world: Vec<Placed>,
    n_checks: u64,
}

impl ValidityChecker {
    /// A checker for `scene` with the obstacle margin and wall points of `settings` (the
    /// sub-step count and the endpoint tolerance concern trajectories, not configurations).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a geometry made for another chain, an invalid obstacle or wall,
    /// or a margin that is negative or not finite.
    pub fn new(scene: &CheckScene, settings: &CheckSettings) -> Result<Self> {
        let chain = scene.chain;
        let geometry = scene.geometry;
        if geometry.n_dofs != chain.n_dofs() {
            return Err(Error::invalid(
                "robot geometry",
                format!(
                    "made for a chain with {} dofs, the chain has {}",
                    geometry.n_dofs,
                    chain.n_dofs()
                ),
            ));
        }
        if !(settings.clearance_margin_m.is_finite() && settings.clearance_margin_m >= 0.0) {
            return Err(Error::invalid(
                "check settings",
                "the clearance margin must be finite and ≥ 0 (m)",
            ));
        }
        super::validate_obstacles_and_walls(scene.obstacles, scene.walls)?;
        let mut links = Vec::with_capacity(geometry.links.len());
        for l in &geometry.links {
            if l.frame >= chain.n_frames() || l.capsules.len() > MAX_CAPSULES_PER_LINK {
                return Err(Error::invalid(
                    "robot geometry",
                    format!("link {} does not fit the chain {}", l.name, chain.name()),
                ));
            }
            links.push(LinkCapsules::new(&l.name, l.frame, l.moves, &l.capsules));
        }
        let kin = Kinematics::new(chain);
        let placed = Placed {
            rot: Matrix3::identity(),
            t: Vector3::zeros(),
            center: Vector3::zeros(),
            ready: false,
            caps: [placeholder(); MAX_CAPSULES_PER_LINK],
        };
        let mut checker = ValidityChecker {
            chain: chain.clone(),
            world: vec![placed; links.len()],
            links,
            obstacles: scene.obstacles.to_vec(),
            walls: scene.walls.to_vec(),
            self_pairs: geometry.self_pairs.clone(),
            margin: settings.clearance_margin_m,
            wall_points: settings.wall_points,
            static_violation: None,
            kin,
            n_checks: 0,
        };
        // Static links do not move: their obstacle test holds for every configuration.
        let home = chain.home().to_vec();
        chain.fk_into(&home, &mut checker.kin);
        checker.place_links();
        let fixed: Vec<usize> = (0..checker.links.len())
            .filter(|&l| !checker.links[l].moves)
            .collect();
        checker.static_violation = fixed
            .into_iter()
            .find_map(|l| checker.link_obstacle_violation(l));
        Ok(checker)
    }

    /// The chain.
    pub fn chain(&self) -> &Chain {
        &self.chain
    }

    /// Configurations tested so far (by every call of this checker).
    pub fn n_checks(&self) -> u64 {
        self.n_checks
    }

    /// The violation of a static link (the base in an obstacle), which makes every configuration
    /// invalid.
    pub fn static_violation(&self) -> Option<&Violation> {
        self.static_violation.as_ref()
    }

    /// Link poses and bounding sphere centres from the current kinematics; capsules not yet.
    fn place_links(&mut self) {
        for (p, link) in self.world.iter_mut().zip(&self.links) {
            let pose = &self.kin.frames[link.frame];
            p.rot = *pose.rotation.to_rotation_matrix().matrix();
            p.t = pose.translation.vector;
            p.center = p.rot * link.center + p.t;
            p.ready = false;
        }
    }

    /// Link `l`'s capsules in the world (moved on first use after [`Self::place_links`]).
    fn capsules(&mut self, l: usize) -> [Capsule; MAX_CAPSULES_PER_LINK] {
        let p = &mut self.world[l];
        if !p.ready {
            let link = &self.links[l];
            for (o, c) in p.caps.iter_mut().zip(&link.local[..link.n]) {
                *o = Capsule {
                    a: p.rot * c.a + p.t,
                    b: p.rot * c.b + p.t,
                    radius: c.radius,
                };
            }
            p.ready = true;
        }
        p.caps
    }

    fn link_obstacle_violation(&mut self, l: usize) -> Option<Violation> {
        let n = self.links[l].n;
        let mut caps = None;
        for m in 0..self.obstacles.len() {
            let obstacle = &self.obstacles[m];
            let (center, radius) = (self.world[l].center, self.links[l].radius);
            if sphere_clear_of(&center, radius, obstacle, self.margin) {
                continue;
            }
            let caps = *caps.get_or_insert_with(|| self.capsules(l));
            let obstacle = &self.obstacles[m];
            for (c, &rho) in caps[..n].iter().zip(&self.links[l].rho) {
                if sphere_clear_of(&((c.a + c.b) * 0.5), rho, obstacle, self.margin) {
                    continue;
                }
                if let Some(r) = distance_capsule_obstacle_below(c, obstacle, self.margin) {
                    if r.distance.is_nan() || r.distance < self.margin {
                        return Some(Violation::Obstacle {
                            link: self.links[l].name.clone(),
                            obstacle: m,
                            clearance_m: r.distance,
                        });
                    }
                }
            }
        }
        None
    }

    fn self_pair_violation(&mut self, i: usize, j: usize) -> Option<Violation> {
        let reach = self.links[i].radius + self.links[j].radius;
        if (self.world[i].center - self.world[j].center).norm_squared() >= reach * reach {
            return None;
        }
        let (ci, cj) = (self.capsules(i), self.capsules(j));
        let (li, lj) = (&self.links[i], &self.links[j]);
        for (a, ra) in ci[..li.n].iter().zip(&li.rho) {
            let ma = (a.a + a.b) * 0.5;
            for (b, rb) in cj[..lj.n].iter().zip(&lj.rho) {
                let gap = ra + rb;
                if (ma - (b.a + b.b) * 0.5).norm_squared() >= gap * gap {
                    continue;
                }
                let d = distance_capsule_capsule(a, b).distance;
                if d.is_nan() || d < 0.0 {
                    return Some(Violation::SelfCollision {
                        link_a: li.name.clone(),
                        link_b: lj.name.clone(),
                    });
                }
            }
        }
        None
    }

    /// The first violation found at `q`, or `None` when `q` is valid (the ground-truth check's
    /// verdict at one configuration).
    ///
    /// # Panics
    /// When `q` does not have `n_dofs` values (a programming error).
    pub fn first_violation(&mut self, q: &[f64]) -> Option<Violation> {
        assert_eq!(
            q.len(),
            self.chain.n_dofs(),
            "ValidityChecker: wrong q length"
        );
        self.n_checks += 1;
        if let Some(v) = &self.static_violation {
            return Some(v.clone());
        }
        for (k, (&qk, &(lo, hi))) in q.iter().zip(self.chain.limits()).enumerate() {
            let excess = (lo - qk).max(qk - hi);
            if excess.is_nan() || excess > 0.0 {
                return Some(Violation::JointLimit {
                    joint: self.chain.dof_names()[k].to_string(),
                    position: qk,
                });
            }
        }
        self.chain.fk_into(q, &mut self.kin);
        let tool = self.kin.tool().translation.vector;
        for (w, wall) in self.walls.iter().enumerate() {
            let c = wall.clearance_of_point(&tool);
            if c.is_nan() || c < 0.0 {
                return Some(Violation::Wall {
                    wall: w,
                    part: "tool".into(),
                });
            }
        }
        self.place_links();
        if self.wall_points == WallPoints::AllCapsules {
            for w in 0..self.walls.len() {
                for l in 0..self.links.len() {
                    if !self.links[l].moves {
                        continue;
                    }
                    let caps = self.capsules(l);
                    for c in &caps[..self.links[l].n] {
                        let d = distance_capsule_wall(c, &self.walls[w]).distance;
                        if d.is_nan() || d < 0.0 {
                            return Some(Violation::Wall {
                                wall: w,
                                part: self.links[l].name.clone(),
                            });
                        }
                    }
                }
            }
        }
        for l in 0..self.links.len() {
            if self.links[l].moves {
                if let Some(v) = self.link_obstacle_violation(l) {
                    return Some(v);
                }
            }
        }
        for p in 0..self.self_pairs.len() {
            let (i, j) = self.self_pairs[p];
            if let Some(v) = self.self_pair_violation(i, j) {
                return Some(v);
            }
        }
        None
    }

    /// Whether `q` is valid (see [`ValidityChecker::first_violation`]).
    ///
    /// # Panics
    /// When `q` does not have `n_dofs` values.
    pub fn is_valid(&mut self, q: &[f64]) -> bool {
        self.first_violation(q).is_none()
    }

    /// Number of intervals a motion from `a` to `b` is tested at: ⌈max_k |b_k − a_k| / δ⌉ (≥ 1).
    pub fn n_intervals(a: &[f64], b: &[f64], resolution_rad: f64) -> usize {
        let span = a
            .iter()
            .zip(b)
            .map(|(x, y)| (y - x).abs())
            .fold(0.0, f64::max);
        ((span / resolution_rad).ceil() as usize).max(1)
    }

    /// The first invalid configuration on the straight motion from `a` (assumed valid, not
    /// tested) to `b` (tested), at resolution `resolution_rad`: `Some((s, violation))` with
    /// q(s) the configuration found, or `None` when every tested configuration is valid. The
    /// configurations are tested in bisection order, so `s` is *a* colliding point, not
    /// necessarily the first along the motion.
    ///
    /// # Panics
    /// When `a` or `b` has the wrong length or `resolution_rad` is not positive.
    pub fn motion_violation(
        &mut self,
        a: &[f64],
        b: &[f64],
        resolution_rad: f64,
    ) -> Option<(f64, Violation)> {
        assert!(resolution_rad > 0.0, "resolution must be positive");
        let n = Self::n_intervals(a, b, resolution_rad);
        self.motion_violation_intervals(a, b, n)
    }

    /// [`ValidityChecker::motion_violation`] at `n` equal intervals (q(j/n), j = 1..=n, are
    /// tested): lets a caller test exactly the configurations the ground-truth check will
    /// sample, e.g. `n` = sub-steps × output steps of the motion.
    ///
    /// # Panics
    /// When `a` or `b` has the wrong length or `n` is 0.
    pub fn motion_violation_intervals(
        &mut self,
        a: &[f64],
        b: &[f64],
        n: usize,
    ) -> Option<(f64, Violation)> {
        assert!(n > 0, "a motion needs at least one interval");
        assert_eq!(
            a.len(),
            b.len(),
            "ValidityChecker: motion ends differ in length"
        );
        let mut q = vec![0.0; a.len()];
        let mut eval = |this: &mut Self, j: usize| {
            let s = j as f64 / n as f64;
            for ((qk, x), y) in q.iter_mut().zip(a).zip(b) {
                *qk = x + s * (y - x);
            }
            if j == n {
                q.copy_from_slice(b);
            }
            this.first_violation(&q).map(|v| (s, v))
        };
        if let Some(v) = eval(self, n) {
            return Some(v);
        }
        // Bisection order over 1..n: odd multiples of the largest power of two first.
        let mut stride = n.next_power_of_two();
        while stride >= 1 {
            let mut j = stride;
            while j < n {
                if (j / stride) % 2 == 1 {
                    if let Some(v) = eval(self, j) {
                        return Some(v);
                    }
                }
                j += stride;
            }
            stride /= 2;
        }
        None
    }

    /// Whether the straight motion from `a` to `b` is valid at resolution `resolution_rad`
    /// (see [`ValidityChecker::motion_violation`]).
    ///
    /// # Panics
    /// As [`ValidityChecker::motion_violation`].
    pub fn is_motion_valid(&mut self, a: &[f64], b: &[f64], resolution_rad: f64) -> bool {
        self.motion_violation(a, b, resolution_rad).is_none()
    }
}

#[cfg(test)]
mod tests;
