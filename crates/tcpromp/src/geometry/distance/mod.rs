//! Signed distances between a capsule and every obstacle type, a wall, and another capsule.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | a, b, r | `Capsule::{a, b, radius}` | capsule axis segment (world, m) and radius |
//! | p(t) = a + t (b − a) | `point` | point on the capsule axis, t ∈ [0, 1] |
//! | d | `distance` | signed distance (m), negative = penetration depth |
//! | n | `normal` | unit direction in which moving the witness point increases d |
//!
//! The signed distance is `min over t of sdf_obstacle(p(t)) − r`: the Euclidean distance when the
//! shapes are apart, and when they overlap minus the depth of the deepest axis point. That is
//! continuous across contact and never deeper than the penetration depth (the shortest
//! translation that separates the shapes, which e.g. parry's `contact` reports).
//!
//! Every function returns the distance together with its witness point on the capsule *axis* and
//! the unit normal, so that the joint gradient of the distance is `∂d/∂q = nᵀ J(p)` with `J` the
//! positional Jacobian of the witness point on the capsule's frame
//! ([`crate::robot::Kinematics::point_jacobian_into`]). This is the envelope theorem: the distance
//! is a minimum over the axis, so moving the minimiser along the axis changes it only to second
//! order. Where the minimiser is not unique (a segment parallel to a cylinder axis or a wall) the
//! functions pick the middle of the minimising set, which gives the symmetric subgradient.
//!
//! Closed forms are used where they exist (sphere, wall, unbounded cylinder, capsule–capsule, and
//! the side and cap cases of a finite cylinder). For the finite cylinder's rim region and for
//! boxes the distance is the minimum over t of the obstacle's signed distance field at p(t); the
//! signed distance to a convex set is convex along a segment, so [`minimize_convex`] finds the
//! global minimum by a bracketing root search on its derivative, to `T_TOLERANCE` in t (below
//! 1e-12 m for links shorter than 1 km). Degenerate inputs (zero-length segments, segments
//! parallel to an axis, points exactly on an axis or a surface) give finite values and unit
//! normals, never NaN.

use super::shapes::{Capsule, Cuboid, Cylinder, Obstacle, Sphere, Wall};
use nalgebra::Vector3;

mod capsule;
mod cuboid;
mod cylinder;
mod sphere;
mod wall;

pub use capsule::distance_capsule_capsule;
pub use cuboid::distance_capsule_cuboid;
use cylinder::cylinder_below;
pub use cylinder::{
    AxisXy, BeyondSide, CylinderSide, RimSearch, cylinder_beyond_side, distance_capsule_cylinder,
};
pub use sphere::distance_capsule_sphere;
pub use wall::distance_capsule_wall;

/// Squared lengths below this (m²) are treated as zero (a segment shorter than 1e-12 m).
const TINY_SQ: f64 = 1e-24;
/// Lengths below this (m) are treated as zero when a direction is needed.
const TINY: f64 = 1e-12;
/// Bracket width in the segment parameter t at which the convex minimisation stops.
const T_TOLERANCE: f64 = 1e-13;
/// Derivative (m per unit t) below which the convex minimisation stops.
const G_TOLERANCE: f64 = 1e-11;
/// Iteration cap of the convex minimisation (bisection alone needs 44 to reach `T_TOLERANCE`).
const MAX_ITERATIONS: usize = 120;

/// Signed distance between a capsule and an obstacle, with the witness point on the capsule axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleDistance {
    /// Signed distance (m); negative when the shapes overlap (minus the penetration depth).
    pub distance: f64,
    /// Witness point on the capsule axis segment (world, m).
    pub point: Vector3<f64>,
    /// Unit direction in which moving the witness point increases the distance (points away from
    /// the obstacle).
    pub normal: Vector3<f64>,
}

/// Signed distance between two capsules, with a witness point on each axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsulePairDistance {
    /// Signed distance (m); negative when the capsules overlap.
    pub distance: f64,
    /// Witness point on the first capsule's axis (world, m).
    pub point1: Vector3<f64>,
    /// Witness point on the second capsule's axis (world, m).
    pub point2: Vector3<f64>,
    /// Unit direction from the second witness to the first: moving `point1` along it (or
    /// `point2` against it) increases the distance, so `∂d/∂q = nᵀ (J₁(point1) − J₂(point2))`.
    pub normal: Vector3<f64>,
}

/// A unit vector perpendicular to `d` (any one if `d` is zero).
fn any_perpendicular(d: &Vector3<f64>) -> Vector3<f64> {
    let n = d.norm();
    if n <= TINY {
        return Vector3::x();
    }
    let u = d / n;
    // Cross with the world axis least aligned with u: never parallel.
    let helper = if u.x.abs() <= u.y.abs() && u.x.abs() <= u.z.abs() {
        Vector3::x()
    } else if u.y.abs() <= u.z.abs() {
        Vector3::y()
    } else {
        Vector3::z()
    };
    u.cross(&helper).normalize()
}

/// The length of the separation `v` between two closest points and its direction, or
/// `degenerate()` as the direction when the points (nearly) coincide.
fn separation(v: Vector3<f64>, degenerate: impl FnOnce() -> Vector3<f64>) -> (f64, Vector3<f64>) {
    let len = v.norm();
    let normal = if len > TINY { v / len } else { degenerate() };
    (len, normal)
}

/// Parameter t ∈ [0, 1] of the point of segment `a + t d` closest to `p`; 0 for a zero-length
/// segment.
fn closest_param(a: &Vector3<f64>, d: &Vector3<f64>, p: &Vector3<f64>) -> f64 {
    let dd = d.norm_squared();
    if dd <= TINY_SQ {
        0.0
    } else {
        ((p - a).dot(d) / dd).clamp(0.0, 1.0)
    }
}

/// Horizontal unit vector from the axis (`cx`, `cy`) to `p`, and the horizontal distance. On the
/// axis, a horizontal direction perpendicular to the segment direction `d` (x if `d` is vertical).
#[inline(always)]
fn radial(p: &Vector3<f64>, cx: f64, cy: f64, d: &Vector3<f64>) -> (Vector3<f64>, f64) {
    let (vx, vy) = (p.x - cx, p.y - cy);
    let rho = (vx * vx + vy * vy).sqrt();
    if rho > TINY {
        (Vector3::new(vx / rho, vy / rho, 0.0), rho)
    } else {
        let h = (d.x * d.x + d.y * d.y).sqrt();
        if h > TINY {
            (Vector3::new(-d.y / h, d.x / h, 0.0), rho)
        } else {
            (Vector3::x(), rho)
        }
    }
}

/// Signed distance between a capsule and any [`Obstacle`].
pub fn distance_capsule_obstacle(capsule: &Capsule, obstacle: &Obstacle) -> CapsuleDistance {
    match obstacle {
        Obstacle::Cylinder(c) => distance_capsule_cylinder(capsule, c),
        Obstacle::Sphere(s) => distance_capsule_sphere(capsule, s),
        Obstacle::Box(b) => distance_capsule_cuboid(capsule, b),
    }
}

/// [`distance_capsule_obstacle`], or `None` when a cheap lower bound shows the distance is not
/// below `bound` (used for the minimum over a link's capsules). Only the cylinder's rim search is
/// skipped this way; the closed forms are cheaper than any bound.
pub fn distance_capsule_obstacle_below(
    capsule: &Capsule,
    obstacle: &Obstacle,
    bound: f64,
) -> Option<CapsuleDistance> {
    match obstacle {
        Obstacle::Cylinder(c) => cylinder_below(capsule, c, bound),
        _ => Some(distance_capsule_obstacle(capsule, obstacle)),
    }
}

/// Minimises a convex function on [0, 1], given `f(t) → (value, derivative)`, and returns the
/// minimiser.
///
/// The derivative of a convex function is non-decreasing, so its sign brackets the minimiser.
/// Each step is a secant step on the derivative through the last two iterates (superlinear where
/// the function is smooth), replaced by regula falsi on the bracket when it would leave the
/// bracket, and by bisection when two steps have not halved the bracket (kinks, where the
/// derivative jumps). Stops when |f'| ≤ `G_TOLERANCE` (the value is then within about
/// `G_TOLERANCE` of the minimum, t moving at most 1) or the bracket is narrower than
/// `T_TOLERANCE`.
pub fn minimize_convex(f: impl Fn(f64) -> (f64, f64)) -> f64 {
    minimize_convex_on(f, 0.0, 1.0)
}

/// [`minimize_convex`] on [`lo`, `hi`] ⊆ [0, 1] (the caller knows the minimiser lies there).
fn minimize_convex_on(f: impl Fn(f64) -> (f64, f64), lo: f64, hi: f64) -> f64 {
    minimize_convex_keeping(
        |t| {
            let (v, g) = f(t);
            (v, g, ())
        },
        lo,
        hi,
    )
    .0
}

/// [`minimize_convex_on`] for `f(t) → (value, derivative, payload)`: the minimiser (the same
/// iterates, so the same one) and, when `f` was evaluated there, its value and payload (`None`
/// only when the bracket was too narrow to evaluate anything).
#[inline]
fn minimize_convex_keeping<P: Copy>(
    f: impl Fn(f64) -> (f64, f64, P),
    lo: f64,
    hi: f64,
) -> (f64, Option<(f64, P)>) {
    if hi - lo <= T_TOLERANCE {
        return (0.5 * (lo + hi), None);
    }
    let (v0, g0, p0) = f(lo);
    if g0 >= 0.0 {
        return (lo, Some((v0, p0)));
    }
    let (v1, g1, p1) = f(hi);
    if g1 <= 0.0 {
        return (hi, Some((v1, p1)));
    }
    let (mut g_lo, mut v_lo, mut p_lo) = (g0, v0, p0);
    let (mut g_hi, mut v_hi, mut p_hi) = (g1, v1, p1);
    let (mut lo, mut hi) = (lo, hi);
    // The last two iterates, for the secant.
    let (mut t_prev, mut g_prev) = (lo, g0);
    let (mut t_cur, mut g_cur) = (hi, g1);
    let mut width_before = hi - lo;
    for iteration in 0..MAX_ITERATIONS {
        let width = hi - lo;
        if width <= T_TOLERANCE {
            break;
        }
        let bisect = iteration % 2 == 1 && width > 0.5 * width_before;
        if iteration % 2 == 1 {
            width_before = width;
        }
        let mut t = if bisect {
            0.5 * (lo + hi)
        } else {
            t_cur - g_cur * (t_cur - t_prev) / (g_cur - g_prev)
        };
        if !(t > lo && t < hi) {
            t = lo - g_lo * (hi - lo) / (g_hi - g_lo);
            if !(t > lo && t < hi) {
                t = 0.5 * (lo + hi);
            }
        }
        let (v, g, p) = f(t);
        if g.abs() <= G_TOLERANCE {
            return (t, Some((v, p)));
        }
        (t_prev, g_prev, t_cur, g_cur) = (t_cur, g_cur, t, g);
        if g < 0.0 {
            (lo, g_lo, v_lo, p_lo) = (t, g, v, p);
        } else {
            (hi, g_hi, v_hi, p_hi) = (t, g, v, p);
        }
    }
    if v_lo <= v_hi {
        (lo, Some((v_lo, p_lo)))
    } else {
        (hi, Some((v_hi, p_hi)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn cap(a: [f64; 3], b: [f64; 3], r: f64) -> Capsule {
        Capsule {
            a: Vector3::from(a),
            b: Vector3::from(b),
            radius: r,
        }
    }

    #[test]
    fn unbounded_cylinder_matches_the_planar_closed_form() {
        let c = Cylinder {
            x: 0.4,
            y: 0.0,
            z_min: f64::NEG_INFINITY,
            z_max: f64::INFINITY,
            radius: 0.03,
        };
        let k = cap([0.2, 0.1, 0.3], [0.6, 0.1, 0.1], 0.05);
        let r = distance_capsule_cylinder(&k, &c);
        assert!((r.distance - (0.1 - 0.08)).abs() < 1e-15, "{r:?}");
        assert!((r.point.x - 0.4).abs() < 1e-15);
        assert!((r.normal - Vector3::y()).norm() < 1e-15);
    }

    #[test]
    fn degenerate_inputs_give_finite_results() {
        let c = Cylinder {
            x: 0.0,
            y: 0.0,
            z_min: 0.0,
            z_max: 1.0,
            radius: 0.1,
        };
        // Zero-length segment on the axis, vertical segment on the axis, parallel to the axis.
        for k in [
            cap([0.0, 0.0, 0.5], [0.0, 0.0, 0.5], 0.02),
            cap([0.0, 0.0, 0.2], [0.0, 0.0, 0.8], 0.02),
            cap([0.3, 0.0, -0.5], [0.3, 0.0, 2.0], 0.02),
            cap([0.0, 0.0, 1.5], [0.0, 0.0, 2.5], 0.02),
        ] {
            for r in [
                distance_capsule_cylinder(&k, &c),
                distance_capsule_sphere(
                    &k,
                    &Sphere {
                        center: Vector3::new(0.0, 0.0, 0.5),
                        radius: 0.1,
                    },
                ),
                distance_capsule_cuboid(
                    &k,
                    &Cuboid {
                        center: Vector3::new(0.0, 0.0, 0.5),
                        half_extents: Vector3::new(0.1, 0.1, 0.1),
                        rotation: UnitQuaternion::identity(),
                    },
                ),
                distance_capsule_wall(
                    &k,
                    &Wall {
                        normal: Vector3::x(),
                        offset: 0.1,
                    },
                ),
            ] {
                assert!(r.distance.is_finite(), "{k:?} {r:?}");
                assert!((r.normal.norm() - 1.0).abs() < 1e-12, "{k:?} {r:?}");
            }
            let s = distance_capsule_capsule(&k, &k);
            assert!(s.distance.is_finite() && (s.normal.norm() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn minimize_convex_finds_smooth_and_kinked_minima() {
        let t = minimize_convex(|t| ((t - 0.3) * (t - 0.3), 2.0 * (t - 0.3)));
        assert!((t - 0.3).abs() < 1e-12, "{t}");
        let t = minimize_convex(|t| ((t - 0.7).abs(), if t < 0.7 { -1.0 } else { 1.0 }));
        assert!((t - 0.7).abs() < 1e-12, "{t}");
        let t = minimize_convex(|t| (t, 1.0));
        assert!(t.abs() < 1e-15);
    }
}
