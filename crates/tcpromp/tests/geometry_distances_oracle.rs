//! Capsule distances against a brute-force sampled oracle (every pair, penetration included)
//! and a refined oracle (exact point distances written here, dense axis samples and golden
//! refinement).
//!
//! The sampled oracle samples the capsule axis densely and, for each sample, the obstacle's
//! surface densely; the signed distance of a sample is ± its distance to the nearest surface
//! sample, the sign from an analytic inside test. It shares no code with the library.

mod geometry_support;

use geometry_support::*;

// ---- brute-force sampled oracle -------------------------------------------------------------

/// Axis samples of the oracle.
const AXIS_SAMPLES: usize = 400;

/// Signed distance of capsule `c` given a point oracle: min over axis samples, minus r.
fn oracle(c: &Capsule, point_sdf: impl Fn(&Vector3<f64>) -> f64) -> f64 {
    (0..=AXIS_SAMPLES)
        .map(|i| point_sdf(&(c.a + (c.b - c.a) * (i as f64 / AXIS_SAMPLES as f64))))
        .fold(f64::INFINITY, f64::min)
        - c.radius
}

/// ± distance to the nearest of `surface`, negative when `inside`.
fn sampled_sdf(p: &Vector3<f64>, surface: &[Vector3<f64>], inside: bool) -> f64 {
    let d = surface
        .iter()
        .map(|s| (s - p).norm_squared())
        .fold(f64::INFINITY, f64::min)
        .sqrt();
    if inside { -d } else { d }
}

/// Surface samples of a finite vertical cylinder with spacing about `h`.
fn cylinder_surface(cyl: &Cylinder, h: f64) -> Vec<Vector3<f64>> {
    let mut s = Vec::new();
    let n_ang = ((std::f64::consts::TAU * cyl.radius / h).ceil() as usize).max(8);
    let n_z = ((cyl.z_max - cyl.z_min) / h).ceil() as usize;
    let n_r = (cyl.radius / h).ceil() as usize;
    for i in 0..n_ang {
        let ang = std::f64::consts::TAU * i as f64 / n_ang as f64;
        let (cs, sn) = (ang.cos(), ang.sin());
        for k in 0..=n_z {
            let z = cyl.z_min + (cyl.z_max - cyl.z_min) * k as f64 / n_z as f64;
            s.push(Vector3::new(
                cyl.x + cyl.radius * cs,
                cyl.y + cyl.radius * sn,
                z,
            ));
        }
        for k in 0..=n_r {
            let r = cyl.radius * k as f64 / n_r as f64;
            for z in [cyl.z_min, cyl.z_max] {
                s.push(Vector3::new(cyl.x + r * cs, cyl.y + r * sn, z));
            }
        }
    }
    s
}

/// Surface samples of an oriented box with spacing about `h`.
fn box_surface(b: &Cuboid, h: f64) -> Vec<Vector3<f64>> {
    let e = b.half_extents;
    let n = e.map(|x| ((2.0 * x / h).ceil() as usize).max(1));
    let mut s = Vec::new();
    for i in 0..=n.x {
        for j in 0..=n.y {
            for k in 0..=n.z {
                let on_face = i == 0 || i == n.x || j == 0 || j == n.y || k == 0 || k == n.z;
                if on_face {
                    let local = Vector3::new(
                        -e.x + 2.0 * e.x * i as f64 / n.x as f64,
                        -e.y + 2.0 * e.y * j as f64 / n.y as f64,
                        -e.z + 2.0 * e.z * k as f64 / n.z as f64,
                    );
                    s.push(b.center + b.rotation * local);
                }
            }
        }
    }
    s
}

/// Oracle resolution: surface spacing (m); the oracle errs by at most about half the diagonal of
/// a surface cell plus half an axis step.
const SURFACE_SPACING: f64 = 0.002;

fn oracle_tolerance(c: &Capsule) -> f64 {
    SURFACE_SPACING + 0.5 * (c.b - c.a).norm() / AXIS_SAMPLES as f64 + 1e-9
}

/// An oriented box: centre within ±0.1 m, half extents 0.02–0.12 m, any rotation.
fn random_cuboid(rng: &mut ChaCha8Rng) -> Cuboid {
    Cuboid {
        center: random_point(rng, 0.1),
        half_extents: Vector3::new(
            rng.random_range(0.02..0.12),
            rng.random_range(0.02..0.12),
            rng.random_range(0.02..0.12),
        ),
        rotation: UnitQuaternion::from_scaled_axis(random_point(rng, 2.0)),
    }
}

/// Draws `ORACLE_CASES` seeded capsules, each with a shape from `draw`, and asserts that `ours`
/// (the library's signed distance) is within `oracle_tolerance` of the sampled oracle built from
/// the shape's surface samples and inside test, and that some case penetrates.
fn assert_matches_sampled_oracle<S: std::fmt::Debug>(
    what: &str,
    seed: u64,
    draw: impl Fn(&mut ChaCha8Rng) -> S,
    surface: impl Fn(&S) -> Vec<Vector3<f64>>,
    inside: impl Fn(&S, &Vector3<f64>) -> bool,
    ours: impl Fn(&Capsule, &S) -> f64,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut worst: f64 = 0.0;
    let mut penetrating = 0;
    for _ in 0..ORACLE_CASES {
        let c = random_capsule(&mut rng);
        let shape = draw(&mut rng);
        let samples = surface(&shape);
        let o = oracle(&c, |p| sampled_sdf(p, &samples, inside(&shape, p)));
        let d = ours(&c, &shape);
        penetrating += usize::from(o < 0.0);
        worst = worst.max((d - o).abs());
        assert!(
            (d - o).abs() < oracle_tolerance(&c),
            "{c:?} {shape:?}: {d} vs {o}"
        );
    }
    eprintln!("{what} vs oracle: max |diff| = {worst:.3e} m, {penetrating} penetrating cases");
    assert!(penetrating > 0, "no penetration case was drawn");
}

#[test]
fn finite_cylinder_matches_the_sampled_oracle() {
    assert_matches_sampled_oracle(
        "capsule-cylinder",
        7,
        random_cylinder,
        |cyl| cylinder_surface(cyl, SURFACE_SPACING),
        |cyl, p| {
            (p.x - cyl.x).hypot(p.y - cyl.y) < cyl.radius && p.z > cyl.z_min && p.z < cyl.z_max
        },
        |c, cyl| distance_capsule_cylinder(c, cyl).distance,
    );
}

#[test]
fn cuboid_matches_the_sampled_oracle() {
    assert_matches_sampled_oracle(
        "capsule-cuboid",
        8,
        random_cuboid,
        |b| box_surface(b, SURFACE_SPACING),
        |b, p| {
            let l = b.rotation.inverse() * (p - b.center);
            (0..3).all(|k| l[k].abs() < b.half_extents[k])
        },
        |c, b| distance_capsule_cuboid(c, b).distance,
    );
}

#[test]
fn sphere_wall_capsule_and_unbounded_cylinder_match_the_sampled_oracle() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut worst: [f64; 4] = [0.0; 4];
    for _ in 0..ORACLE_CASES {
        let c = random_capsule(&mut rng);
        // Sphere: the point oracle is the exact |p − centre| − R (no surface sampling needed).
        let s = Sphere {
            center: random_point(&mut rng, 0.2),
            radius: rng.random_range(0.01..0.15),
        };
        let o = oracle(&c, |p| (p - s.center).norm() - s.radius);
        worst[0] = worst[0].max((distance_capsule_sphere(&c, &s).distance - o).abs());
        // Wall: the point oracle is offset − n·p.
        let w = Wall::new(random_point(&mut rng, 1.0), rng.random_range(-0.2..0.2)).unwrap();
        let o = oracle(&c, |p| w.offset - w.normal.dot(p));
        worst[1] = worst[1].max((distance_capsule_wall(&c, &w).distance - o).abs());
        // Capsule: the point oracle samples the second axis too.
        let c2 = random_capsule(&mut rng);
        let o = oracle(&c, |p| {
            (0..=AXIS_SAMPLES)
                .map(|i| (c2.a + (c2.b - c2.a) * (i as f64 / AXIS_SAMPLES as f64) - p).norm())
                .fold(f64::INFINITY, f64::min)
                - c2.radius
        });
        worst[2] = worst[2].max((distance_capsule_capsule(&c, &c2).distance - o).abs());
        // Unbounded cylinder: the point oracle is the horizontal distance minus R.
        let cyl = Cylinder::unbounded(
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            0.04,
        )
        .unwrap();
        let o = oracle(&c, |p| (p.x - cyl.x).hypot(p.y - cyl.y) - cyl.radius);
        worst[3] = worst[3].max((distance_capsule_cylinder(&c, &cyl).distance - o).abs());
    }
    eprintln!("vs oracle (sphere, wall, capsule, unbounded cylinder): max |diff| = {worst:?} m");
    // Only the axis sampling limits these oracles: half an axis step of a ≤ 0.52 m segment,
    // twice for the capsule pair.
    let axis_step = 0.52 / AXIS_SAMPLES as f64;
    for (k, w) in worst.iter().enumerate() {
        assert!(*w <= axis_step + 1e-12, "pair {k}: {w}");
    }
}

// ---- refined oracle: exact point distances written here, dense axis samples + golden refinement

/// Agreement with the refined oracle (m).
const REFINED_TOL: f64 = 1e-9;

/// Exact signed distance from a point to a finite vertical cylinder, written independently of
/// the library: the nearest point of the solid clamps the radius and the height.
fn point_cylinder_sdf(p: &Vector3<f64>, c: &Cylinder) -> f64 {
    let (dx, dy) = (p.x - c.x, p.y - c.y);
    let rho = (dx * dx + dy * dy).sqrt();
    let inside = rho < c.radius && p.z > c.z_min && p.z < c.z_max;
    if inside {
        -(c.radius - rho).min(p.z - c.z_min).min(c.z_max - p.z)
    } else {
        let scale = if rho > c.radius { c.radius / rho } else { 1.0 };
        let q = Vector3::new(
            c.x + dx * scale,
            c.y + dy * scale,
            p.z.clamp(c.z_min, c.z_max),
        );
        (p - q).norm()
    }
}

/// Exact signed distance from a point to an oriented box.
fn point_box_sdf(p: &Vector3<f64>, b: &Cuboid) -> f64 {
    let l = b.rotation.inverse() * (p - b.center);
    let clamped = Vector3::new(
        l.x.clamp(-b.half_extents.x, b.half_extents.x),
        l.y.clamp(-b.half_extents.y, b.half_extents.y),
        l.z.clamp(-b.half_extents.z, b.half_extents.z),
    );
    let out = (l - clamped).norm();
    if out > 0.0 {
        out
    } else {
        -(0..3)
            .map(|k| b.half_extents[k] - l[k].abs())
            .fold(f64::INFINITY, f64::min)
    }
}

/// min over the axis of `sdf` − r: 2000 samples, then golden-section refinement around the best
/// sample (the function is convex along the axis, so the minimum lies next to the best sample).
fn refined_oracle(c: &Capsule, sdf: impl Fn(&Vector3<f64>) -> f64) -> f64 {
    let f = |t: f64| sdf(&(c.a + (c.b - c.a) * t));
    let n = 2000;
    let best = (0..=n)
        .min_by(|&i, &j| f(i as f64 / n as f64).total_cmp(&f(j as f64 / n as f64)))
        .unwrap();
    let (mut lo, mut hi) = (
        (best.max(1) - 1) as f64 / n as f64,
        (best + 1).min(n) as f64 / n as f64,
    );
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..200 {
        let (x1, x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
        if f(x1) <= f(x2) {
            hi = x2;
        } else {
            lo = x1;
        }
    }
    [lo, hi, best as f64 / n as f64]
        .iter()
        .map(|&t| f(t))
        .fold(f64::INFINITY, f64::min)
        - c.radius
}

/// Asserts that `ours` (capsule `c` against `shape`) is within `REFINED_TOL` of the refined
/// oracle of the shape's point distance `sdf`; keeps the largest difference in `worst` and counts
/// the penetrating cases.
fn against_refined(
    c: &Capsule,
    shape: &impl std::fmt::Debug,
    sdf: impl Fn(&Vector3<f64>) -> f64,
    ours: f64,
    worst: &mut f64,
    penetrating: &mut usize,
) {
    let o = refined_oracle(c, sdf);
    *penetrating += usize::from(o < 0.0);
    *worst = worst.max((ours - o).abs());
    assert!(
        (ours - o).abs() < REFINED_TOL,
        "{c:?} {shape:?}: {ours} vs {o}"
    );
}

#[test]
fn finite_cylinder_and_cuboid_match_the_refined_oracle() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    let (mut worst_cyl, mut worst_box): (f64, f64) = (0.0, 0.0);
    let mut penetrating = 0;
    for _ in 0..CASES {
        let c = random_capsule(&mut rng);
        let cyl = random_cylinder(&mut rng);
        let ours = distance_capsule_cylinder(&c, &cyl).distance;
        let sdf = |p: &Vector3<f64>| point_cylinder_sdf(p, &cyl);
        against_refined(&c, &cyl, sdf, ours, &mut worst_cyl, &mut penetrating);
        let b = random_cuboid(&mut rng);
        let ours = distance_capsule_cuboid(&c, &b).distance;
        let sdf = |p: &Vector3<f64>| point_box_sdf(p, &b);
        against_refined(&c, &b, sdf, ours, &mut worst_box, &mut penetrating);
    }
    // Capsules starting near the top or bottom rim, where neither closed form applies.
    for _ in 0..CASES {
        let cyl = random_cylinder(&mut rng);
        let ang: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let z = if rng.random_bool(0.5) {
            cyl.z_max
        } else {
            cyl.z_min
        };
        let rim = Vector3::new(
            cyl.x + cyl.radius * ang.cos(),
            cyl.y + cyl.radius * ang.sin(),
            z,
        );
        let a = rim + random_point(&mut rng, 0.05);
        let c = Capsule {
            a,
            b: a + random_point(&mut rng, 0.2),
            radius: rng.random_range(0.005..0.05),
        };
        let ours = distance_capsule_cylinder(&c, &cyl).distance;
        let sdf = |p: &Vector3<f64>| point_cylinder_sdf(p, &cyl);
        against_refined(&c, &cyl, sdf, ours, &mut worst_cyl, &mut penetrating);
    }
    eprintln!(
        "vs refined oracle: cylinder max |diff| = {worst_cyl:.3e} m, cuboid {worst_box:.3e} m, {penetrating} penetrating of {}",
        3 * CASES
    );
    assert!(penetrating > 10);
}
