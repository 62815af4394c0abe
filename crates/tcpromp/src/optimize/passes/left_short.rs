//! The robot path's rules for a step that Optimisation 1 leaves short ([`LeftShortOptions`]):
//! no-harm targets, budget escalation and fresh starts, and the stall test they gate (module
//! header of [`super`]).

use super::{PassProblem, STALL_SHARE};
use crate::optimize::{Marginals, StepOptions, StepReport, StepStatus, step};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The rules of the robot path for a step that Optimisation 1 leaves short (ends `Infeasible`),
/// [`crate::optimize::Algorithm1Options::robot_left_short`]; each off at its zero value, which
/// gives the passes of [`super::PassStop::Infeasible`]'s first reading. Used only by problems whose
/// [`PassProblem::stop_on_repeated_infeasible`] says so (the task-space problems keep theirs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct LeftShortOptions {
    /// No harm ([`no_harm`]): a step result that ends `Infeasible` with a larger worst shortfall
    /// max_j (α_j − F_j) than its start's is not a refit target: the step keeps the pass's
    /// initial marginals in the refit targets. Its report stays in the outcome.
    pub no_harm: bool,
    /// Budget escalation ([`escalated_budget`]): a step that ended `Infeasible` in each of the
    /// last k passes (k ≤ this) is optimised with 2^k times the evaluation and line-search
    /// budgets; the stall test ([`STALL_SHARE`]) applies only to steps run at the largest
    /// budget. 0: off.
    pub escalations: usize,
    /// Fresh start: in a later pass, a detected step that violated its constraints at the
    /// prior's marginals and whose worst shortfall at the pass's initial marginals exceeds the
    /// prior's (the passes moved it further from its constraints than it started) is optimised
    /// from the prior's marginals, with the KL to them, as in the first pass; its result is its
    /// refit target without over-relaxation. (A step that met its constraints at the prior has
    /// the prior's marginals as its optimum there: starting it over would change nothing.)
    pub fresh_start: bool,
    /// Bound on the fresh starts of one step over the passes ([`DEFAULT_FRESH_STARTS`]): a step
    /// whose fresh start the passes moved away again is optimised from the pass's marginals
    /// (with escalated budgets) instead of from the prior once more. `usize::MAX`: unbounded
    /// (the first reading).
    pub fresh_starts_per_step: usize,
}

/// Default of [`LeftShortOptions::fresh_starts_per_step`]: one. Unbounded, single c3 (Table 4,
/// seed 11) cycled for 34 passes between its fresh start and the passes' marginals.
pub const DEFAULT_FRESH_STARTS: usize = 1;

impl Default for LeftShortOptions {
    /// Every rule on, [`DEFAULT_ESCALATIONS`] escalations.
    fn default() -> Self {
        Self {
            no_harm: true,
            escalations: DEFAULT_ESCALATIONS,
            fresh_start: true,
            fresh_starts_per_step: DEFAULT_FRESH_STARTS,
        }
    }
}

impl LeftShortOptions {
    /// Every rule off: the stall test after two `Infeasible` passes at the same budget.
    pub fn off() -> Self {
        Self {
            no_harm: false,
            escalations: 0,
            fresh_start: false,
            fresh_starts_per_step: usize::MAX,
        }
    }
}

/// Default of [`LeftShortOptions::escalations`]: a step left short runs at up to 8 × the step's
/// budgets (800 evaluations, line searches of 64 on the robot path). On Table 4 (main 90634f5 +
/// the builder's blocked-step remake) 2 and 3 gave the same 119/120 on seed 7; on seed 11, 115
/// and 118/120 (BENCHMARKS.md, session 9 section; both seeds informed the choice).
pub const DEFAULT_ESCALATIONS: usize = 3;

/// The state of the left-short rules ([`LeftShortOptions`]) across the passes.
pub(super) struct LeftShort {
    pub(super) rules: LeftShortOptions,
    /// The first pass's initial marginals (the prior's).
    pub(super) prior: Marginals,
    /// Per step, the passes in a row it ended `Infeasible`.
    pub(super) count: Vec<usize>,
    /// The steps of the current pass that start over from the prior ([`LeftShortOptions::fresh_start`]).
    pub(super) fresh: Vec<bool>,
    /// Per step, the fresh starts it had.
    pub(super) fresh_count: Vec<usize>,
}

impl LeftShort {
    pub(super) fn new(rules: LeftShortOptions, prior: &Marginals) -> Self {
        Self {
            rules,
            prior: prior.clone(),
            count: vec![0; prior.n_steps()],
            fresh: vec![false; prior.n_steps()],
            fresh_count: vec![0; prior.n_steps()],
        }
    }

    /// Chooses the fresh starts of a pass (never in the first).
    pub(super) fn begin_pass<P: PassProblem>(
        &mut self,
        problem: &P,
        initial: &Marginals,
        todo: &[usize],
        first: bool,
    ) {
        self.fresh.iter_mut().for_each(|f| *f = false);
        if first || !self.rules.fresh_start {
            return;
        }
        let limit = self.rules.fresh_starts_per_step;
        let flags: Vec<bool> = todo
            .par_iter()
            .map(|&t| {
                if self.fresh_count[t] >= limit {
                    return false;
                }
                let (set, alpha) = problem.set(t);
                let short = |m: &Marginals| {
                    let p = step::probabilities(set, &m.mu_at(t), &m.sigma_at(t));
                    worst_probabilities_shortfall(&p, alpha)
                };
                let at_prior = short(&self.prior);
                at_prior > 0.0 && short(initial) > at_prior
            })
            .collect();
        for (&t, f) in todo.iter().zip(flags) {
            self.fresh[t] = f;
            self.fresh_count[t] += usize::from(f);
        }
    }

    /// Where step `t` starts (and the KL's reference): the pass's initial marginals, or the prior's
    /// for a fresh start; with the budgets escalated for a step left short.
    pub(super) fn start(
        &self,
        t: usize,
        initial: &Marginals,
        step: &StepOptions,
    ) -> (Vec<f64>, Vec<f64>, StepOptions) {
        let from = if self.fresh[t] { &self.prior } else { initial };
        let k = self.count[t].min(self.rules.escalations);
        (from.mu_at(t), from.sigma_at(t), escalated_budget(step, k))
    }

    /// The pass's `Infeasible` steps that may stall the passes (those run at the largest budget),
    /// with their worst shortfall; updates the counts.
    pub(super) fn stall_candidates(&mut self, new: &[StepReport]) -> Vec<(usize, f64)> {
        let out = new
            .iter()
            .filter(|r| r.status == StepStatus::Infeasible)
            .filter(|r| self.count[r.step] >= self.rules.escalations)
            .map(|r| {
                (
                    r.step,
                    worst_probabilities_shortfall(&r.probabilities, &r.alpha),
                )
            })
            .collect();
        let mut count = vec![0; self.count.len()];
        for r in new.iter().filter(|r| r.status == StepStatus::Infeasible) {
            count[r.step] = self.count[r.step] + 1;
        }
        self.count = count;
        out
    }

    /// Overrides the refit targets of the pass's results: a fresh start's result is its own
    /// target (it is not relative to the pass's marginals, so not over-relaxed); a result that
    /// does harm ([`no_harm`]) is replaced by its start.
    pub(super) fn end_pass(
        &self,
        targets: &mut Marginals,
        initial: &Marginals,
        new: &[StepReport],
    ) {
        for r in new {
            let from = if self.fresh[r.step] {
                &self.prior
            } else {
                initial
            };
            let (mu, sigma): (Vec<f64>, Vec<f64>) = if self.rules.no_harm && no_harm(r) {
                (from.mu_at(r.step), from.sigma_at(r.step))
            } else if self.fresh[r.step] {
                (r.mu.clone(), r.sigma.clone())
            } else {
                continue;
            };
            for k in 0..targets.n_dofs() {
                targets.mu[(r.step, k)] = mu[k];
                targets.sigma[(r.step, k)] = sigma[k];
            }
        }
    }
}

/// Whether some step ended `Infeasible` in both passes (`(step, worst shortfall)` lists) with
/// its shortfall not below [`STALL_SHARE`] of the previous one.
pub(super) fn stalled(previous: &[(usize, f64)], now: &[(usize, f64)]) -> bool {
    now.iter().any(|&(t, short)| {
        previous
            .iter()
            .any(|&(tp, prev)| tp == t && short > STALL_SHARE * prev)
    })
}

/// max_j (α_j − F_j) (non-finite F counts as 0).
fn worst_probabilities_shortfall(probabilities: &[f64], alpha: &[f64]) -> f64 {
    probabilities
        .iter()
        .zip(alpha)
        .map(|(f, a)| a - if f.is_finite() { *f } else { 0.0 })
        .fold(f64::NEG_INFINITY, f64::max)
}

/// No harm ([`LeftShortOptions::no_harm`]): whether a step result must not be a refit target,
/// because it ended `Infeasible` further from its constraints (worst shortfall) than it started.
/// On Table 4 such results put joint ranges at F ≈ 0 (the optimiser traded a repeller's
/// shortfall of ≈ 0.2 for a range's 0.95); as targets they moved the refitted ProMP there, and
/// the next pass started that step at a dead end.
pub fn no_harm(r: &StepReport) -> bool {
    r.status == StepStatus::Infeasible
        && worst_probabilities_shortfall(&r.probabilities, &r.alpha)
            > worst_probabilities_shortfall(&r.initial_probabilities, &r.alpha)
}

/// The step options of a step that ended `Infeasible` in the last `k` passes: 2^k times the
/// evaluation budget and the line-search budget ([`LeftShortOptions::escalations`]); `k` = 0
/// gives `step` itself.
pub fn escalated_budget(step: &StepOptions, k: usize) -> StepOptions {
    let factor = 1usize << k.min(16);
    StepOptions {
        max_evaluations: step.max_evaluations.saturating_mul(factor),
        line_search_evaluations: step.line_search_evaluations.saturating_mul(factor),
        ..step.clone()
    }
}
