//! The robot: a serial kinematic chain, forward kinematics, Jacobians, bounded IK, and the built-in
//! xArm7 with the xArm Gripper (method.md §3).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q | `q` | joint positions (rad for revolute, m for prismatic), length `n_dofs` |
//! | T_i | `Kinematics::frames[i]` | world pose of frame i; frame 0 is the base link |
//! | J | `tool_jacobian` | geometric Jacobian, rows: linear velocity (3) then angular velocity (3) |
//! | x* | `ik::IkTarget` | target tool pose (or position) of inverse kinematics |
//!
//! The world frame is the robot base frame (`link_base` for the xArm7; for a URDF, its root link).
//!
//! | module | what |
//! |---|---|
//! | `chain` | [`Chain`]: joints from a base link to a tool link, limits, home configuration |
//! | `kinematics` | FK of every frame (`Chain::fk`, allocation-free `Chain::fk_into`), Jacobians |
//! | `urdf` | `Chain::from_urdf_file` / `Chain::from_urdf_str` (urdf-rs) |
//! | `ik` | bounded damped-least-squares IK ([`IkSolver`]), trajectory IK |
//! | `builtin` | the xArm7 with and without gripper, written from the official DH figures |

pub mod builtin;
pub mod chain;
pub mod ik;
pub mod kinematics;
pub mod urdf;

pub use builtin::{BUILTIN_ROBOTS, XARM7_HOME, builtin, xarm7, xarm7_gripper};
pub use chain::{Chain, Joint, JointKind};
pub use ik::{IkOptions, IkReport, IkSolver, IkStatus, IkTarget, TrajectoryIkReport, random_start};
pub use kinematics::Kinematics;
