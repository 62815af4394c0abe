//! Capsule–cuboid (oriented box): a 1-D convex minimisation along the capsule axis of the box's
//! signed distance.

use super::*;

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
pub(super) fn box_sdf(h: &Vector3<f64>, p: &Vector3<f64>) -> (f64, Vector3<f64>) {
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
