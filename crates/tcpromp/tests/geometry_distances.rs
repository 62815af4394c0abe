//! Capsule distances against parry3d-f64, where parry supports the pair (the sampled and
//! refined oracles for every pair are in `geometry_distances_oracle.rs`).

mod geometry_support;

use geometry_support::*;

#[test]
fn sphere_matches_parry() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for _ in 0..CASES {
        let c = random_capsule(&mut rng);
        let s = Sphere {
            center: random_point(&mut rng, 0.2),
            radius: rng.random_range(0.01..0.15),
        };
        let ours = distance_capsule_sphere(&c, &s);
        let theirs = parry_signed(
            &Pose::IDENTITY,
            &parry_capsule(&c),
            &pose(&s.center, &identity()),
            &shape::Ball::new(s.radius),
        );
        assert!(
            (ours.distance - theirs).abs() < PARRY_EXACT_TOL,
            "{c:?} {s:?}: {} vs {theirs}",
            ours.distance
        );
    }
}

#[test]
fn capsule_capsule_matches_parry() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut worst: f64 = 0.0;
    for _ in 0..CASES {
        let c1 = random_capsule(&mut rng);
        let c2 = random_capsule(&mut rng);
        let ours = distance_capsule_capsule(&c1, &c2);
        let theirs = parry_signed(
            &Pose::IDENTITY,
            &parry_capsule(&c1),
            &Pose::IDENTITY,
            &parry_capsule(&c2),
        );
        worst = worst.max((ours.distance - theirs).abs());
        // Our witnesses lie on the axes and realise our distance, so the true distance is at most
        // ours: parry (GJK for this pair in 0.31) may only be above it, by its tolerance.
        let gap = (ours.point1 - ours.point2).norm() - c1.radius - c2.radius;
        assert!((gap - ours.distance).abs() < 1e-12);
        assert!(
            ours.distance <= theirs + 1e-12,
            "{c1:?} {c2:?}: {} vs {theirs}",
            ours.distance
        );
        assert!(
            theirs - ours.distance < PARRY_GJK_TOL,
            "{c1:?} {c2:?}: {} vs {theirs}",
            ours.distance
        );
    }
    eprintln!("capsule-capsule vs parry: max |diff| = {worst:.3e} m (parry above ours)");
}

#[test]
fn wall_matches_parry_half_space() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for _ in 0..CASES {
        let c = random_capsule(&mut rng);
        let wall = Wall::new(random_point(&mut rng, 1.0), rng.random_range(-0.2..0.2)).unwrap();
        let ours = distance_capsule_wall(&c, &wall);
        // parry's half-space is {x : n·x ≤ 0}; the forbidden side n·x > offset is the
        // half-space with outward normal −n through offset·n.
        let hs = shape::HalfSpace::new(v(&-wall.normal));
        let theirs = parry_signed(
            &pose(&(wall.normal * wall.offset), &identity()),
            &hs,
            &Pose::IDENTITY,
            &parry_capsule(&c),
        );
        assert!(
            (ours.distance - theirs).abs() < PARRY_EXACT_TOL,
            "{} vs {theirs}",
            ours.distance
        );
    }
}

#[test]
fn cuboid_matches_parry() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut worst: f64 = 0.0;
    for _ in 0..CASES {
        let c = random_capsule(&mut rng);
        let b = Cuboid {
            center: random_point(&mut rng, 0.15),
            half_extents: Vector3::new(
                rng.random_range(0.02..0.2),
                rng.random_range(0.02..0.2),
                rng.random_range(0.02..0.2),
            ),
            rotation: UnitQuaternion::from_scaled_axis(random_point(&mut rng, 2.0)),
        };
        let ours = distance_capsule_cuboid(&c, &b);
        let theirs = parry_signed(
            &Pose::IDENTITY,
            &parry_capsule(&c),
            &pose(&b.center, &b.rotation),
            &shape::Cuboid::new(v(&b.half_extents)),
        );
        worst = worst.max(assert_agrees_with_parry(
            ours.distance,
            theirs,
            &format!("{c:?} {b:?}"),
        ));
    }
    eprintln!("capsule-cuboid vs parry: max |diff| (separated) = {worst:.3e} m");
}

#[test]
fn finite_cylinder_matches_parry() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut worst: f64 = 0.0;
    for _ in 0..CASES {
        let c = random_capsule(&mut rng);
        let cyl = random_cylinder(&mut rng);
        let ours = distance_capsule_cylinder(&c, &cyl);
        let theirs = parry_cylinder_distance(&c, &cyl);
        worst = worst.max(assert_agrees_with_parry(
            ours.distance,
            theirs,
            &format!("{c:?} {cyl:?}"),
        ));
    }
    eprintln!("capsule-cylinder (finite) vs parry: max |diff| (separated) = {worst:.3e} m");
}

#[test]
fn unbounded_cylinder_matches_parry_on_a_tall_cylinder() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let mut worst: f64 = 0.0;
    for _ in 0..CASES {
        let c = random_capsule(&mut rng);
        let mut cyl = random_cylinder(&mut rng);
        let ours = distance_capsule_cylinder(
            &c,
            &Cylinder {
                z_min: f64::NEG_INFINITY,
                z_max: f64::INFINITY,
                ..cyl
            },
        );
        // 20 m tall is unbounded for a capsule within ±0.6 m, as long as the capsule does not
        // reach deeper than the radius (then the finite one's caps could be closer).
        cyl.z_min = -10.0;
        cyl.z_max = 10.0;
        let theirs = parry_cylinder_distance(&c, &cyl);
        worst = worst.max(assert_agrees_with_parry(
            ours.distance,
            theirs,
            &format!("{c:?} {cyl:?}"),
        ));
    }
    eprintln!("capsule-cylinder (unbounded) vs parry: max |diff| (separated) = {worst:.3e} m");
}
