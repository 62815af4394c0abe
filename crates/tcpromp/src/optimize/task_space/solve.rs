//! Algorithm 1 on a task-space problem: the re-detection passes over the steps' constraint
//! sets and the weight-space refit.

use super::*;
use rayon::prelude::*;

impl TaskSpaceProblem {
    /// Runs Algorithm 1: Optimisation 1 on the feature steps (those where some F_j < α_j at the
    /// initial marginals), every other step keeping its initial marginals, then the refit.
    ///
    /// With `redetect_rounds` = N > 0, Algorithm 1 is applied again to its own result, at most N
    /// times: the refitted ProMP becomes the initial one, its feature steps (some F_j below
    /// α_j − `feasibility_tol` at the refitted marginals) are optimised with the KL to the
    /// refitted marginals, and the refit starts from the refitted weights. It stops early when no
    /// step violates, so that "only the steps that violate are optimised" holds for the final
    /// distribution. (Re-optimising a newly violating step from its *initial* marginals would
    /// change nothing: those marginals meet the constraints, so they are that step's optimum.)
    /// The constraints themselves (ranges from the first prior) do not change between passes.
    ///
    /// Runs with [`TaskSpaceProblem::step_options`] of `opts`.
    ///
    /// # Errors
    /// Only for inconsistent input (already validated by [`TaskSpaceProblem::new`]).
    pub fn solve_ours(&self, opts: &Algorithm1Options) -> Result<OursSolution> {
        let start = std::time::Instant::now();
        let opts = &self.step_options(opts);
        let initial = self.marginals_of(&self.w_mean, &self.w_cov)?;
        let ranges = self.prior_ranges();
        let mut passes = TaskPasses {
            problem: self,
            sides: self.obstacle_sides(),
            side_choice: None,
            time_sides_s: 0.0,
            no_range: vec![false; self.n_steps()],
            sets: Vec::new(),
            alpha: Vec::new(),
            margins: self.target_margins,
            pass_initial: None,
            reach_max: self.reach_extrapolation_max,
            noise: vec![0.0; self.n_dims()],
            passes_begun: 0,
            templates: (0..self.n_steps())
                .map(|t| self.step_template(t, false, &ranges[t]))
                .collect(),
            ranges,
            tol: opts.step.feasibility_tol,
            guard: std::sync::Mutex::new(Guard::default()),
        };
        let out = run_passes(
            &mut passes,
            (self.w_mean.clone(), self.w_cov.clone()),
            initial,
            opts,
            &PassOptions {
                rounds: self.redetect_rounds,
                overrelaxation: self.redetect_overrelaxation,
                ..PassOptions::single()
            },
        )?;
        let no_range = passes.no_range;
        let time_sides_s = passes.time_sides_s;
        let side_choice = passes.side_choice.unwrap_or_else(|| SideChoice {
            sides: passes.sides.clone(),
            flipped: Vec::new(),
            candidates: Vec::new(),
            costs: Vec::new(),
        });
        let guard = passes.guard.into_inner().unwrap_or_else(|e| e.into_inner());
        let (stop, fit) = match (guard.stalled, guard.best) {
            (true, Some(best)) => (PassStop::Stalled, best.fit),
            _ => (out.stop, out.refit),
        };
        let time_optimization1_s = out.time_optimization1_s;
        let (time_refit_s, time_detection_s) = (out.time_refit_s, out.time_detection_s);
        let (reports, per_pass) = (out.reports, out.steps_per_pass);
        let time_s = start.elapsed().as_secs_f64();
        let mut feature_steps: Vec<usize> = reports.iter().map(|r| r.step).collect();
        feature_steps.sort_unstable();
        feature_steps.dedup();
        Ok(OursSolution {
            range_dropped_steps: (0..self.n_steps()).filter(|&t| no_range[t]).collect(),
            parameters: ParameterCount::new(self.n_dims(), self.n_basis(), reports.len()),
            feature_steps,
            reports,
            steps_per_pass: per_pass,
            stop,
            refit: fit,
            time_optimization1_s,
            time_refit_s,
            time_detection_s,
            time_sides_s,
            sides: side_choice,
            time_s,
        })
    }
}

/// The task-space problem as seen by the re-detection passes: Tangent normals taken at each
/// pass's initial means, and the range retry of [`TaskSpaceProblem::solve_ours`].
struct TaskPasses<'a> {
    problem: &'a TaskSpaceProblem,
    sides: Vec<Vec<f64>>,
    /// The side choice, made in the first pass's [`PassProblem::revise`].
    side_choice: Option<SideChoice>,
    /// Wall-clock time of the side choice (s).
    time_sides_s: f64,
    /// Steps whose range constraints were dropped (kept from then on).
    no_range: Vec<bool>,
    /// The pass's step sets, each with the α_j' its Optimisation 1 aims at ([`target_alpha`]).
    sets: Vec<(TaskSpaceSet, Vec<f64>)>,
    /// The constraints' own α_j of every step (the detection's).
    alpha: Vec<Vec<f64>>,
    /// The target margins c of the first and the later passes ([`target_alpha`]).
    margins: (f64, f64),
    /// The marginals the current pass started from.
    pass_initial: Option<Marginals>,
    /// [`TaskSpaceProblem::reach_extrapolation_max`].
    reach_max: f64,
    noise: Vec<f64>,
    /// Calls of `begin_pass` so far (1 during the first pass).
    passes_begun: usize,
    /// The prior's ranges ([`TaskSpaceProblem::prior_ranges`]).
    ranges: Vec<Vec<(f64, f64)>>,
    /// Every step's set without its tangent normals ([`TaskSpaceProblem::step_template`], the
    /// ranges left out where `no_range`), built once; a pass's sets add the normals.
    templates: Vec<(TaskSpaceSet, Vec<f64>)>,
    /// The detection tolerance of the later passes.
    tol: f64,
    /// The stall guard ([`STALL_PATIENCE`]).
    guard: std::sync::Mutex<Guard>,
}

/// The passes stop ([`PassStop::Stalled`]) when this many refits in a row have not improved on
/// the best one so far, measured by the total shortfall Σ_t Σ_j max(0, α_j − slack − F_j) at
/// the refitted marginals (the later passes' detection threshold); the result is then the best
/// refit, not the last. Converging passes lower it pass by pass with bumps of a pass or two;
/// passes whose targets conflict (steps that cannot meet their constraints) run away instead:
/// on the first generator's `gen_s1_03` the violating steps went 86, 86, 74, 80, 93, 92, …
/// while the KL grew to 10⁸.
pub const STALL_PATIENCE: usize = 5;

/// The best refit of the passes so far and the stall count.
#[derive(Default)]
struct Guard {
    /// The last refit (the one the next `marginals` call is about).
    last_fit: Option<RefitResult>,
    best: Option<Best>,
    since_best: usize,
    /// The step sets at the last refitted marginals, for the next `begin_pass`.
    sets: Option<Vec<(TaskSpaceSet, Vec<f64>)>>,
    /// The violating steps of the last refitted marginals (detection threshold `tol`), for
    /// the next detection.
    violating: Option<(Marginals, Vec<usize>)>,
    /// The side scoring's refit of the first pass's targets, which the first refit reuses.
    first_refit: Option<(Marginals, RefitResult)>,
    /// The share of its target change that the last refit reached at each targeted step.
    reach: Vec<Option<f64>>,
    stalled: bool,
}

struct Best {
    fit: RefitResult,
    shortfall: f64,
}

impl PassProblem for TaskPasses<'_> {
    type Model = (DVector<f64>, DMatrix<f64>);

    fn n_steps(&self) -> usize {
        self.problem.n_steps()
    }

    fn begin_pass(&mut self, initial: &Marginals) {
        self.passes_begun += 1;
        // The sets of the refitted marginals were built by `marginals` just before.
        let cached = self.guard.get_mut().ok().and_then(|g| g.sets.take());
        self.sets = cached.unwrap_or_else(|| self.sets_at(initial));
        self.pass_initial = Some(initial.clone());
        let c = self.margin();
        self.alpha = self
            .sets
            .iter_mut()
            .map(|(_, a)| {
                let own = a.clone();
                *a = target_alpha(&own, c, self.tol);
                own
            })
            .collect();
    }

    fn set(&self, t: usize) -> (&dyn ConstraintSet, &[f64]) {
        (&self.sets[t].0, &self.sets[t].1)
    }

    /// Safety first: a step that cannot meet its range constraints together with the obstacles
    /// (the range μ⁰ ± 2σ⁰ of a prior conditioned on a nearby via-point can be narrower than the
    /// way around an obstacle) is optimised again without them, and keeps that result when it
    /// meets the rest; from then on the step has no range constraint, and the result says so
    /// (`range_dropped_steps`, not all feasible).
    ///
    /// Only in the first pass, where the step starts from the prior's own marginals, so the
    /// conflict is the problem's. In a later pass a step can start far outside its range (the
    /// refit moved it), and dropping the range there let the passes run away: on the first
    /// generator's `gen_s1_03` and `gen_s1_06` every step lost its range within a few passes
    /// and the weight-space KL reached 10⁶–10¹² ("no violation" by the remaining constraints).
    /// A later pass's infeasible step stays infeasible, and the result says so.
    ///
    /// Before that, in the first pass, the obstacles' sides are chosen from the pass's own
    /// results ([`TaskSpaceProblem::chosen_sides`]); a reversed side that wins replaces them.
    fn revise(&mut self, initial: &Marginals, new: &mut Vec<StepReport>, opts: &Algorithm1Options) {
        if self.passes_begun == 1 && self.side_choice.is_none() {
            let t0 = std::time::Instant::now();
            let scoring = self
                .problem
                .chosen_sides(initial, &self.sets, new, self.margin(), opts);
            if let Some(reports) = scoring.reports {
                *new = reports;
            }
            self.sides = scoring.choice.sides.clone();
            self.side_choice = Some(scoring.choice);
            if let Ok(g) = self.guard.get_mut() {
                g.first_refit = scoring.refit;
            }
            self.time_sides_s = t0.elapsed().as_secs_f64();
        }
        if !self.problem.range_constraints || self.passes_begun > 1 {
            return;
        }
        let retry: Vec<usize> = new
            .iter()
            .enumerate()
            .filter(|(_, r)| r.status == StepStatus::Infeasible && !self.no_range[r.step])
            .map(|(i, _)| i)
            .collect();
        if retry.is_empty() {
            return;
        }
        let mut flags = self.no_range.clone();
        retry.iter().for_each(|&i| flags[new[i].step] = true);
        let loose = self
            .problem
            .step_sets_without_ranges(initial, &self.sides, &flags);
        for i in retry {
            let t = new[i].step;
            let r = optimize_step(
                t,
                &loose[t].0,
                &initial.mu_at(t),
                &initial.sigma_at(t),
                &target_alpha(&loose[t].1, self.margin(), self.tol),
                &opts.step,
            );
            if matches!(r.status, StepStatus::Converged | StepStatus::MaxIters) {
                self.no_range[t] = true;
                self.templates[t] = self.problem.step_template(t, true, &self.ranges[t]);
                new[i] = r;
            }
        }
    }

    fn refit(
        &self,
        model: &Self::Model,
        targets: &Marginals,
    ) -> Result<(Self::Model, RefitResult)> {
        // The side scoring refitted the first pass's targets already.
        let shared = self.guard.lock().ok().and_then(|mut g| {
            g.first_refit
                .take()
                .filter(|(t, _)| same_marginals(t, targets))
                .map(|(_, fit)| fit)
        });
        if let Some(fit) = shared {
            if let Ok(mut g) = self.guard.lock() {
                g.last_fit = Some(fit.clone());
            }
            return Ok(((fit.w_mean.clone(), fit.w_cov.clone()), fit));
        }

        // A step optimised again whose last refit reached the share r of its target change
        // gets its target moved f = clamp(1/(r ω), 1, reach_max) times as far (ω the passes'
        // own over-relaxation, already in `targets`), so that the refit lands nearer its optimum.
        let omega = self.problem.redetect_overrelaxation.max(1.0);
        let boosted;
        let targets = match (
            &self.pass_initial,
            self.reach_max > 1.0 && self.passes_begun > 1,
        ) {
            (Some(init), true) => {
                let reach = self
                    .guard
                    .lock()
                    .map(|g| g.reach.clone())
                    .unwrap_or_default();
                let mut b = targets.clone();
                for (t, r) in reach.iter().enumerate() {
                    let Some(r) = *r else { continue };
                    if !changed(init, targets, t) || r <= 0.0 {
                        continue;
                    }
                    let f = (1.0 / (r * omega)).clamp(1.0, self.reach_max);
                    for k in 0..init.n_dofs() {
                        let (m0, s0) = (init.mu[(t, k)], init.sigma[(t, k)]);
                        b.mu[(t, k)] = m0 + f * (targets.mu[(t, k)] - m0);
                        b.sigma[(t, k)] = s0 * (f * (targets.sigma[(t, k)] / s0).ln()).exp();
                    }
                }
                boosted = b;
                &boosted
            }
            _ => targets,
        };
        let fit = refit(
            &RefitProblem {
                basis: &self.problem.basis,
                w_mean0: &model.0,
                w_cov0: &model.1,
                noise_var: &self.noise,
                targets,
            },
            &self.problem.refit,
        )?;
        let reach = match (&self.pass_initial, self.reach_max > 1.0) {
            (Some(init), true) => {
                self.problem
                    .marginals_of(&fit.w_mean, &fit.w_cov)
                    .ok()
                    .map(|m| {
                        (0..init.mu.nrows())
                            .map(|t| {
                                changed(init, targets, t).then(|| reach_of(init, targets, &m, t))
                            })
                            .collect()
                    })
            }
            _ => None,
        };
        if let Ok(mut g) = self.guard.lock() {
            g.last_fit = Some(fit.clone());
            if let Some(reach) = reach {
                g.reach = reach;
            }
        }
        Ok(((fit.w_mean.clone(), fit.w_cov.clone()), fit))
    }

    /// Also the stall guard ([`STALL_PATIENCE`]): measures the refitted model's total shortfall
    /// and ends the passes when the best refit is [`STALL_PATIENCE`] refits old.
    fn marginals(&self, model: &Self::Model) -> Option<Marginals> {
        // A refitted covariance without a Cholesky factor cannot start another pass.
        model.1.clone().cholesky()?;
        let m = self.problem.marginals_of(&model.0, &model.1).ok()?;
        let sets = self.sets_at(&m);
        // Σ over steps and constraints of the shortfall below the detection's threshold, and
        // the steps with some shortfall (the next detection, [`passes::violating`]).
        let per_step: Vec<(f64, bool)> = (0..sets.len())
            .into_par_iter()
            .map(|t| {
                let (set, alpha) = (&sets[t].0, &sets[t].1);
                let p = step::probabilities(set, &m.mu_at(t), &m.sigma_at(t));
                let mut short = 0.0;
                let mut violates = false;
                for (p, a) in p.iter().zip(alpha) {
                    let threshold = a - passes::redetect_slack(self.tol, *a);
                    violates |= *p < threshold || !p.is_finite();
                    short += (threshold - if p.is_finite() { *p } else { 0.0 }).max(0.0);
                }
                (short, violates)
            })
            .collect();
        let shortfall: f64 = per_step.iter().map(|s| s.0).sum();
        let violating: Vec<usize> = (0..per_step.len()).filter(|&t| per_step[t].1).collect();
        let mut g = self.guard.lock().ok()?;
        let better = g.best.as_ref().is_none_or(|b| shortfall < b.shortfall);
        if better {
            if let Some(fit) = g.last_fit.clone() {
                g.best = Some(Best { fit, shortfall });
            }
            g.since_best = 0;
        } else {
            g.since_best += 1;
            if g.since_best >= STALL_PATIENCE {
                g.stalled = true;
                return None;
            }
        }
        g.sets = Some(sets);
        g.violating = Some((m.clone(), violating));
        Some(m)
    }

    /// The steps the stall guard found violating ([`PassProblem::marginals`]), else the test
    /// of every step against its constraints' own α_j (not the targets α_j').
    fn violating_steps(&self, m: &Marginals, tol: f64) -> Option<Vec<usize>> {
        let cached = self.guard.lock().ok().and_then(|mut g| {
            g.violating
                .take()
                .filter(|(at, _)| tol.to_bits() == self.tol.to_bits() && at == m)
                .map(|(_, steps)| steps)
        });
        if cached.is_some() {
            return cached;
        }
        Some(
            (0..self.sets.len())
                .into_par_iter()
                .filter(|&t| passes::violating(&self.sets[t].0, &self.alpha[t], m, t, tol))
                .collect(),
        )
    }
}

impl TaskPasses<'_> {
    /// Every step's set with its tangent normals at `m` (the sides of `self.sides`) and the α
    /// of each constraint: [`TaskSpaceProblem::step_sets_with_ranges`] from the templates.
    fn sets_at(&self, m: &Marginals) -> Vec<(TaskSpaceSet, Vec<f64>)> {
        self.templates
            .iter()
            .enumerate()
            .map(|(t, (set, alpha))| {
                let set = self.problem.with_normals(set.clone(), t, m, &self.sides);
                (set, alpha.clone())
            })
            .collect()
    }

    /// The target margin c of the current pass.
    fn margin(&self) -> f64 {
        if self.passes_begun <= 1 {
            self.margins.0
        } else {
            self.margins.1
        }
    }
}

/// The confidence α_j' = min(α_j + c · slack_j, (1 + α_j)/2) that a pass's Optimisation 1 aims
/// at, slack_j = [`passes::redetect_slack`] of the later passes' detection (`tol` > 0): the
/// refit reaches only part of a step's change, so a step optimised to α_j exactly lands a
/// little short of it and is optimised again in the next pass, by a smaller and smaller amount.
pub(crate) fn target_alpha(alpha: &[f64], c: f64, tol: f64) -> Vec<f64> {
    alpha
        .iter()
        .map(|&a| (a + c * passes::redetect_slack(tol, a)).min(0.5 * (1.0 + a)))
        .collect()
}

/// Whether step `t`'s target differs from its pass-initial marginal.
fn changed(init: &Marginals, targets: &Marginals, t: usize) -> bool {
    (0..init.n_dofs()).any(|k| {
        // Exactly: the passes copy the initial marginals of the steps they do not target.
        init.mu[(t, k)].to_bits() != targets.mu[(t, k)].to_bits()
            || init.sigma[(t, k)].to_bits() != targets.sigma[(t, k)].to_bits()
    })
}

/// The share of step `t`'s target change that the refitted marginals `m` reached: the
/// projection of (m − init) on (target − init), μ in units of the initial σ, σ in log scale.
fn reach_of(init: &Marginals, targets: &Marginals, m: &Marginals, t: usize) -> f64 {
    let (mut num, mut den) = (0.0, 0.0);
    for k in 0..init.n_dofs() {
        let s0 = init.sigma[(t, k)];
        let dm = (targets.mu[(t, k)] - init.mu[(t, k)]) / s0;
        let am = (m.mu[(t, k)] - init.mu[(t, k)]) / s0;
        let ds = (targets.sigma[(t, k)] / s0).ln();
        let as_ = (m.sigma[(t, k)] / s0).ln();
        num += dm * am + ds * as_;
        den += dm * dm + ds * ds;
    }
    if den > 0.0 { num / den } else { 1.0 }
}

/// Whether two sets of marginals agree to rounding (relative 10⁻¹²).
fn same_marginals(a: &Marginals, b: &Marginals) -> bool {
    let close = |x: &DMatrix<f64>, y: &DMatrix<f64>| {
        x.shape() == y.shape()
            && x.iter()
                .zip(y.iter())
                .all(|(p, q)| (p - q).abs() <= 1e-12 * p.abs().max(q.abs()).max(1e-300))
    };
    close(&a.mu, &b.mu) && close(&a.sigma, &b.sigma)
}

/// What Algorithm 1 produced on a task-space problem.
#[derive(Debug, Clone)]
pub struct OursSolution {
    /// Steps optimised in some pass, ascending.
    pub feature_steps: Vec<usize>,
    /// The per-step reports of every pass, pass by pass (a step optimised in two passes has two).
    pub reports: Vec<StepReport>,
    /// Number of steps optimised in each pass (length 1 without re-detection).
    pub steps_per_pass: Vec<usize>,
    /// Why the passes ended.
    pub stop: PassStop,
    /// Steps optimised without their range constraints, which could not be met together with
    /// the obstacles there (see [`TaskSpaceProblem::solve_ours`]).
    pub range_dropped_steps: Vec<usize>,
    /// The last refit: μ_w*, Σ_w* and its residuals.
    pub refit: RefitResult,
    /// Parameter counts.
    pub parameters: ParameterCount,
    /// Wall-clock time of Optimisation 1 alone (the per-step loops of the passes).
    pub time_optimization1_s: f64,
    /// Wall-clock time of the refits, summed over the passes.
    pub time_refit_s: f64,
    /// Wall-clock time of the detection tests, summed over the passes.
    pub time_detection_s: f64,
    /// Wall-clock time of the side choice ([`TaskSpaceProblem::chosen_sides`]); it runs inside
    /// the first pass, so it is part of `time_optimization1_s`.
    pub time_sides_s: f64,
    /// The obstacles' sides and how they were chosen.
    pub sides: super::SideChoice,
    /// Wall-clock time of Optimisations 1 and 2.
    pub time_s: f64,
}
