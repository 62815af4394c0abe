//! Capsule–sphere: the sphere's centre against the capsule's axis segment.

use super::*;

/// Signed distance between a capsule and a sphere (closed form).
pub fn distance_capsule_sphere(capsule: &Capsule, sphere: &Sphere) -> CapsuleDistance {
    let d = capsule.b - capsule.a;
    let t = closest_param(&capsule.a, &d, &sphere.center);
    let point = capsule.a + d * t;
    let (len, normal) = separation(point - sphere.center, || any_perpendicular(&d));
    CapsuleDistance {
        distance: len - capsule.radius - sphere.radius,
        point,
        normal,
    }
}
