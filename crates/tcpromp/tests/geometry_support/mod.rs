//! What the capsule-distance test files share: random shapes (seeded), parry conversions and
//! the tolerances.
// Each test file compiles this module and uses a part of it.
#![allow(dead_code)]

pub use nalgebra::{UnitQuaternion, Vector3};
pub use parry3d_f64::math::{Pose, Vector};
pub use parry3d_f64::query;
pub use parry3d_f64::shape;
pub use rand::{Rng, SeedableRng};
pub use rand_chacha::ChaCha8Rng;
pub use tcpromp::geometry::{
    Capsule, Cuboid, Cylinder, Sphere, Wall, distance_capsule_capsule, distance_capsule_cuboid,
    distance_capsule_cylinder, distance_capsule_sphere, distance_capsule_wall,
};

/// Agreement with parry's analytic pairs (ball, half-space, capsule–capsule; m).
pub const PARRY_EXACT_TOL: f64 = 1e-9;
/// Agreement with parry's GJK pairs (capsule–capsule, cuboid, cylinder; m). Parry 0.31 runs GJK
/// for these, which stops early: for two capsules whose closest points are two segment ends it
/// returned 0.0723165 m where the exact end-to-end distance is 0.0723040 m (1.2e-5 above).
pub const PARRY_GJK_TOL: f64 = 5e-5;
/// Number of random cases per pair.
pub const CASES: usize = 200;
/// Number of random cases per pair for the (slow) sampled oracle.
pub const ORACLE_CASES: usize = 25;

pub fn v(p: &Vector3<f64>) -> Vector {
    Vector::new(p.x, p.y, p.z)
}

pub fn pose(t: &Vector3<f64>, r: &UnitQuaternion<f64>) -> Pose {
    let q = r.quaternion();
    Pose::from_parts(
        v(t),
        parry3d_f64::math::Rotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// parry's signed distance: `distance` when separated (its GJK distance query), `contact`'s
/// negative depth when overlapping.
pub fn parry_signed(pos1: &Pose, g1: &dyn shape::Shape, pos2: &Pose, g2: &dyn shape::Shape) -> f64 {
    let d = query::distance(pos1, g1, pos2, g2)
        .expect("supported pair")
        .distance;
    if d > 0.0 {
        d
    } else {
        query::contact(pos1, g1, pos2, g2, 0.0)
            .expect("supported pair")
            .map_or(0.0, |c| c.dist)
    }
}

/// Compares with parry: equal when separated. When overlapping, parry returns minus the
/// penetration depth (the shortest translation that separates the shapes), while ours is minus
/// the depth of the deepest axis point (min over the axis of the obstacle's signed distance field,
/// minus r), which is never deeper: both negative, ours ≥ parry's.
pub fn assert_agrees_with_parry(ours: f64, theirs: f64, what: &str) -> f64 {
    if theirs > 0.0 || ours > 0.0 {
        assert!(
            (ours - theirs).abs() < PARRY_GJK_TOL,
            "{what}: {ours} vs {theirs}"
        );
        (ours - theirs).abs()
    } else {
        assert!(
            ours >= theirs - PARRY_GJK_TOL,
            "{what}: {ours} deeper than parry's {theirs}"
        );
        0.0
    }
}

pub fn random_point(rng: &mut ChaCha8Rng, half: f64) -> Vector3<f64> {
    Vector3::new(
        rng.random_range(-half..half),
        rng.random_range(-half..half),
        rng.random_range(-half..half),
    )
}

pub fn random_capsule(rng: &mut ChaCha8Rng) -> Capsule {
    let a = random_point(rng, 0.3);
    // Mix long, short, axis-parallel and zero-length segments.
    let b = match rng.random_range(0..6) {
        0 => a,
        1 => a + Vector3::new(0.0, 0.0, rng.random_range(-0.3..0.3)),
        2 => {
            a + Vector3::new(
                rng.random_range(-0.3..0.3),
                rng.random_range(-0.3..0.3),
                0.0,
            )
        }
        _ => a + random_point(rng, 0.25),
    };
    Capsule {
        a,
        b,
        radius: rng.random_range(0.005..0.08),
    }
}

pub fn identity() -> UnitQuaternion<f64> {
    UnitQuaternion::identity()
}

pub fn parry_capsule(c: &Capsule) -> shape::Capsule {
    shape::Capsule::new(v(&c.a), v(&c.b), c.radius)
}

pub fn random_cylinder(rng: &mut ChaCha8Rng) -> Cylinder {
    let z_min = rng.random_range(-0.3..0.1);
    Cylinder {
        x: rng.random_range(-0.15..0.15),
        y: rng.random_range(-0.15..0.15),
        z_min,
        z_max: z_min + rng.random_range(0.02..0.4),
        radius: rng.random_range(0.01..0.12),
    }
}

pub fn parry_cylinder_distance(c: &Capsule, cyl: &Cylinder) -> f64 {
    // parry's cylinder axis is y; a rotation of +90° about x takes y to z.
    let centre = Vector3::new(cyl.x, cyl.y, 0.5 * (cyl.z_min + cyl.z_max));
    let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    parry_signed(
        &Pose::IDENTITY,
        &parry_capsule(c),
        &pose(&centre, &rot),
        &shape::Cylinder::new(0.5 * (cyl.z_max - cyl.z_min), cyl.radius),
    )
}
