//! Table 4 (paper §4.3.2): Algorithm 1 ("ours") against the constrained ProMPs of ref. \[22\]
//! ("cpromp"), from the same initial ProMP under the same task constraints, on the
//! single-obstacle scene and the three segments of the three-obstacle scene
//! ([`crate::problems`] builds one problem per varied configuration).
//!
//! Per method and scenario: optimised parameters (the paper's count: n_basis + n_basis(n_basis+1)/2
//! plus 2·7 per feature step for ours, the same 665 for ref. \[22\]; the full counts are in the
//! details file), optimisation time (wall clock, both methods on the same 2 cores), success rate
//! (share of [`SUCCESS_SAMPLES`] joint trajectories sampled, seeded, from the optimised ProMP that
//! pass the ground-truth check of method.md §7, pooled over the configurations) and range kept
//! (share of the initial 2σ joint ranges kept, method.md §8).
//!
//! Writes `table4.json` (rows `{scenario, method, optimized_parameters,
//! optimization_time_s_mean, optimization_time_s_std, success_rate, range_kept_mean,
//! range_kept_std, n}` plus extra fields), `table4.csv`, `table4_problems.json` (per problem:
//! trajectory counts, feature steps, per-method details), `table4_monte_carlo.json` (per
//! scenario, configuration 0: every constraint's moment-matched probability and its Monte-Carlo
//! estimate from [`MC_SAMPLES`] samples at each feature step after optimisation) and
//! `fig4b_<scenario>.svg` (initial vs optimised joint mean ± 2σ, feature steps marked).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (μ_w⁰, Σ_w⁰) | `problem.promp` | initial ProMP |
//! | (μ_t*, σ_t*) | `MarginalsResult::marginals` | optimised marginals (Optimisation 1) |
//! | (μ_w*, Σ_w*) | `PrompOptimization::promp`, `CpRun::promp` | optimised ProMPs |
//! | F_{k,t} | `StepReport::probabilities` | moment-matched constraint probabilities |

pub use tcpromp_baselines::cpromp_robot;

pub use cpromp_robot::{CpRun, REPELLER_OFFSET_M, RobotUt};

pub mod alg2;
mod output;
mod problems;
mod records;
mod runner;

pub use problems::{F_ZERO, infeasible_at_zero, success};
pub use records::{MethodOutcome, ProblemRecord, Row};
pub use runner::{run, run_observed};

/// Configurations per scenario of the full run (the paper's 30; `--configurations` overrides).
pub const CONFIGURATIONS: usize = 30;
/// Configurations per scenario on which ref. \[22\] runs in the full run (the first ones of each
/// scenario; ours runs on all): all 30, as the paper. At its default budget (10 rounds × ≤ 500
/// L-BFGS iterations) one problem takes 17–36 s of CPU on this 2-core machine, so the full
/// Table 4 takes about 70 minutes; `--cpromp-configurations 10` gives a 25-minute run, and every
/// row states its own n.
pub const CPROMP_CONFIGURATIONS: usize = CONFIGURATIONS;
/// Configurations per scenario of `--quick`.
pub const QUICK_CONFIGURATIONS: usize = 1;
/// Trajectories sampled from each optimised ProMP for the success rate.
pub const SUCCESS_SAMPLES: usize = 100;
/// Samples of `--quick`.
pub const QUICK_SUCCESS_SAMPLES: usize = 20;
/// Monte-Carlo samples per feature step in the side check.
pub const MC_SAMPLES: usize = 100_000;
/// Monte-Carlo samples of `--quick`.
pub const QUICK_MC_SAMPLES: usize = 10_000;

/// The paper's Table 4: (scenario, method, parameters, time, success, range kept).
pub const PAPER: [(&str, &str, &str, &str, &str, &str); 8] = [
    (
        "single",
        "cpromp",
        "665",
        "20.4586 s ± 4.2367 s",
        "96.67%",
        "85.46% ± 3.24%",
    ),
    (
        "single",
        "ours",
        "679 ± 14",
        "1.7904 s ± 0.1986 s",
        "100%",
        "98.74% ± 0.16%",
    ),
    (
        "segment_1",
        "cpromp",
        "665",
        "1204.32 s ± 48.52 s",
        "63.33%",
        "64.72% ± 5.79%",
    ),
    (
        "segment_1",
        "ours",
        "749 ± 56",
        "346.08 s ± 86.34 s",
        "93.33%",
        "85.48% ± 3.56%",
    ),
    (
        "segment_2",
        "cpromp",
        "665",
        "1365.38 s ± 49.37 s",
        "73.33%",
        "62.62% ± 4.28%",
    ),
    (
        "segment_2",
        "ours",
        "805 ± 70",
        "479.28 s ± 65.28 s",
        "90.00%",
        "79.49% ± 4.68%",
    ),
    (
        "segment_3",
        "cpromp",
        "665",
        "864.37 s ± 32.58 s",
        "80.00%",
        "73.52% ± 5.62%",
    ),
    (
        "segment_3",
        "ours",
        "707 ± 42",
        "273.58 s ± 57.42 s",
        "96.67%",
        "89.37% ± 3.56%",
    ),
];
