//! Tests of the scene numbers, the varied configurations and the segments.

use super::*;
use tcpromp::geometry::Obstacle;
use tcpromp::scene::Scene;

fn scene(name: &str) -> Scene {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(name);
    Scene::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn assert_walls(scene: &Scene) {
    let expected = [
        (Vector3::y(), WALL_Y.1),
        (-Vector3::y(), -WALL_Y.0),
        (Vector3::z(), WALL_Z.1),
        (-Vector3::z(), -WALL_Z.0),
    ];
    assert_eq!(scene.walls.len(), 4);
    for w in &scene.walls {
        assert!(
            expected
                .iter()
                .any(|(n, o)| (w.normal - n).norm() < 1e-12 && (w.offset - o).abs() < 1e-12),
            "{w:?}"
        );
    }
}

#[test]
fn numbers_match_the_scene_files() {
    let single = scene("single_obstacle.toml");
    assert_eq!(single.obstacles, vec![Obstacle::Cylinder(bottle())]);
    let (s, e) = (single.start.unwrap(), single.end.unwrap());
    assert!((s.position - single_start()).norm() < 1e-12);
    assert!((e.position - single_end()).norm() < 1e-12);
    assert!(s.orientation.angle_to(&tool_orientation()) < 1e-12);
    assert_walls(&single);
    let three = scene("three_obstacles.toml");
    let expected: Vec<Obstacle> = three_obstacles()
        .into_iter()
        .map(Obstacle::Cylinder)
        .collect();
    assert_eq!(three.obstacles, expected);
    assert!((three.start.unwrap().position - three_start()).norm() < 1e-12);
    assert!((three.end.unwrap().position - three_end()).norm() < 1e-12);
    assert_walls(&three);
}

#[test]
fn varied_scenes_are_seeded_and_stay_near_the_shipped_ones() {
    for sc in VariedScenario::ALL {
        let a = varied_scene(sc, 5, 1).unwrap();
        let b = varied_scene(sc, 5, 1).unwrap();
        let c = varied_scene(sc, 5, 2).unwrap();
        assert_eq!(a.obstacles, b.obstacles);
        assert_ne!(a.obstacles, c.obstacles);
        // Configuration 1 is nominal for `Varying` (odd: the above scene), 0 otherwise.
        let nominal = varied_scene(sc, usize::from(sc == VariedScenario::Varying), 1).unwrap();
        let d = (a.start.unwrap().position - nominal.start.unwrap().position).abs();
        assert!(d.max() <= VARIED_ENDPOINT_M + 1e-12);
    }
}

#[test]
fn a_draw_with_no_collision_free_end_configuration_is_redrawn() {
    // Infinitely-high configuration 16 of seed 7: its first draw leaves no configuration at
    // the end pose clear of the 1 m bottle (a 4000-start probe finds none: best −6.4 mm).
    let d = varied_draw(VariedScenario::InfinitelyHigh, 16, 7).unwrap();
    assert!(!d.rejected.is_empty() && d.rejected.len() < MAX_VARIED_DRAWS);
    assert!(
        d.rejected[0].contains("end pose") && d.rejected[0].contains("no collision-free"),
        "{:?}",
        d.rejected
    );
    for pose in [d.scene.start.unwrap(), d.scene.end.unwrap()] {
        assert!(
            pose_has_free_configuration(&d.scene, &pose)
                .unwrap()
                .is_ok()
        );
    }
    // The nominal scene and a feasible draw are kept as drawn.
    assert!(
        varied_draw(VariedScenario::InfinitelyHigh, 0, 7)
            .unwrap()
            .rejected
            .is_empty()
    );
    assert!(
        varied_draw(VariedScenario::InfinitelyHigh, 1, 7)
            .unwrap()
            .rejected
            .is_empty()
    );
}

#[test]
fn segments_join_into_the_global_task() {
    let s = segments(5);
    assert_eq!(s.len(), 3);
    assert!((s[0].start - three_start()).norm() < 1e-12);
    assert!((s[2].end - three_end()).norm() < 1e-12);
    for w in s.windows(2) {
        assert!((w[0].end - w[1].start).norm() < 1e-12);
    }
    assert!((s[0].end.x - 0.34).abs() < 1e-12 && (s[1].end.x - 0.46).abs() < 1e-12);
    assert_eq!(s[1].via_z.len(), 5);
}

#[test]
fn grids_have_the_documented_sizes_and_ranges() {
    let p = Vector3::new(0.4, 0.12, 0.1);
    assert_eq!(single_via_grid(Mode::Above, &p, 3).len(), 27);
    let left = single_via_grid(Mode::Left, &p, 5);
    assert_eq!(left.len(), 25);
    let ymax = left.iter().map(|v| v.y).fold(f64::MIN, f64::max);
    assert!((ymax - 0.22).abs() < 1e-12);
    assert!(left.iter().all(|v| (v.x - 0.4).abs() < 1e-12));
}
