//! Capsule–capsule: the closest points of two segments (self-collision).

use super::*;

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
    let (len, normal) = separation(point1 - point2, || {
        let cross = d1.cross(&d2);
        let cross_len = cross.norm();
        if cross_len > TINY_SQ && cross_len > 1e-9 * d1.norm() * d2.norm() {
            cross.normalize()
        } else if aa > TINY_SQ {
            any_perpendicular(&d1)
        } else {
            any_perpendicular(&d2)
        }
    });
    CapsulePairDistance {
        distance: len - c1.radius - c2.radius,
        point1,
        point2,
        normal,
    }
}
