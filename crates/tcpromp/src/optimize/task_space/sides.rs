//! The side of each obstacle ([`TaskMoments::Tangent`]), revised for obstacles that squeeze
//! the path between them.
//!
//! [`TaskSpaceProblem::obstacle_sides`] takes each obstacle's side from the prior's mean path
//! alone. Two obstacles on opposite sides of the path then make the steps between them thread
//! the gap; when the gap is narrow for the prior's σ the per-step optima shrink σ to a few
//! hundredths and the refit pays for it across the neighbouring steps (on the generated
//! instance `gen_s1_25` of seed 1: a weight-space KL of 16.1 threading the gap against ref.
//! \[22\]'s 6.7 going round both; with the revised sides 7.7).
//! [`TaskSpaceProblem::chosen_sides`] scores the alternatives with Algorithm 1's own first pass
//! and its refit.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | s_i | `sides[i]` | unit vector from obstacle i's centre to the side its steps pass on |
//! | n_i(t) | tangent normal | [`constraints::side_normal`] of step t's mean for obstacle i |
//! | squeezed | `candidates` | obstacles i with a step violating i and j where n_i · n_j < 0 |
//! | cost | [`SideCost`] | (infeasible steps, KL of the refit) of the first pass, lexicographic |

use super::*;
use rayon::prelude::*;

/// A step between two obstacles is squeezed when its Optimisation 1 with the mean path's sides
/// shrinks some σ_k below this share of the prior's (or fails); only then are the obstacles'
/// sides scored ([`TaskSpaceProblem::chosen_sides`]). On `gen_s1_25` the gap steps keep 0.03–0.1
/// of their σ; between the wide-apart obstacles of `problems/two_obstacles.json` and
/// `three_obstacles.json` no step shrinks below it, and the scoring (9–10 ms on one core there)
/// is skipped.
pub const SQUEEZE_SIGMA_RATIO: f64 = 0.5;

/// The cost of one side combination: Algorithm 1's first pass and its refit; steps that end
/// `Infeasible` (or worse) first, then the refitted distribution's KL to the prior.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SideCost {
    /// Steps whose Optimisation 1 does not reach every α_j.
    pub infeasible_steps: usize,
    /// KL to the prior of the first pass's refit (weight space).
    pub refit_kl: f64,
}

impl SideCost {
    fn better_than(&self, other: &SideCost) -> bool {
        (self.infeasible_steps, self.refit_kl) < (other.infeasible_steps, other.refit_kl)
    }
}

/// What [`TaskSpaceProblem::chosen_sides`] decided.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SideChoice {
    /// The side of every obstacle.
    pub sides: Vec<Vec<f64>>,
    /// Obstacles whose side differs from the mean path's ([`TaskSpaceProblem::obstacle_sides`]).
    pub flipped: Vec<usize>,
    /// The squeezing obstacles whose flip was scored.
    pub candidates: Vec<usize>,
    /// The cost of the mean path's sides and of each candidate's flip, in that order (empty
    /// without candidates).
    pub costs: Vec<SideCost>,
}

impl TaskSpaceProblem {
    /// The sides of the obstacles for Algorithm 1 ([`TaskMoments::Tangent`]).
    ///
    /// Starts from [`TaskSpaceProblem::obstacle_sides`]. An obstacle is a candidate when some
    /// step violates it and another obstacle at the marginals `initial` (the tangent estimates
    /// below α) with tangent normals that point against each other (n_i · n_j < 0: the step is
    /// squeezed between them) and that step's optimum with the mean path's sides keeps less than
    /// [`SQUEEZE_SIGMA_RATIO`] of some σ_k (or fails). The mean path's sides and, for each candidate, the same with that
    /// one side reversed (−s_i) are scored by Algorithm 1's first pass and its refit: fewest
    /// steps that cannot meet their constraints, then least KL of the refit to the prior
    /// ([`SideCost`]); ties keep the mean path's sides. Without candidates, or when
    /// [`TaskSpaceProblem::choose_sides`] is false or the estimate is not the tangent one, every
    /// obstacle keeps the mean path's side.
    pub fn chosen_sides(&self, initial: &Marginals, opts: &Algorithm1Options) -> SideChoice {
        let base = self.obstacle_sides();
        let n_obs = base.len();
        let mut choice = SideChoice {
            sides: base.clone(),
            flipped: Vec::new(),
            candidates: Vec::new(),
            costs: Vec::new(),
        };
        if !self.choose_sides || self.moment_set != TaskMoments::Tangent || n_obs < 2 {
            return choice;
        }
        let alpha_rep = self.repeller_alpha();
        let n_steps = self.n_steps();
        let normal = |t: usize, i: usize, side: &[f64]| {
            let r = &self.file.repellers[i];
            constraints::side_normal(&initial.mu_at(t), &r.center, r.radius, side)
        };
        let base_sets = self.step_sets_at(initial, &base);
        // (step, i, j): steps violating obstacles i and j whose tangent normals oppose.
        let mut pairs: Vec<(usize, usize, usize)> = Vec::new();
        for (t, (set, _)) in base_sets.iter().enumerate() {
            let p = step::probabilities(set, &initial.mu_at(t), &initial.sigma_at(t));
            let active: Vec<usize> = repeller_indices(set)
                .into_iter()
                .enumerate()
                .filter(|&(_, j)| p[j] < alpha_rep)
                .map(|(i, _)| i)
                .collect();
            for (a, &i) in active.iter().enumerate() {
                for &j in &active[a + 1..] {
                    let (ni, nj) = (normal(t, i, &base[i]), normal(t, j, &base[j]));
                    if ni.iter().zip(&nj).map(|(x, y)| x * y).sum::<f64>() < 0.0 {
                        pairs.push((t, i, j));
                    }
                }
            }
        }
        // A pair squeezes the path where the base optimum of such a step cannot keep its σ:
        // some σ_k* < SQUEEZE_SIGMA_RATIO · σ_k⁰, or the step cannot meet its constraints.
        let mut pair_steps: Vec<usize> = pairs.iter().map(|p| p.0).collect();
        pair_steps.dedup();
        let squeeze_run = |&t: &usize| -> bool {
            let (set, alpha) = (&base_sets[t].0, &base_sets[t].1);
            let s0 = initial.sigma_at(t);
            let r = optimize_step(t, set, &initial.mu_at(t), &s0, alpha, &opts.step);
            !matches!(r.status, StepStatus::Converged | StepStatus::MaxIters)
                || r.sigma
                    .iter()
                    .zip(&s0)
                    .any(|(s, s0)| *s < SQUEEZE_SIGMA_RATIO * s0)
        };
        let squeezes: Vec<bool> = if opts.sequential {
            pair_steps.iter().map(squeeze_run).collect()
        } else {
            pair_steps.par_iter().map(squeeze_run).collect()
        };
        let mut squeezed = vec![false; n_obs];
        for &(t, i, j) in &pairs {
            let k = pair_steps.binary_search(&t).expect("listed");
            if squeezes[k] {
                squeezed[i] = true;
                squeezed[j] = true;
            }
        }
        let candidates: Vec<usize> = (0..n_obs).filter(|&i| squeezed[i]).collect();
        if candidates.is_empty() {
            return choice;
        }
        // Combination 0: the mean path's sides; combination b + 1: candidate b reversed.
        let combos: Vec<Vec<Vec<f64>>> = std::iter::once(base.clone())
            .chain(candidates.iter().map(|&i| {
                let mut sides = base.clone();
                sides[i].iter_mut().for_each(|v| *v = -*v);
                sides
            }))
            .collect();
        let sets: Vec<Vec<(TaskSpaceSet, Vec<f64>)>> = std::iter::once(base_sets)
            .chain(combos[1..].iter().map(|s| self.step_sets_at(initial, s)))
            .collect();
        // A step's set differs from the base one only where a reversed candidate's tangent
        // normal depends on its side (the mean inside the obstacle or behind it): each
        // distinct set is optimised once.
        let jobs: Vec<(usize, usize)> = (0..n_steps)
            .flat_map(|t| {
                let differs: Vec<usize> = candidates
                    .iter()
                    .enumerate()
                    .filter(|&(b, &i)| {
                        let (a, z) = (normal(t, i, &base[i]), normal(t, i, &combos[b + 1][i]));
                        a.iter().zip(&z).any(|(x, y)| (x - y).abs() > 1e-12)
                    })
                    .map(|(b, _)| b + 1)
                    .collect();
                std::iter::once((t, 0)).chain(differs.into_iter().map(move |c| (t, c)))
            })
            .collect();
        let run = |&(t, c): &(usize, usize)| -> Option<StepReport> {
            let (set, alpha) = (&sets[c][t].0, &sets[c][t].1);
            passes::violating(set, alpha, initial, t, 0.0).then(|| {
                optimize_step(
                    t,
                    set,
                    &initial.mu_at(t),
                    &initial.sigma_at(t),
                    alpha,
                    &opts.step,
                )
            })
        };
        let failed = |r: &Option<StepReport>| {
            r.as_ref()
                .is_some_and(|r| !matches!(r.status, StepStatus::Converged | StepStatus::MaxIters))
        };
        // The base jobs first; a reversed combination is abandoned as soon as it has more
        // infeasible steps than the base (it cannot win, and infeasible steps are the costly
        // ones: they run out their budget).
        let (base_jobs, other_jobs): (Vec<usize>, Vec<usize>) =
            (0..jobs.len()).partition(|&i| jobs[i].1 == 0);
        let map = |idx: &[usize], f: &(dyn Fn(usize) -> Option<StepReport> + Sync)| {
            if opts.sequential {
                idx.iter().map(|&i| f(i)).collect::<Vec<_>>()
            } else {
                idx.par_iter().map(|&i| f(i)).collect()
            }
        };
        let base_results = map(&base_jobs, &|i| run(&jobs[i]));
        let base_failed = base_results.iter().filter(|r| failed(r)).count();
        let failures: Vec<std::sync::atomic::AtomicUsize> = (0..combos.len())
            .map(|_| std::sync::atomic::AtomicUsize::new(0))
            .collect();
        use std::sync::atomic::Ordering::Relaxed;
        let other_results = map(&other_jobs, &|i| {
            let c = jobs[i].1;
            if failures[c].load(Relaxed) > base_failed {
                return None;
            }
            let r = run(&jobs[i]);
            if failed(&r) {
                failures[c].fetch_add(1, Relaxed);
            }
            r
        });
        let mut results: Vec<Option<StepReport>> = vec![None; jobs.len()];
        for (i, r) in base_jobs.iter().zip(base_results) {
            results[*i] = r;
        }
        for (i, r) in other_jobs.iter().zip(other_results) {
            results[*i] = r;
        }
        // The result of step t in combination c: its own job, else the base one.
        let result_of = |t: usize, c: usize| -> Option<&StepReport> {
            let own = jobs.binary_search(&(t, c)).ok();
            let i = own.unwrap_or_else(|| {
                jobs.binary_search(&(t, 0))
                    .expect("every step has a base job")
            });
            results[i].as_ref()
        };
        let mut best = 0;
        for (c, failed_steps) in failures.iter().enumerate() {
            let failed_steps = failed_steps.load(Relaxed);
            if failed_steps > base_failed {
                choice.costs.push(SideCost {
                    infeasible_steps: failed_steps,
                    refit_kl: f64::INFINITY,
                });
                continue;
            }
            let mut targets = initial.clone();
            let mut infeasible_steps = 0;
            for r in (0..n_steps).filter_map(|t| result_of(t, c)) {
                infeasible_steps += usize::from(!matches!(
                    r.status,
                    StepStatus::Converged | StepStatus::MaxIters
                ));
                for k in 0..self.n_dims() {
                    targets.mu[(r.step, k)] = r.mu[k];
                    targets.sigma[(r.step, k)] = r.sigma[k];
                }
            }
            let refit_kl = refit(
                &RefitProblem {
                    basis: &self.basis,
                    w_mean0: &self.w_mean,
                    w_cov0: &self.w_cov,
                    noise_var: &vec![0.0; self.n_dims()],
                    targets: &targets,
                },
                &self.refit,
            )
            .ok()
            .and_then(|fit| {
                crate::optimize::kl::kl_gaussian(&fit.w_mean, &fit.w_cov, &self.w_mean, &self.w_cov)
                    .ok()
            })
            .filter(|kl| kl.is_finite())
            .unwrap_or(f64::INFINITY);
            let cost = SideCost {
                infeasible_steps,
                refit_kl,
            };
            if cost.better_than(&choice.costs.get(best).copied().unwrap_or(cost)) || c == 0 {
                best = c;
            }
            choice.costs.push(cost);
        }
        choice.sides = combos[best].clone();
        if best > 0 {
            choice.flipped = vec![candidates[best - 1]];
        }
        choice.candidates = candidates;
        choice
    }
}

/// The constraint index of each repeller of a step's set, in obstacle order.
fn repeller_indices(set: &TaskSpaceSet) -> Vec<usize> {
    set.constraints()
        .iter()
        .enumerate()
        .filter(|(_, c)| matches!(c, TaskConstraint::Repeller { .. }))
        .map(|(j, _)| j)
        .collect()
}
