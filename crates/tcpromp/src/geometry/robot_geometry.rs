//! The robot's collision geometry: capsules per link (in the link's frame), and the link pairs
//! checked for self-collision. The built-in xArm7 + gripper model is fitted to the meshes in
//! `shared/reference/meshes/` (see [`super::fit`] and `tests/geometry_capsules.rs`).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | frame | `LinkGeometry::frame` | index of the link's frame in the chain ([`Chain::frame_names`]) |
//! | capsules | `LinkGeometry::capsules` | capsules in the link frame (m) |
//! | self pairs | `RobotGeometry::self_pairs` | indices into `links` of pairs checked for self-collision |

use super::shapes::Capsule;
use crate::robot::Chain;
use crate::{Error, Result};
use nalgebra::Vector3;

/// The capsules of one link, in that link's frame.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkGeometry {
    /// Link name (a frame name of the chain).
    pub name: String,
    /// Frame index in the chain.
    pub frame: usize,
    /// Capsules in the link frame.
    pub capsules: Vec<Capsule>,
    /// Whether any joint moves this link (the base does not).
    pub moves: bool,
}

/// Collision geometry of a robot: per-link capsules and the self-collision pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotGeometry {
    /// Links with geometry, in chain order.
    pub links: Vec<LinkGeometry>,
    /// Pairs of indices into `links` whose distance is checked for self-collision.
    pub self_pairs: Vec<(usize, usize)>,
    /// Number of dofs of the chain the frames refer to.
    pub n_dofs: usize,
}

/// Largest number of capsules on one link (lets the hot paths work on stack arrays).
pub const MAX_CAPSULES_PER_LINK: usize = 4;

/// One built-in capsule: link name, end a, end b (link frame, m), radius (m).
type CapsuleRow = (&'static str, [f64; 3], [f64; 3], f64);

/// Built-in xArm7 + xArm Gripper capsules (two on a link where that cuts the volume below 0.85 of
/// one capsule), fitted by `tests/geometry_capsules.rs`
/// (`fit_builtin_capsules`, run with `--ignored --nocapture`) to every vertex of the reference
/// meshes (link7: `link7.stl` and `end_tool.stl`; the gripper: `base_link.stl` and all finger
/// meshes over the whole drive-joint range 0–0.85 rad), radii rounded up to 0.1 mm.
#[rustfmt::skip]
const XARM7_GRIPPER_CAPSULES: &[CapsuleRow] = &[
    ("link_base", [0.0000, 0.0000, 0.0882], [-0.0124, 0.0030, 0.0320], 0.0819),
    ("link1", [0.0004, -0.0090, -0.0079], [0.0000, 0.0424, 0.0000], 0.0583),
    ("link1", [-0.0009, -0.0127, -0.0630], [-0.0009, -0.0006, -0.0924], 0.0524),
    ("link2", [0.0000, 0.0000, 0.0851], [0.0000, -0.0727, 0.0965], 0.0488),
    ("link2", [0.0000, -0.1332, 0.0000], [-0.0002, -0.1145, 0.0494], 0.0727),
    ("link3", [0.0066, 0.0290, -0.0312], [0.0000, 0.0000, -0.0859], 0.0456),
    ("link3", [0.0524, -0.0374, 0.0000], [0.0384, 0.0294, 0.0023], 0.0521),
    ("link4", [0.0000, 0.0000, 0.0761], [0.0428, -0.0441, 0.0880], 0.0440),
    ("link4", [0.0672, -0.0819, 0.0411], [0.0778, -0.1145, 0.0000], 0.0695),
    ("link5", [0.0000, 0.0000, -0.1576], [-0.0005, 0.0444, -0.1083], 0.0455),
    ("link5", [-0.0004, 0.0522, -0.0501], [0.0000, 0.0378, 0.0000], 0.0503),
    ("link6", [-0.0020, 0.0003, 0.0183], [0.0147, -0.0048, 0.0194], 0.0445),
    ("link6", [0.0758, 0.0404, 0.0003], [0.0746, 0.0010, 0.0021], 0.0477),
    ("link7", [0.0002, -0.0131, -0.0140], [0.0000, 0.0000, -0.0135], 0.0401),
    ("xarm_gripper_base_link", [0.0000, 0.0156, 0.0634], [0.0000, -0.0156, 0.0634], 0.0741),
    ("xarm_gripper_base_link", [0.0000, -0.0416, 0.1484], [0.0000, 0.0416, 0.1484], 0.0301),
];

/// Self-collision pairs of the built-in model. MoveIt's xArm7 SRDF leaves link_base–{link4..link7},
/// link1–{link5..link7} and link2–{link4..link7}; the gripper is added against the links that
/// link7 is checked against (link_base, link1, link2) plus link3 and link4, which the gripper
/// (reaching 0.17 m beyond the flange) can hit when the wrist folds back.
const XARM7_GRIPPER_SELF_PAIRS: &[(&str, &str)] = &[
    ("link_base", "link4"),
    ("link_base", "link5"),
    ("link_base", "link6"),
    ("link_base", "link7"),
    ("link1", "link5"),
    ("link1", "link6"),
    ("link1", "link7"),
    ("link2", "link4"),
    ("link2", "link5"),
    ("link2", "link6"),
    ("link2", "link7"),
    ("link_base", "xarm_gripper_base_link"),
    ("link1", "xarm_gripper_base_link"),
    ("link2", "xarm_gripper_base_link"),
    ("link3", "xarm_gripper_base_link"),
    ("link4", "xarm_gripper_base_link"),
];

impl RobotGeometry {
    /// Builds a geometry for `chain` from named links and named self-collision pairs.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] for a link not in the chain, a link given twice, more than
    /// [`MAX_CAPSULES_PER_LINK`] capsules on a link, a link without capsules, a bad capsule, or a
    /// pair naming a link without geometry or the same link twice.
    pub fn new(
        chain: &Chain,
        links: Vec<(String, Vec<Capsule>)>,
        self_pairs: &[(&str, &str)],
    ) -> Result<Self> {
        let first_moving = chain.dof_frame(0);
        let mut out: Vec<LinkGeometry> = Vec::with_capacity(links.len());
        for (name, capsules) in links {
            let frame = chain.frame_index(&name).ok_or_else(|| {
                Error::invalid(
                    "robot geometry",
                    format!(
                        "link {name} is not in chain {} (links: {})",
                        chain.name(),
                        chain.frame_names().join(", ")
                    ),
                )
            })?;
            if out.iter().any(|l| l.name == name) {
                return Err(Error::invalid(
                    "robot geometry",
                    format!("link {name} is given twice; list all its capsules in one entry"),
                ));
            }
            if capsules.is_empty() || capsules.len() > MAX_CAPSULES_PER_LINK {
                return Err(Error::invalid(
                    "robot geometry",
                    format!(
                        "link {name} has {} capsules; give 1 to {MAX_CAPSULES_PER_LINK}",
                        capsules.len()
                    ),
                ));
            }
            for c in &capsules {
                Capsule::new(c.a, c.b, c.radius)?;
            }
            out.push(LinkGeometry {
                name,
                frame,
                capsules,
                moves: frame >= first_moving,
            });
        }
        out.sort_by_key(|l| l.frame);
        let index_of = |n: &str| {
            out.iter().position(|l| l.name == n).ok_or_else(|| {
                Error::invalid("self-collision pair", format!("link {n} has no geometry"))
            })
        };
        let mut pairs = Vec::with_capacity(self_pairs.len());
        for &(p, q) in self_pairs {
            let (i, j) = (index_of(p)?, index_of(q)?);
            if i == j {
                return Err(Error::invalid(
                    "self-collision pair",
                    format!("{p}–{q} names the same link twice"),
                ));
            }
            pairs.push((i, j));
        }
        Ok(RobotGeometry {
            links: out,
            self_pairs: pairs,
            n_dofs: chain.n_dofs(),
        })
    }

    /// The built-in xArm7 (+ gripper) capsules for `chain`: every built-in link the chain has
    /// (so it also fits [`crate::robot::xarm7`] without the gripper, or an xArm7 URDF), and the
    /// self-collision pairs among them.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the chain has none of the xArm7 links.
    pub fn xarm7(chain: &Chain) -> Result<Self> {
        let mut links: Vec<(String, Vec<Capsule>)> = Vec::new();
        for &(name, a, b, radius) in XARM7_GRIPPER_CAPSULES {
            if chain.frame_index(name).is_none() {
                continue;
            }
            let capsule = Capsule {
                a: Vector3::from(a),
                b: Vector3::from(b),
                radius,
            };
            match links.iter_mut().find(|(n, _)| n == name) {
                Some((_, caps)) => caps.push(capsule),
                None => links.push((name.to_string(), vec![capsule])),
            }
        }
        if links.len() < 2 {
            return Err(Error::invalid(
                "robot geometry",
                format!(
                    "chain {} has no xArm7 links (link_base, link1..link7); give capsules for it explicitly",
                    chain.name()
                ),
            ));
        }
        let has = |n: &str| links.iter().any(|(l, _)| l == n);
        let pairs: Vec<(&str, &str)> = XARM7_GRIPPER_SELF_PAIRS
            .iter()
            .copied()
            .filter(|(p, q)| has(p) && has(q))
            .collect();
        Self::new(chain, links, &pairs)
    }

    /// Index into `links` of a link by name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Indices of the links that move (all but the base): the ones repellers constrain.
    pub fn moving_links(&self) -> Vec<usize> {
        (0..self.links.len())
            .filter(|&i| self.links[i].moves)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::{xarm7, xarm7_gripper};

    #[test]
    fn builtin_model_resolves_on_both_xarm7_chains() {
        let g = RobotGeometry::xarm7(&xarm7_gripper()).unwrap();
        assert_eq!(g.links.len(), 9);
        assert_eq!(g.moving_links().len(), 8);
        assert_eq!(g.self_pairs.len(), XARM7_GRIPPER_SELF_PAIRS.len());
        let arm = RobotGeometry::xarm7(&xarm7()).unwrap();
        assert_eq!(arm.links.len(), 8);
        assert_eq!(arm.self_pairs.len(), 11);
    }

    #[test]
    fn bad_geometry_is_rejected() {
        let chain = xarm7_gripper();
        let c = Capsule {
            a: Vector3::zeros(),
            b: Vector3::x(),
            radius: 0.1,
        };
        assert!(RobotGeometry::new(&chain, vec![("nope".into(), vec![c])], &[]).is_err());
        assert!(RobotGeometry::new(&chain, vec![("link1".into(), vec![])], &[]).is_err());
        let mut bad = c;
        bad.radius = f64::NAN;
        assert!(RobotGeometry::new(&chain, vec![("link1".into(), vec![bad])], &[]).is_err());
        assert!(
            RobotGeometry::new(
                &chain,
                vec![("link1".into(), vec![c])],
                &[("link1", "link5")]
            )
            .is_err()
        );
    }
}
