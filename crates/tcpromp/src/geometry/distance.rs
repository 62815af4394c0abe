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

/// Signed distance between a capsule and a sphere (closed form).
pub fn distance_capsule_sphere(capsule: &Capsule, sphere: &Sphere) -> CapsuleDistance {
    let d = capsule.b - capsule.a;
    let t = closest_param(&capsule.a, &d, &sphere.center);
    let point = capsule.a + d * t;
    let v = point - sphere.center;
    let len = v.norm();
    let normal = if len > TINY {
        v / len
    } else {
        any_perpendicular(&d)
    };
    CapsuleDistance {
        distance: len - capsule.radius - sphere.radius,
        point,
        normal,
    }
}

/// Signed distance between a capsule and the forbidden side of a wall (`normal · x > offset`):
/// positive while the whole capsule is on the allowed side, negative by the depth it crosses.
/// The wall normal is expected to be a unit vector ([`Wall::new`] normalises it).
pub fn distance_capsule_wall(capsule: &Capsule, wall: &Wall) -> CapsuleDistance {
    let sa = wall.normal.dot(&capsule.a);
    let sb = wall.normal.dot(&capsule.b);
    let (s, point) = if (sa - sb).abs() <= TINY {
        (sa.max(sb), (capsule.a + capsule.b) * 0.5)
    } else if sa > sb {
        (sa, capsule.a)
    } else {
        (sb, capsule.b)
    };
    CapsuleDistance {
        distance: wall.offset - s - capsule.radius,
        point,
        normal: -wall.normal,
    }
}

/// Signed distance between a capsule and a vertical cylinder, finite or unbounded in z, caps
/// and rim included.
///
/// Unbounded both ways it is the closed form `dist_xy(segment, axis) − r − R`. Finite, the
/// closed form is used when the closest point lies beside the side or above/below a cap;
/// otherwise (the rim, or a segment inside) the exact minimum of the cylinder's signed distance
/// field along the axis is found by [`minimize_convex`].
pub fn distance_capsule_cylinder(capsule: &Capsule, cylinder: &Cylinder) -> CapsuleDistance {
    cylinder_below(capsule, cylinder, f64::INFINITY).expect("every distance is below +inf")
}

/// The side case of [`distance_capsule_cylinder`]: the capsule axis's point nearest the cylinder
/// axis in the xy plane, its horizontal distance from the axis and its cap excess. The radial
/// distance is a lower bound of the cylinder's signed distance field, exact wherever the point
/// is not beyond a cap, and it is minimised at the xy-closest point; so where the point lies
/// within the slab and radially outside, or deeper radially than axially
/// ([`CylinderSide::is_exact_for`]), it is the distance. Callers taking many distances probe
/// every pair first (one square root each, the segment's 1/|d_xy|² shared by all obstacles
/// through [`AxisXy`]), compare the probes' values and build only the winner's normal; only
/// where a probe is not exact they run the full case analysis. [`distance_capsule_cylinder`]
/// goes through the same probe, so both ways give bit-identical results.
#[derive(Debug, Clone, Copy, Default)]
pub struct CylinderSide {
    /// Parameter of the xy-closest axis point.
    t: f64,
    /// The xy-closest axis point (world, m).
    point: Vector3<f64>,
    /// Its horizontal offset from the cylinder axis (m).
    vx: f64,
    vy: f64,
    /// Its horizontal distance from the cylinder axis (m).
    rho_c: f64,
    /// How far it lies beyond the nearer cap (m; negative inside the slab).
    h: f64,
}

/// A capsule axis prepared for [`CylinderSide::probe`]: start, direction and 1/|d_xy|² (0 for
/// a vertical or zero-length segment; the default is a zero-length segment at the origin).
#[derive(Debug, Clone, Copy, Default)]
pub struct AxisXy {
    a: Vector3<f64>,
    d: Vector3<f64>,
    inv_dd: f64,
}

impl AxisXy {
    /// Prepares `capsule`'s axis.
    #[inline(always)]
    pub fn new(capsule: &Capsule) -> AxisXy {
        let d = capsule.b - capsule.a;
        let dd = d.x * d.x + d.y * d.y;
        AxisXy {
            a: capsule.a,
            d,
            inv_dd: if dd <= TINY_SQ { 0.0 } else { 1.0 / dd },
        }
    }
}

impl CylinderSide {
    /// Probes the prepared capsule axis against `cylinder`. The parameter is the xy-closest
    /// one clamped to [0, 1], 0.5 (the middle of the minimising set) for a segment parallel
    /// to the cylinder axis.
    #[inline(always)]
    pub fn probe(axis: &AxisXy, cylinder: &Cylinder) -> CylinderSide {
        let (a, d) = (&axis.a, &axis.d);
        let t = if axis.inv_dd == 0.0 {
            0.5
        } else {
            (((cylinder.x - a.x) * d.x + (cylinder.y - a.y) * d.y) * axis.inv_dd).clamp(0.0, 1.0)
        };
        let point = a + d * t;
        let (vx, vy) = (point.x - cylinder.x, point.y - cylinder.y);
        CylinderSide {
            t,
            point,
            vx,
            vy,
            rho_c: (vx * vx + vy * vy).sqrt(),
            h: cap_excess(cylinder, point.z),
        }
    }

    /// Whether the side closed form is the distance to `cylinder` (the one probed).
    #[inline(always)]
    pub fn is_exact_for(&self, cylinder: &Cylinder) -> bool {
        self.h <= 0.0 && self.rho_c - cylinder.radius >= self.h
    }

    /// The side closed form's distance value for a capsule of `radius` (valid where
    /// [`Self::is_exact_for`] holds).
    #[inline(always)]
    pub fn value(&self, radius: f64, cylinder: &Cylinder) -> f64 {
        (self.rho_c - cylinder.radius) - radius
    }

    /// The side closed form as a distance with witness and normal (valid where
    /// [`Self::is_exact_for`] holds). On the cylinder axis the normal is horizontal and
    /// perpendicular to the segment (x for a vertical one), as the full case analysis chooses.
    #[inline(always)]
    pub fn distance(&self, capsule: &Capsule, cylinder: &Cylinder) -> CapsuleDistance {
        let normal = if self.rho_c > TINY {
            let inv = 1.0 / self.rho_c;
            Vector3::new(self.vx * inv, self.vy * inv, 0.0)
        } else {
            radial(
                &self.point,
                cylinder.x,
                cylinder.y,
                &(capsule.b - capsule.a),
            )
            .0
        };
        CapsuleDistance {
            distance: self.value(capsule.radius, cylinder),
            point: self.point,
            normal,
        }
    }
}

/// [`distance_capsule_cylinder`], or `None` as soon as a lower bound shows the distance is not
/// below `bound` (lets a caller taking the minimum over several capsules skip the rim search).
fn cylinder_below(capsule: &Capsule, cylinder: &Cylinder, bound: f64) -> Option<CapsuleDistance> {
    let side = CylinderSide::probe(&AxisXy::new(capsule), cylinder);
    if side.is_exact_for(cylinder) {
        return Some(side.distance(capsule, cylinder));
    }
    cylinder_beyond_side(capsule, cylinder, &side, bound)
}

/// [`distance_capsule_cylinder`] (or `None` under `bound`, as [`distance_capsule_obstacle_below`])
/// where `side`, the probe of this capsule and cylinder, is not exact: the cap and rim cases.
/// Lets a caller that probed first skip probing again.
pub fn cylinder_beyond_side(
    capsule: &Capsule,
    cylinder: &Cylinder,
    side: &CylinderSide,
    bound: f64,
) -> Option<CapsuleDistance> {
    let a = capsule.a;
    let d = capsule.b - capsule.a;
    let (cx, cy, big_r) = (cylinder.x, cylinder.y, cylinder.radius);
    let (t_side, rho) = (side.t, side.rho_c - big_r);
    // Cap: the cap excess h is also a lower bound, exact where the point is radially inside; it
    // is minimised where z(t) is nearest the slab's middle (the lower end for a cylinder without
    // bottom, the upper end for one without top; anywhere for a horizontal segment).
    let z_mid = match (cylinder.z_min.is_finite(), cylinder.z_max.is_finite()) {
        (true, true) => 0.5 * (cylinder.z_min + cylinder.z_max),
        (false, true) => f64::NEG_INFINITY,
        _ => f64::INFINITY,
    };
    let t_cap = if d.z.abs() <= TINY {
        t_side
    } else {
        ((z_mid - a.z) / d.z).clamp(0.0, 1.0)
    };
    let p_cap = a + d * t_cap;
    let h_cap = cap_excess(cylinder, p_cap.z);
    let (vx, vy) = (p_cap.x - cx, p_cap.y - cy);
    let rho_cap = (vx * vx + vy * vy).sqrt() - big_r;
    if h_cap >= rho_cap && rho_cap <= 0.0 {
        // Radially inside, nearer (or beyond) a cap: the field is h, its gradient ±z.
        let up = p_cap.z - cylinder.z_max >= cylinder.z_min - p_cap.z;
        return Some(CapsuleDistance {
            distance: h_cap - capsule.radius,
            point: p_cap,
            normal: Vector3::z() * if up { 1.0 } else { -1.0 },
        });
    }
    // The field is at least sqrt(ρ⁺² + h⁺²) with ρ, h at their separate minima (or their max when
    // both are negative): skip the search when that already reaches `bound`.
    let (rho_min, h_min) = (rho, h_cap);
    let lower = if rho_min > 0.0 || h_min > 0.0 {
        let (rp, hp) = (rho_min.max(0.0), h_min.max(0.0));
        (rp * rp + hp * hp).sqrt()
    } else {
        rho_min.max(h_min)
    };
    if lower - capsule.radius >= bound {
        return None;
    }
    // The field is non-decreasing in ρ and in h, so it decreases before both of their
    // minimisers and increases after both: its minimiser lies between them (anywhere in [0, 1]
    // when the segment is vertical or horizontal and ρ or h is constant along it).
    let xy_len_sq = d.x * d.x + d.y * d.y;
    let (lo, hi) = if xy_len_sq <= TINY_SQ || d.z.abs() <= TINY {
        (0.0, 1.0)
    } else {
        (t_side.min(t_cap), t_side.max(t_cap))
    };
    let t = minimize_convex_on(
        |t| {
            let (v, g) = cylinder_sdf(cylinder, &(a + d * t), &d);
            (v, g.dot(&d))
        },
        lo,
        hi,
    );
    let point = a + d * t;
    let (value, normal) = cylinder_sdf(cylinder, &point, &d);
    Some(CapsuleDistance {
        distance: value - capsule.radius,
        point,
        normal,
    })
}

/// How far `z` lies beyond the nearer cap (negative inside the slab, −∞ for an unbounded one).
fn cap_excess(cylinder: &Cylinder, z: f64) -> f64 {
    (z - cylinder.z_max).max(cylinder.z_min - z)
}

/// Signed distance field of a vertical cylinder at `p` and its gradient (a unit vector).
/// `d` only breaks the tie of the radial direction for a point on the axis.
fn cylinder_sdf(cylinder: &Cylinder, p: &Vector3<f64>, d: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let (dir, rho_c) = radial(p, cylinder.x, cylinder.y, d);
    let rho = rho_c - cylinder.radius;
    let up = p.z - cylinder.z_max;
    let down = cylinder.z_min - p.z;
    let (h, zdir) = if up >= down { (up, 1.0) } else { (down, -1.0) };
    if rho > 0.0 && h > 0.0 {
        let n = (rho * rho + h * h).sqrt();
        (n, (dir * rho + Vector3::z() * (zdir * h)) / n)
    } else if rho >= h {
        (rho, dir)
    } else {
        (h, Vector3::z() * zdir)
    }
}

/// Signed distance between a capsule and an oriented box: the exact minimum of the box's
/// signed distance field along the capsule axis ([`minimize_convex`]).
pub fn distance_capsule_cuboid(capsule: &Capsule, cuboid: &Cuboid) -> CapsuleDistance {
    let inv = cuboid.rotation.inverse();
    let a = inv * (capsule.a - cuboid.center);
    let d = inv * (capsule.b - capsule.a);
    let h = cuboid.half_extents;
    let t = if d.norm_squared() <= TINY_SQ {
        0.0
    } else {
        minimize_convex(|t| {
            let (v, g) = box_sdf(&h, &(a + d * t));
            (v, g.dot(&d))
        })
    };
    let (value, grad_local) = box_sdf(&h, &(a + d * t));
    CapsuleDistance {
        distance: value - capsule.radius,
        point: capsule.a + (capsule.b - capsule.a) * t,
        normal: cuboid.rotation * grad_local,
    }
}

/// Signed distance field of an axis-aligned box with half extents `h` at `p` (box frame) and its
/// gradient (a unit vector).
fn box_sdf(h: &Vector3<f64>, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let q = p.abs() - h;
    let outside = q.map(|v| v.max(0.0));
    let out_len = outside.norm();
    if out_len > 0.0 {
        let g = outside.component_mul(&p.map(|v| if v < 0.0 { -1.0 } else { 1.0 })) / out_len;
        (out_len, g)
    } else {
        let k = q.imax();
        let mut g = Vector3::zeros();
        g[k] = if p[k] < 0.0 { -1.0 } else { 1.0 };
        (q[k], g)
    }
}

/// Signed distance between two capsules (closest points of two segments, closed form). For
/// parallel overlapping segments the witnesses are the middle of the overlap.
pub fn distance_capsule_capsule(c1: &Capsule, c2: &Capsule) -> CapsulePairDistance {
    let d1 = c1.b - c1.a;
    let d2 = c2.b - c2.a;
    let r = c1.a - c2.a;
    let aa = d1.norm_squared();
    let ee = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t) = if aa <= TINY_SQ && ee <= TINY_SQ {
        (0.0, 0.0)
    } else if aa <= TINY_SQ {
        (0.0, (f / ee).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if ee <= TINY_SQ {
            ((-c / aa).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = aa * ee - b * b;
            let s0 = if denom > 1e-12 * aa * ee {
                ((b * f - c * ee) / denom).clamp(0.0, 1.0)
            } else {
                // Parallel: the middle of the overlap of segment 2's projection with [0, 1].
                let (p0, p1) = (-c / aa, (b - c) / aa);
                let lo = p0.min(p1).max(0.0);
                let hi = p0.max(p1).min(1.0);
                if lo <= hi {
                    0.5 * (lo + hi)
                } else {
                    lo.min(1.0)
                }
            };
            let t0 = (b * s0 + f) / ee;
            if t0 < 0.0 {
                ((-c / aa).clamp(0.0, 1.0), 0.0)
            } else if t0 > 1.0 {
                (((b - c) / aa).clamp(0.0, 1.0), 1.0)
            } else {
                (s0, t0)
            }
        }
    };
    let point1 = c1.a + d1 * s;
    let point2 = c2.a + d2 * t;
    let v = point1 - point2;
    let len = v.norm();
    let normal = if len > TINY {
        v / len
    } else {
        let cross = d1.cross(&d2);
        let cross_len = cross.norm();
        if cross_len > TINY_SQ && cross_len > 1e-9 * d1.norm() * d2.norm() {
            cross.normalize()
        } else if aa > TINY_SQ {
            any_perpendicular(&d1)
        } else {
            any_perpendicular(&d2)
        }
    };
    CapsulePairDistance {
        distance: len - c1.radius - c2.radius,
        point1,
        point2,
        normal,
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
    if hi - lo <= T_TOLERANCE {
        return 0.5 * (lo + hi);
    }
    let (v0, g0) = f(lo);
    if g0 >= 0.0 {
        return lo;
    }
    let (v1, g1) = f(hi);
    if g1 <= 0.0 {
        return hi;
    }
    let (mut g_lo, mut v_lo) = (g0, v0);
    let (mut g_hi, mut v_hi) = (g1, v1);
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
        let (v, g) = f(t);
        if g.abs() <= G_TOLERANCE {
            return t;
        }
        (t_prev, g_prev, t_cur, g_cur) = (t_cur, g_cur, t, g);
        if g < 0.0 {
            (lo, g_lo, v_lo) = (t, g, v);
        } else {
            (hi, g_hi, v_hi) = (t, g, v);
        }
    }
    if v_lo <= v_hi { lo } else { hi }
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
