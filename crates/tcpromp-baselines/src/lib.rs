//! The methods the paper compares with, each implemented as its authors meant it
//! (`../shared/notes/baselines.md`): DMP, VMP, the constrained ProMPs of the paper's ref. \[22\]
//! (Frank et al., T-RO 2021), and the motion planners RRT-Connect and STOMP behind one
//! [`planner::MotionPlanner`] trait.
#![warn(missing_docs)]

pub mod cpromp;
pub mod cpromp_robot;
pub mod dmp;
pub mod planner;
pub mod rrt_connect;
pub mod stomp;
pub mod vmp;

/// Errors of the baselines.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An error of the core library (bad input, robot model, I/O).
    #[error(transparent)]
    Core(#[from] tcpromp::Error),
    /// An argument is not acceptable for this baseline.
    #[error("invalid {what}: {reason}")]
    InvalidInput {
        /// Which argument.
        what: String,
        /// Why, and what is expected.
        reason: String,
    },
}

/// `Result` with the baselines' [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
