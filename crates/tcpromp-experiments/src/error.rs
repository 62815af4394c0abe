//! The experiment runners' errors. Each kind has one place: an error of the core library is
//! always [`Error::Core`], also when a baseline raised it, so a caller that asks "is this a
//! library `NoSolution`?" looks in one variant.

use crate::EXPERIMENTS;

/// Errors of the experiment runners.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The experiment name is not known.
    #[error("unknown experiment {name:?}; known: {}", EXPERIMENTS.join(", "))]
    UnknownExperiment {
        /// The name given.
        name: String,
    },
    /// A figure could not be drawn.
    #[error("figure {name}: {message}")]
    Figure {
        /// The figure's file name.
        name: String,
        /// What went wrong.
        message: String,
    },
    /// An error of the core library, raised here or by a baseline.
    #[error(transparent)]
    Core(#[from] tcpromp::Error),
    /// A baseline's own error (its settings or arguments); never a wrapped core error.
    #[error(transparent)]
    Baseline(tcpromp_baselines::Error),
}

impl From<tcpromp_baselines::Error> for Error {
    /// A baseline's wrapped core error becomes [`Error::Core`]; its own errors stay
    /// [`Error::Baseline`].
    fn from(e: tcpromp_baselines::Error) -> Self {
        match e {
            tcpromp_baselines::Error::Core(core) => Error::Core(core),
            other => Error::Baseline(other),
        }
    }
}

/// `Result` with the experiments' [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_core_error_raised_by_a_baseline_is_a_core_error() {
        let core = tcpromp::Error::NoSolution("no path".into());
        let e = Error::from(tcpromp_baselines::Error::Core(core));
        assert!(matches!(e, Error::Core(tcpromp::Error::NoSolution(_))));
        let own = tcpromp_baselines::Error::InvalidInput {
            what: "max_iterations".into(),
            reason: "must be positive".into(),
        };
        assert!(matches!(Error::from(own), Error::Baseline(_)));
    }
}
