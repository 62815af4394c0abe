//! URDF loading from files: every error names the file; side branches, continuous and prismatic
//! joints, and tip selection.

use tcpromp::Error;
use tcpromp::robot::Chain;

/// A three-dof arm (continuous, revolute, prismatic) with a two-joint side branch that is longer
/// than nothing but shorter than the arm, and a mimic finger.
const ARM: &str = include_str!("data/test_arm.urdf");

fn write(dir: &tempfile::TempDir, name: &str, text: &str) -> std::path::PathBuf {
    let path = dir.path().join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn serial_chain_with_side_branches_loads() {
    let dir = tempfile::tempdir().unwrap();
    let path = write(&dir, "arm.urdf", ARM);
    let chain = Chain::from_urdf_file(&path, None).unwrap();
    assert_eq!(chain.name(), "test_arm");
    assert_eq!(chain.frame_names(), ["base", "l1", "l2", "l3", "tip"]);
    assert_eq!(chain.dof_names(), ["j1", "j2", "j3"]);
    assert_eq!(chain.limits()[0], (f64::NEG_INFINITY, f64::INFINITY));
    assert_eq!(chain.limits()[2], (0.0, 0.2));
    assert_eq!(chain.home(), [0.0, 0.0, 0.0]);
    // j2 = 0 points l2's x along base x; the slide adds to the 0.4 m offset.
    let k = chain.fk(&[0.0, 0.0, 0.1]).unwrap();
    let p = k.tool().translation.vector;
    assert!(
        (p - nalgebra::Vector3::new(0.55, 0.0, 0.3)).norm() < 1e-12,
        "{p}"
    );
    // j2 turns about l2's z, which the −90° roll points along base +y: +j2 lowers the tip.
    let k = chain.fk(&[0.0, 0.3, 0.0]).unwrap();
    let p = k.tool().translation.vector;
    let expected = nalgebra::Vector3::new(0.45 * 0.3f64.cos(), 0.0, 0.3 - 0.45 * 0.3f64.sin());
    assert!((p - expected).norm() < 1e-12, "{p}");
}

#[test]
fn errors_name_the_file_and_what_to_fix() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.urdf");
    let e = Chain::from_urdf_file(&missing, None).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");
    assert!(e.to_string().contains("missing.urdf"), "{e}");

    let cases: [(&str, String, Option<&str>, &[&str]); 7] = [
        (
            "truncated.urdf",
            ARM[..200].to_string(),
            None,
            &["truncated.urdf"],
        ),
        (
            "garbage.urdf",
            "this is not xml".into(),
            None,
            &["garbage.urdf"],
        ),
        (
            "tip.urdf",
            ARM.into(),
            Some("gripper"),
            &["tip.urdf", "tip link gripper"],
        ),
        (
            "planar.urdf",
            ARM.replace(r#"name="j2" type="revolute""#, r#"name="j2" type="planar""#),
            None,
            &["planar.urdf", "j2", "Planar"],
        ),
        (
            "floating.urdf",
            ARM.replace(
                r#"name="j1" type="continuous""#,
                r#"name="j1" type="floating""#,
            ),
            None,
            &["floating.urdf", "j1", "Floating"],
        ),
        (
            "mimic.urdf",
            ARM.into(),
            Some("finger"),
            &["mimic.urdf", "jf", "mimic"],
        ),
        (
            "static.urdf",
            ARM.into(),
            Some("cam"),
            &["static.urdf", "no movable joint"],
        ),
    ];
    for (name, text, tip, needles) in cases {
        let path = write(&dir, name, &text);
        let e = Chain::from_urdf_file(&path, tip).unwrap_err();
        let msg = e.to_string();
        for n in needles {
            assert!(msg.contains(n), "{name}: {msg:?} lacks {n:?}");
        }
        assert!(
            matches!(e, Error::Parse { .. } | Error::Robot(_)),
            "{name}: {e:?}"
        );
    }
    // A link that is in no joint is a second root: the chain would have no path to it.
    let text = ARM.replace(
        r#"<link name="cam"/>"#,
        r#"<link name="cam"/><link name="loose"/>"#,
    );
    let path = write(&dir, "loose.urdf", &text);
    let e = Chain::from_urdf_file(&path, Some("loose"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("loose.urdf") && e.contains("root links"), "{e}");
    // A joint that names an undefined link.
    let text = ARM.replace(r#"<child link="cam"/>"#, r#"<child link="nowhere"/>"#);
    let path = write(&dir, "dangling.urdf", &text);
    let e = Chain::from_urdf_file(&path, None).unwrap_err().to_string();
    assert!(e.contains("nowhere") && e.contains("not defined"), "{e}");
}
