//! Geometry: obstacles, walls, link capsules, signed distances and their joint gradients
//! (method.md §3 whole-arm geometry, §5 repellers, §7 ground-truth check).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | d | `CapsuleDistance::distance` | signed distance (m), negative = penetration |
//! | n | `CapsuleDistance::normal` | unit direction that increases d at the witness point |
//! | ∂d/∂q | `ClearanceModel::clearances` grads | nᵀ J(witness), J the point Jacobian on the link |
//! | capsule | `Capsule` | points within `radius` of segment a–b |

pub mod arm;
pub mod clearance;
pub mod distance;
pub mod fit;
pub mod robot_geometry;
pub mod shapes;
pub mod stl;

pub use arm::{ArmClearance, PairQuery, PlacedCapsules, SelfClearance};
pub use clearance::ClearanceModel;
pub use distance::{
    CapsuleDistance, CapsulePairDistance, distance_capsule_capsule, distance_capsule_cuboid,
    distance_capsule_cylinder, distance_capsule_obstacle, distance_capsule_sphere,
    distance_capsule_wall,
};
pub use robot_geometry::{LinkGeometry, RobotGeometry};
pub use shapes::{Capsule, Cuboid, Cylinder, Obstacle, Sphere, Wall};
