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
/// of their σ; between the wide-apart obstacles of `problems/two_obstacles.json` no step shrinks
/// below it, and the scoring is skipped. On `three_obstacles.json` (session 11) every obstacle is
/// a candidate: two of the three reversals leave the prior's ±2σ range and are abandoned after one
/// step ([`TaskSpaceSet::surely_infeasible`]), the third is solved and loses on its refit's KL.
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
    /// The sides of the obstacles for Algorithm 1 ([`TaskMoments::Tangent`]), chosen from
    /// Algorithm 1's own first pass: `base_sets` are the step sets at `initial` with the mean
    /// path's sides ([`TaskSpaceProblem::obstacle_sides`]) and `base_reports` that pass's
    /// results (every step violating at `initial`, ascending), so the scoring repeats neither
    /// the pass nor, when the mean path's sides win, its refit.
    ///
    /// An obstacle is a candidate when some step violates it and another obstacle at the
    /// marginals `initial` (the tangent estimates below α) with tangent normals that point
    /// against each other (n_i · n_j < 0: the step is squeezed between them) and that step's
    /// first-pass optimum keeps less than [`SQUEEZE_SIGMA_RATIO`] of some σ_k (or fails). The
    /// mean path's sides and, for each candidate, the same with that one side reversed (−s_i)
    /// are scored by the first pass and its refit: fewest steps that cannot meet their
    /// constraints, then least KL of the refit to the prior ([`SideCost`]); ties keep the mean
    /// path's sides. A reversed combination re-optimises only the steps whose set it changes.
    /// Without candidates, or when [`TaskSpaceProblem::choose_sides`] is false or the estimate
    /// is not the tangent one, every obstacle keeps the mean path's side. The reversed
    /// combinations' steps aim at the first pass's α_j' (target margin `margin`).
    pub fn chosen_sides(
        &self,
        initial: &Marginals,
        base_sets: &[(TaskSpaceSet, Vec<f64>)],
        base_reports: &[StepReport],
        margin: f64,
        opts: &Algorithm1Options,
    ) -> SideScoring {
        let base = self.obstacle_sides();
        let n_obs = base.len();
        let mut out = SideScoring {
            choice: SideChoice {
                sides: base.clone(),
                flipped: Vec::new(),
                candidates: Vec::new(),
                costs: Vec::new(),
            },
            reports: None,
            refit: None,
        };
        if !self.choose_sides || self.moment_set != TaskMoments::Tangent || n_obs < 2 {
            return out;
        }
        let alpha_rep = self.repeller_alpha();
        let n_steps = self.n_steps();
        let normal = |t: usize, i: usize, side: &[f64]| {
            let r = &self.file.repellers[i];
            constraints::side_normal(&initial.mu_at(t), &r.center, r.radius, side)
        };
        let base_of = |t: usize| -> Option<&StepReport> {
            base_reports
                .binary_search_by_key(&t, |r| r.step)
                .ok()
                .map(|i| &base_reports[i])
        };
        let failed =
            |r: &StepReport| !matches!(r.status, StepStatus::Converged | StepStatus::MaxIters);
        // Obstacles i and j squeeze the path at a step that violates both with opposing tangent
        // normals and whose first-pass optimum cannot keep its σ: some σ_k* below
        // SQUEEZE_SIGMA_RATIO · σ_k⁰, or the step cannot meet its constraints.
        let mut squeezed = vec![false; n_obs];
        for (t, (set, _)) in base_sets.iter().enumerate() {
            let Some(r) = base_of(t) else { continue };
            let s0 = initial.sigma_at(t);
            let squeezes = failed(r)
                || r.sigma
                    .iter()
                    .zip(&s0)
                    .any(|(s, s0)| *s < SQUEEZE_SIGMA_RATIO * s0);
            if !squeezes {
                continue;
            }
            let p = &r.initial_probabilities;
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
                        squeezed[i] = true;
                        squeezed[j] = true;
                    }
                }
            }
        }
        let candidates: Vec<usize> = (0..n_obs).filter(|&i| squeezed[i]).collect();
        if candidates.is_empty() {
            return out;
        }
        // Combination 0: the mean path's sides; combination b + 1: candidate b reversed.
        let combos: Vec<Vec<Vec<f64>>> = std::iter::once(base.clone())
            .chain(candidates.iter().map(|&i| {
                let mut sides = base.clone();
                sides[i].iter_mut().for_each(|v| *v = -*v);
                sides
            }))
            .collect();
        // A step's set differs from the base one only where a reversed candidate's tangent
        // normal depends on its side (the mean inside the obstacle or behind it): only those
        // steps are optimised again.
        let jobs: Vec<(usize, usize)> = (0..n_steps)
            .flat_map(|t| {
                let base = &base;
                let combos = &combos;
                candidates
                    .iter()
                    .enumerate()
                    .filter(move |&(b, &i)| {
                        let (a, z) = (normal(t, i, &base[i]), normal(t, i, &combos[b + 1][i]));
                        a.iter().zip(&z).any(|(x, y)| (x - y).abs() > 1e-12)
                    })
                    .map(move |(b, _)| (t, b + 1))
            })
            .collect();
        // Only the jobs' steps need their set in a reversed combination.
        let ranges = self.prior_ranges();
        let job_sets: Vec<(TaskSpaceSet, Vec<f64>)> = jobs
            .iter()
            .map(|&(t, c)| self.step_set(t, initial, &combos[c], false, &ranges[t]))
            .collect();
        let base_failed = base_reports.iter().filter(|r| failed(r)).count();
        // A reversed combination is abandoned as soon as it has more infeasible steps than the
        // base (it cannot win, and infeasible steps are the costly ones: they run out their
        // budget).
        let failures: Vec<std::sync::atomic::AtomicUsize> = (0..combos.len())
            .map(|_| std::sync::atomic::AtomicUsize::new(0))
            .collect();
        use std::sync::atomic::Ordering::Relaxed;
        let tol = opts.step.feasibility_tol;
        let run = |k: usize| -> Option<StepReport> {
            let (t, c) = jobs[k];
            if failures[c].load(Relaxed) > base_failed {
                return None;
            }
            let (set, alpha) = (&job_sets[k].0, &job_sets[k].1);
            if !passes::violating(set, alpha, initial, t, 0.0) {
                return None;
            }
            let target = super::solve::target_alpha(alpha, margin, tol);
            // A step that cannot meet its constraints (its tangent side lies outside its
            // ranges: a reversed side behind the prior's ±2σ) would fail after its whole
            // budget; when that failure abandons the combination, it is counted unsolved.
            if failures[c].load(Relaxed) >= base_failed && set.surely_infeasible(&target, tol) {
                failures[c].fetch_add(1, Relaxed);
                return None;
            }
            let r = optimize_step(
                t,
                set,
                &initial.mu_at(t),
                &initial.sigma_at(t),
                &target,
                &opts.step,
            );
            if failed(&r) {
                failures[c].fetch_add(1, Relaxed);
            }
            Some(r)
        };
        // The jobs run deepest first: the step whose mean lies farthest (in its σ along the
        // reversed side) behind the surface it must now reach is the likeliest to fail, and one
        // failure abandons its combination before the easier steps are optimised. The order
        // changes no decision (an abandoned combination has lost already), only the work (and
        // the `infeasible_steps` an abandoned combination reports: those found until then).
        let depth = |&(t, c): &(usize, usize)| -> f64 {
            let i = candidates[c - 1];
            let (r, side) = (&self.file.repellers[i], &combos[c][i]);
            let (mu, sd) = (initial.mu_at(t), initial.sigma_at(t));
            let v: Vec<f64> = mu.iter().zip(&r.center).map(|(a, b)| a - b).collect();
            let along: f64 = v.iter().zip(side).map(|(a, b)| a * b).sum();
            let perp2: f64 = v
                .iter()
                .zip(side)
                .map(|(a, s)| (a - along * s).powi(2))
                .sum();
            let h = (r.radius * r.radius - perp2).max(0.0).sqrt();
            let sd_along = side
                .iter()
                .zip(&sd)
                .map(|(s, d)| (s * d).powi(2))
                .sum::<f64>()
                .sqrt();
            (h - along) / sd_along.max(f64::MIN_POSITIVE)
        };
        let mut order: Vec<usize> = (0..jobs.len()).collect();
        order.sort_by(|&a, &b| depth(&jobs[b]).total_cmp(&depth(&jobs[a])).then(a.cmp(&b)));
        // Two waves, so that the abandonment does not depend on the threads: the deepest job of
        // every combination first, then the others of the combinations still in the running.
        let mut deepest: Vec<Option<usize>> = vec![None; combos.len()];
        for &k in &order {
            deepest[jobs[k].1].get_or_insert(k);
        }
        let first: Vec<usize> = deepest.iter().flatten().copied().collect();
        let rest: Vec<usize> = order
            .iter()
            .copied()
            .filter(|k| !first.contains(k))
            .collect();
        let run_job = |&k: &usize| (k, run(k));
        let mut results: Vec<Option<StepReport>> = vec![None; jobs.len()];
        for wave in [first, rest] {
            let done: Vec<(usize, Option<StepReport>)> = if opts.sequential {
                wave.iter().map(run_job).collect()
            } else {
                wave.par_iter().map(run_job).collect()
            };
            for (k, r) in done {
                results[k] = r;
            }
        }
        type Scored = (
            SideCost,
            usize,
            Vec<StepReport>,
            Marginals,
            Option<RefitResult>,
        );
        let mut best: Option<Scored> = None;
        for (c, failed_steps) in failures.iter().enumerate() {
            let reports: Vec<StepReport> = if c == 0 {
                base_reports.to_vec()
            } else {
                let failed_steps = failed_steps.load(Relaxed);
                if failed_steps > base_failed {
                    out.choice.costs.push(SideCost {
                        infeasible_steps: failed_steps,
                        refit_kl: f64::INFINITY,
                    });
                    continue;
                }
                // Step t in combination c: its own job where its set differs, else the base.
                (0..n_steps)
                    .filter_map(|t| match jobs.binary_search(&(t, c)) {
                        Ok(i) => results[i].clone(),
                        Err(_) => base_of(t).cloned(),
                    })
                    .collect()
            };
            let mut targets = initial.clone();
            for r in &reports {
                for k in 0..self.n_dims() {
                    targets.mu[(r.step, k)] = r.mu[k];
                    targets.sigma[(r.step, k)] = r.sigma[k];
                }
            }
            let fit = refit(
                &RefitProblem {
                    basis: &self.basis,
                    w_mean0: &self.w_mean,
                    w_cov0: &self.w_cov,
                    noise_var: &vec![0.0; self.n_dims()],
                    targets: &targets,
                },
                &self.refit,
            )
            .ok();
            let refit_kl = fit
                .as_ref()
                .and_then(|fit| {
                    crate::optimize::kl::kl_gaussian(
                        &fit.w_mean,
                        &fit.w_cov,
                        &self.w_mean,
                        &self.w_cov,
                    )
                    .ok()
                })
                .filter(|kl| kl.is_finite())
                .unwrap_or(f64::INFINITY);
            let cost = SideCost {
                infeasible_steps: reports.iter().filter(|r| failed(r)).count(),
                refit_kl,
            };
            out.choice.costs.push(cost);
            if best.as_ref().is_none_or(|b| cost.better_than(&b.0)) {
                best = Some((cost, c, reports, targets, fit));
            }
        }
        if let Some((_, c, reports, targets, fit)) = best {
            if c > 0 {
                out.choice.sides = combos[c].clone();
                out.choice.flipped = vec![candidates[c - 1]];
                out.reports = Some(reports);
            }
            out.refit = fit.map(|fit| (targets, fit));
        }
        out.choice.candidates = candidates;
        out
    }
}

/// What [`TaskSpaceProblem::chosen_sides`] produced for the passes: the choice, the winning
/// combination's first-pass results when they are not the base ones, and the refit of the
/// winner's first-pass targets (which the first pass would otherwise repeat).
pub struct SideScoring {
    /// The decision.
    pub choice: SideChoice,
    /// The first pass's results with the chosen sides, when a reversed side won.
    pub reports: Option<Vec<StepReport>>,
    /// The winner's first-pass refit targets and refit.
    pub refit: Option<(Marginals, RefitResult)>,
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
