//! ProMPs in joint space: basis, fitting, marginals, sampling, conditioning, serialisation
//! (paper §2.1.2, Eq. (1); method.md §4).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | z = t/(T−1) | `phase` | phase of step t of T |
//! | K | `n_basis` | basis functions per joint (default 35) |
//! | D | `n_dofs` | joints |
//! | N | `n_demos` | demonstrations (trajectories) fitted |
//! | ψ(z) | [`Basis::values`] | the K normalised Gaussian activations at z |
//! | Ψ(z) | [`ProMp::psi`] | (D·K) × D block-diagonal basis matrix |
//! | w | weight vector | dof-major: w = [w_dof0 (K), w_dof1 (K), …] |
//! | μ_w, Σ_w | `w_mean`, `w_cov` | Gaussian over weights |
//! | Σ_n | `noise_var` | observation noise (diagonal, rad²) |
//! | μ_t, Σ_t, σ_t | [`StepMarginal`] | per-step Gaussian: Ψᵀμ_w, ΨᵀΣ_wΨ + Σ_n, √diag Σ_t |

pub mod basis;
pub mod format;
pub mod model;

pub use basis::{Basis, DEFAULT_N_BASIS, DEFAULT_OVERLAP, phase};
pub use model::{FitOptions, FullMarginals, ProMp, ProMpParts, StepMarginal};

/// Default number of steps T the trajectories are resampled to (method.md §1); joint
/// trajectories are [`crate::trajectory::JointTrajectory`].
pub const DEFAULT_N_STEPS: usize = crate::demo::DEFAULT_N_STEPS;
