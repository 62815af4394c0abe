//! Progress of long work, reported to an observer instead of printed (the library never prints;
//! argmin's `Observe` is the model). A caller passes any `FnMut(&Progress)` or an [`Observe`]
//! implementation; [`NoProgress`] ignores everything.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | stage | [`Progress::stage`] | what is being done, in words |
//! | done, total | [`Progress::done`], [`Progress::total`] | units of work finished and in all |

/// One progress report: `done` of `total` units of `stage` are finished.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Progress<'a> {
    /// What is being done, in words ("Monte-Carlo check of step 13").
    pub stage: &'a str,
    /// Units finished, 0 ≤ done ≤ total.
    pub done: usize,
    /// Units in all.
    pub total: usize,
}

/// Receives progress reports; called from the thread that runs the work, between units.
pub trait Observe {
    /// One report.
    fn observe(&mut self, progress: &Progress<'_>);
}

impl<F: FnMut(&Progress<'_>)> Observe for F {
    fn observe(&mut self, progress: &Progress<'_>) {
        self(progress)
    }
}

/// The observer that ignores every report.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Observe for NoProgress {
    fn observe(&mut self, _: &Progress<'_>) {}
}
