//! Capsule–wall (half-space): the deeper axis end against the plane.

use super::*;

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
