//! A small exact [`ClearanceModel`]: spheres fixed on robot frames against sphere obstacles.
//!
//! The whole-arm capsule model lives in `geometry`; this one is for tests, benchmarks and
//! quick studies where a few spheres describe the robot well enough (e.g. the tool as a sphere,
//! method.md §7). Clearance of pair (part i, obstacle m) = |p_i − c_m| − r_i − R_m, with gradient
//! (p_i − c_m)ᵀ/|p_i − c_m| · J_i (J_i the point Jacobian of the sphere centre).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | p_i, r_i | [`FrameSphere`] `center_local`, `radius` | a sphere fixed on a robot frame (m) |
//! | c_m, R_m | [`Sphere`] `center`, `radius` | an obstacle sphere (m) |
//! | J_i | `point_jacobian_into` | 3 × n_dofs Jacobian of the sphere centre |

use crate::constraints::kinds::WitnessQuery;
use crate::geometry::{ClearanceModel, Sphere};
use crate::robot::Kinematics;
use nalgebra::Vector3;

/// A sphere rigidly attached to one robot frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameSphere {
    /// The frame index (see `Chain::frame_names`).
    pub frame: usize,
    /// Centre in the frame's coordinates (m).
    pub center_local: Vector3<f64>,
    /// Radius (m).
    pub radius: f64,
}

/// Every (robot sphere, obstacle sphere) pair; pair index = part · n_obstacles + obstacle.
#[derive(Debug, Clone, PartialEq)]
pub struct SphereClearance {
    /// The robot's spheres.
    pub parts: Vec<FrameSphere>,
    /// The obstacles.
    pub obstacles: Vec<Sphere>,
    /// Names of the parts' frames (for labels).
    pub frame_names: Vec<String>,
}

impl ClearanceModel for SphereClearance {
    fn n_pairs(&self) -> usize {
        self.parts.len() * self.obstacles.len()
    }

    fn pair_label(&self, i: usize) -> String {
        let (p, m) = (i / self.obstacles.len(), i % self.obstacles.len());
        let frame = self
            .frame_names
            .get(self.parts[p].frame)
            .cloned()
            .unwrap_or_else(|| format!("frame{}", self.parts[p].frame));
        format!("{frame}#sphere{p}/obstacle{m}")
    }

    fn clearances(&self, kin: &Kinematics, values: &mut [f64], mut grads: Option<&mut [f64]>) {
        let nd = kin.n_dofs();
        let mut jac = vec![Vector3::zeros(); nd];
        let no = self.obstacles.len();
        for (p, part) in self.parts.iter().enumerate() {
            let centre = kin.frames[part.frame] * nalgebra::Point3::from(part.center_local);
            if grads.is_some() {
                kin.point_jacobian_into(part.frame, &centre.coords, &mut jac);
            }
            for (m, obs) in self.obstacles.iter().enumerate() {
                let i = p * no + m;
                let diff = centre.coords - obs.center;
                let dist = diff.norm();
                values[i] = dist - part.radius - obs.radius;
                if let Some(g) = grads.as_deref_mut() {
                    // At coincident centres the direction is undefined; any unit vector is a
                    // valid subgradient, and zero keeps the result finite.
                    let dir = if dist > 0.0 {
                        diff / dist
                    } else {
                        Vector3::zeros()
                    };
                    for k in 0..nd {
                        g[i * nd + k] = dir.dot(&jac[k]);
                    }
                }
            }
        }
    }
}

impl crate::constraints::kinds::WitnessClearance for SphereClearance {
    /// Every pair, whatever `needed` asks (one sphere distance each).
    fn clearances_with_witnesses(&self, kin: &Kinematics, q: WitnessQuery<'_>) {
        let (values, witnesses) = (q.values, q.witnesses);
        let no = self.obstacles.len();
        for (p, part) in self.parts.iter().enumerate() {
            let centre = kin.frames[part.frame] * nalgebra::Point3::from(part.center_local);
            for (m, obs) in self.obstacles.iter().enumerate() {
                let i = p * no + m;
                let diff = centre.coords - obs.center;
                let dist = diff.norm();
                values[i] = dist - part.radius - obs.radius;
                witnesses[i] = crate::constraints::kinds::Witness {
                    frame: part.frame,
                    point: centre.coords,
                    normal: if dist > 0.0 {
                        diff / dist
                    } else {
                        Vector3::zeros()
                    },
                };
            }
        }
    }
}
