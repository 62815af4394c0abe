//! Capsule–cylinder: a 1-D convex minimisation along the capsule axis of the cylinder's
//! signed distance, with the side/cap cases and the early-exit bounds the planners use.

use super::*;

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
pub(super) fn cylinder_below(
    capsule: &Capsule,
    cylinder: &Cylinder,
    bound: f64,
) -> Option<CapsuleDistance> {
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
    match BeyondSide::prepare(capsule, cylinder, side) {
        BeyondSide::Cap(r) => Some(r),
        BeyondSide::Rim(search) => {
            if search.lower_bound(capsule.radius) >= bound {
                None
            } else {
                Some(search.run(capsule.radius, cylinder))
            }
        }
    }
}

/// The cap and rim cases of [`distance_capsule_cylinder`] split at the point where the rim
/// search would start ([`cylinder_beyond_side`] is `prepare`, then `run` unless the bound
/// exceeds the limit): lets a caller taking the minimum over several capsules collect every
/// capsule's lower bound first and run the searches nearest first.
#[derive(Debug, Clone, Copy)]
pub enum BeyondSide {
    /// Radially inside, nearer (or beyond) a cap: the distance in closed form.
    Cap(CapsuleDistance),
    /// The rim (or a segment inside): the search still to run, with its lower bound.
    Rim(RimSearch),
}

/// A prepared rim search of [`BeyondSide::Rim`]: the capsule axis, the field's lower bound
/// and the bracket of the minimiser.
#[derive(Debug, Clone, Copy)]
pub struct RimSearch {
    a: Vector3<f64>,
    d: Vector3<f64>,
    /// sqrt(ρ⁺² + h⁺²) at the separate minima of ρ and h (or their max when both are negative).
    lower: f64,
    lo: f64,
    hi: f64,
}

impl BeyondSide {
    /// The cap case, or the rim search's lower bound and bracket, of `capsule` against
    /// `cylinder` where `side` (their probe) is not exact.
    #[inline]
    pub fn prepare(capsule: &Capsule, cylinder: &Cylinder, side: &CylinderSide) -> BeyondSide {
        let a = capsule.a;
        let d = capsule.b - capsule.a;
        let (cx, cy, big_r) = (cylinder.x, cylinder.y, cylinder.radius);
        let (t_side, rho) = (side.t, side.rho_c - big_r);
        // Cap: the cap excess h is also a lower bound, exact where the point is radially inside;
        // it is minimised where z(t) is nearest the slab's middle (the lower end for a cylinder
        // without bottom, the upper end for one without top; anywhere for a horizontal segment).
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
            return BeyondSide::Cap(CapsuleDistance {
                distance: h_cap - capsule.radius,
                point: p_cap,
                normal: Vector3::z() * if up { 1.0 } else { -1.0 },
            });
        }
        // The field is at least sqrt(ρ⁺² + h⁺²) with ρ, h at their separate minima (or their max
        // when both are negative).
        let (rho_min, h_min) = (rho, h_cap);
        let lower = if rho_min > 0.0 || h_min > 0.0 {
            let (rp, hp) = (rho_min.max(0.0), h_min.max(0.0));
            (rp * rp + hp * hp).sqrt()
        } else {
            rho_min.max(h_min)
        };
        // The field is non-decreasing in ρ and in h, so it decreases before both of their
        // minimisers and increases after both: its minimiser lies between them (anywhere in
        // [0, 1] when the segment is vertical or horizontal and ρ or h is constant along it).
        let xy_len_sq = d.x * d.x + d.y * d.y;
        let (lo, hi) = if xy_len_sq <= TINY_SQ || d.z.abs() <= TINY {
            (0.0, 1.0)
        } else {
            (t_side.min(t_cap), t_side.max(t_cap))
        };
        BeyondSide::Rim(RimSearch {
            a,
            d,
            lower,
            lo,
            hi,
        })
    }
}

impl RimSearch {
    /// A lower bound of the distance for a capsule of `radius` (m).
    #[inline(always)]
    pub fn lower_bound(&self, radius: f64) -> f64 {
        self.lower - radius
    }

    /// The exact minimum of the cylinder's signed distance field along the axis
    /// ([`minimize_convex`]), minus `radius`, with its witness and normal. The field's value and
    /// gradient at the minimiser are those the search evaluated there (computed again only
    /// when the bracket was too narrow to evaluate), so the result is bit for bit that of
    /// evaluating the field (`cylinder_sdf`) at the minimiser.
    #[inline]
    pub fn run(&self, radius: f64, cylinder: &Cylinder) -> CapsuleDistance {
        let (a, d) = (self.a, self.d);
        let (t, at_t) = minimize_convex_keeping(
            |t| {
                let (v, g) = cylinder_sdf(cylinder, &(a + d * t), &d);
                (v, g.dot(&d), g)
            },
            self.lo,
            self.hi,
        );
        let point = a + d * t;
        let (value, normal) = match at_t {
            Some(kept) => kept,
            None => cylinder_sdf(cylinder, &point, &d),
        };
        CapsuleDistance {
            distance: value - radius,
            point,
            normal,
        }
    }
}

/// How far `z` lies beyond the nearer cap (negative inside the slab, −∞ for an unbounded one).
pub(super) fn cap_excess(cylinder: &Cylinder, z: f64) -> f64 {
    (z - cylinder.z_max).max(cylinder.z_min - z)
}

/// Signed distance field of a vertical cylinder at `p` and its gradient (a unit vector).
/// `d` only breaks the tie of the radial direction for a point on the axis.
#[inline(always)]
pub(super) fn cylinder_sdf(
    cylinder: &Cylinder,
    p: &Vector3<f64>,
    d: &Vector3<f64>,
) -> (f64, Vector3<f64>) {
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
