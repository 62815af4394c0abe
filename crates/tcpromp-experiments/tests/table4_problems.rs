//! The Table 4 problem builder: the segments of the dangerous scene have feature steps where
//! links 4–6 violate a repeller and trajectories where they really hit (ground-truth check), and
//! the IK'd joint trajectories reproduce the tool trajectories to the IK tolerance.

use tcpromp::adapt::plan::boundary::min_obstacle_clearance;
use tcpromp::geometry::ArmClearance;
use tcpromp_experiments::problems::{self, BuildOptions, DANGER_LINKS};

/// The IK tolerances of the builder (`IkOptions::default()`), with room for rounding.
const IK_POSITION_TOL_M: f64 = 1e-5 * 1.01;
const IK_ROTATION_TOL_RAD: f64 = 1e-4 * 1.01;

fn small() -> BuildOptions {
    BuildOptions {
        segment_heights: 8,
        grid_per_axis: 3,
        ..BuildOptions::default()
    }
}

#[test]
fn every_segment_has_feature_steps_where_links_4_to_6_violate() {
    let opts = small();
    for scenario in ["segment_1", "segment_2", "segment_3"] {
        let p = problems::build(problems::spec(scenario, 0, 1, &opts).unwrap(), &opts).unwrap();
        assert!(
            !p.danger_feature_steps.is_empty(),
            "{scenario}: no feature step with a link 4–6 repeller below α"
        );
        for &t in &p.danger_feature_steps {
            let r = &p.step_reports[t];
            assert!(r.violated.iter().any(|&j| {
                DANGER_LINKS
                    .iter()
                    .any(|l| r.labels[j].contains(&format!("{l}/")))
                    && r.probabilities[j] < p.task.alpha
            }));
        }
        assert!(p.feature_steps.len() >= p.danger_feature_steps.len());
        // Every kept trajectory is tool-safe by construction; check it with the ground truth.
        for q in &p.joint_trajectories {
            let c = p.check(q).unwrap();
            for pm in &c.obstacle_clearances {
                if pm.label.starts_with("xarm_gripper_base_link/") || pm.label.starts_with("link7/")
                {
                    assert!(pm.min_clearance_m >= 0.0, "{scenario}: {pm:?}");
                }
            }
        }
    }
}

#[test]
fn the_dangerous_scene_really_makes_links_4_to_6_hit() {
    let opts = small();
    let hits: usize = ["segment_1", "segment_2", "segment_3"]
        .iter()
        .map(|s| {
            problems::build(problems::spec(s, 0, 1, &opts).unwrap(), &opts)
                .unwrap()
                .danger_link_hits
        })
        .sum();
    assert!(
        hits > 0,
        "no tool-safe trajectory makes links 4–6 hit an obstacle"
    );
}

#[test]
fn ik_trajectories_reproduce_the_tool_trajectories() {
    let opts = small();
    for scenario in ["single", "segment_2"] {
        let p = problems::build(problems::spec(scenario, 1, 3, &opts).unwrap(), &opts).unwrap();
        assert_eq!(p.joint_trajectories.len(), p.tool_trajectories.len());
        assert!(p.joint_trajectories.len() >= 2);
        let mut kin = tcpromp::robot::Kinematics::new(&p.chain);
        let limits = p.chain.limits();
        for (q, tool) in p.joint_trajectories.iter().zip(&p.tool_trajectories) {
            for t in 0..q.nrows() {
                let row: Vec<f64> = q.row(t).iter().copied().collect();
                for (k, v) in row.iter().enumerate() {
                    assert!(
                        limits[k].0 <= *v && *v <= limits[k].1,
                        "joint {k} out of limits"
                    );
                }
                p.chain.fk_into(&row, &mut kin);
                let pose = kin.tool();
                let err = (pose.translation.vector - tool.positions[t]).norm();
                assert!(err <= IK_POSITION_TOL_M, "{scenario} step {t}: {err} m");
                let o = tool.orientations.as_ref().unwrap()[t];
                let ang = pose.rotation.angle_to(&o);
                assert!(ang <= IK_ROTATION_TOL_RAD, "{scenario} step {t}: {ang} rad");
            }
        }
        assert!(p.ik_max_position_error_m <= IK_POSITION_TOL_M);
    }
}

#[test]
fn configurations_vary_and_are_reproducible() {
    let opts = small();
    let a = problems::spec("segment_1", 2, 5, &opts).unwrap();
    let b = problems::spec("segment_1", 2, 5, &opts).unwrap();
    let c = problems::spec("segment_1", 3, 5, &opts).unwrap();
    assert_eq!(a, b);
    assert!((a.start - c.start).norm() > 0.0 || a.obstacles != c.obstacles);
    let nominal = problems::spec("segment_1", 0, 5, &opts).unwrap();
    assert_eq!(
        nominal.obstacles,
        tcpromp_experiments::scenarios::three_obstacles().to_vec()
    );
    assert!(problems::spec("nowhere", 0, 5, &opts).is_err());
}

#[test]
fn a_boundary_configuration_inside_an_obstacle_is_remade_clear() {
    // segment_2, configuration 8, seed 7 (Table 4's own draw): the first IK set's start
    // configuration, shared by every trajectory, had link 6 inside an obstacle, so the step-0
    // repeller held at none of the demonstrations and Algorithm 1 ended `Infeasible` (exit 1).
    let opts = BuildOptions::default();
    let p = problems::build(problems::spec("segment_2", 8, 7, &opts).unwrap(), &opts).unwrap();
    assert!(p.boundaries_remade);
    assert!(p.joint_trajectories.len() >= 2);
    for q in &p.joint_trajectories {
        for row in [0, q.nrows() - 1] {
            let still = nalgebra::DMatrix::from_fn(q.nrows(), q.ncols(), |_, k| q[(row, k)]);
            let c = p.check(&still).unwrap();
            for pm in &c.obstacle_clearances {
                assert!(pm.min_clearance_m >= 0.0, "row {row}: {pm:?}");
            }
        }
    }
    // A problem whose boundaries are clear is built as before.
    let p0 = problems::build(problems::spec("segment_2", 0, 7, &opts).unwrap(), &opts).unwrap();
    assert!(!p0.boundaries_remade);
    // segment_1, configuration 28, seed 7: clear boundaries, but every trajectory of the first
    // IK set had link 6 inside obstacle 0 at step 26 (−0.7 … −6.7 mm; the best posture in the
    // learned ranges there cleared it by 0.04 mm), so no ProMP could meet that repeller. The
    // set is remade, and some trajectory is clear at every interior step.
    let p = problems::build(problems::spec("segment_1", 28, 7, &opts).unwrap(), &opts).unwrap();
    assert!(p.boundaries_remade);
    let model = ArmClearance::new(p.geometry.clone(), p.spec.obstacles()).unwrap();
    let n = p.joint_trajectories[0].nrows();
    for t in 1..n - 1 {
        let best = p
            .joint_trajectories
            .iter()
            .map(|q| {
                let row: Vec<f64> = q.row(t).iter().copied().collect();
                min_obstacle_clearance(&p.chain, &model, &row)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            best >= 0.0,
            "step {t}: every trajectory inside an obstacle ({best} m)"
        );
    }
}
