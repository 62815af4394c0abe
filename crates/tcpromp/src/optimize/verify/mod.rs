//! Sampling verification of a final ProMP: a seeded Monte-Carlo check of every chance
//! constraint at every step, the ground truth behind every "success" of Algorithm 1 and of
//! ref. \[22\] (issue 10 item 1, method.md §5 "every feasibility claim is confirmed by sampling").
//!
//! Whole trajectories are sampled from the *weight* distribution, w = μ_w + L z with L Lᵀ = Σ_w
//! and z ~ N(0, I), so the correlations between steps and between dofs are those of the ProMP
//! (the moment matching of Optimisation 1 treats the dofs as independent; this check does not).
//! Observation noise ε_n ~ N(0, Σ_n) is added per step when the ProMP has any. For every step t
//! and constraint j the share p̂_{t,j} of trajectories for which the constraint holds at step t is
//! counted, with its standard error SE = √(p̂(1 − p̂)/n). The verdict is *passed* only when every
//! p̂_{t,j} ≥ α_j − k·SE (k = [`VerifyOptions::se_factor`], 3 by default; for obstacle problems α_j
//! is the per-step bound 1 − p_max); otherwise every (constraint, step) pair that falls short is
//! listed. Per constraint kind it also gives the union over whole trajectories: the share of
//! trajectories that violate some constraint of that kind at some step.
//!
//! Speed: samples are drawn in fixed chunks of [`CHUNK`] (so the result depends on the seed only,
//! not on the thread count), chunk c from `ChaCha8Rng` seeded with the seed on stream c. Inside a
//! chunk the weights are one matrix product W = Z Lᵀ and each dof's trajectories one more,
//! Xᵀ_k = W_k Ψᵀ (`CHUNK × n_steps`, a column per step), so a step's samples are contiguous and the
//! task-space checks are loops over them that the compiler vectorises.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | n | [`VerifyOptions::n_samples`] | sampled trajectories (≥ [`MIN_SAMPLES`] for a verdict) |
//! | Ψ | `basis` | `n_steps × n_basis`, shared by every dof |
//! | μ_w, L | `w_mean`, `w_factor` | weight mean and a factor with L Lᵀ = Σ_w |
//! | σ_n² | `noise_var` | per-dof observation noise added to every step |
//! | p̂_{t,j}, SE | [`StepCheck::probability`], [`StepCheck::standard_error`] | share that holds, its standard error |
//! | α_j | [`StepCheck::alpha`] | required confidence of constraint j |
//! | k | [`VerifyOptions::se_factor`] | pass when p̂ ≥ α − k·SE |

use super::Marginals;
use crate::constraints::{ConstraintSet, StepConstraints, TaskConstraints};
use crate::robot::Kinematics;
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

mod robot;
mod task_space;
#[cfg(test)]
mod tests;

pub use robot::{RobotConstraints, verify_robot};
pub use task_space::TaskSpaceConstraints;

/// The fewest samples a verdict is given for: at 10⁴ the standard error of a 10⁻³ violation
/// share is 3.2·10⁻⁴, so a per-step bound of 10⁻³ is resolved to about a factor 2.
pub const MIN_SAMPLES: usize = 10_000;

/// Samples per chunk: each chunk is seeded on its own stream, so results depend on the seed only.
pub const CHUNK: usize = 512;

/// Settings of the verification.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct VerifyOptions {
    /// Number of sampled trajectories (every step sees all of them), ≥ [`MIN_SAMPLES`].
    pub n_samples: usize,
    /// Seed of the sampler.
    pub seed: u64,
    /// k of the pass test p̂ ≥ α − k·SE.
    pub se_factor: f64,
}

impl Default for VerifyOptions {
    /// 10⁵ samples, seed 1, k = 3.
    fn default() -> Self {
        Self {
            n_samples: 100_000,
            seed: 1,
            se_factor: 3.0,
        }
    }
}

/// What a constraint constrains (for the per-kind union rates).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ConstraintKind {
    /// A dof (joint, or task dimension) within its range.
    Range,
    /// Outside an obstacle (task-space repeller, or one link–obstacle pair of the robot).
    Repeller,
    /// On the allowed side of a wall.
    Wall,
    /// Within the tolerance of a waypoint.
    Waypoint,
}

impl ConstraintKind {
    /// Every kind, in the order of [`Verification::kinds`].
    pub const ALL: [ConstraintKind; 4] = [
        ConstraintKind::Range,
        ConstraintKind::Repeller,
        ConstraintKind::Wall,
        ConstraintKind::Waypoint,
    ];

    fn bit(self) -> u64 {
        1 << (self as u64)
    }
}

/// The constraints of one step as the verifier sees them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepDescription {
    /// Label of every constraint.
    pub labels: Vec<String>,
    /// Kind of every constraint.
    pub kinds: Vec<ConstraintKind>,
    /// α_j of every constraint.
    pub alpha: Vec<f64>,
}

/// A family of per-step constraints that can be checked on a batch of sampled points.
pub trait SampledConstraints: Sync {
    /// Number of dofs of a point.
    fn n_dofs(&self) -> usize;
    /// The constraints of step `t`.
    fn describe(&self, t: usize) -> &StepDescription;
    /// Checks the batch of points `x[k][b]` (dof k, sample b; every slice has the same length B)
    /// at step `t`: adds to `holds[j]` the number of points at which constraint j holds, and sets
    /// in `violated[b]` the bit of the kind of every constraint that point b violates.
    fn check(&self, t: usize, x: &[&[f64]], holds: &mut [u64], violated: &mut [u64]);
}

/// The sampled distribution: a ProMP's weights (any factor L with L Lᵀ = Σ_w) and basis.
pub struct WeightSampler<'a> {
    /// Ψ, `n_steps × n_basis`.
    pub basis: &'a DMatrix<f64>,
    /// μ_w, dof-major, `n_dofs · n_basis`.
    pub w_mean: &'a DVector<f64>,
    /// L with L Lᵀ = Σ_w, square of the same size (lower-triangular or not).
    pub w_factor: &'a DMatrix<f64>,
    /// σ_n² per dof (zeros for none).
    pub noise_var: &'a [f64],
}

/// One step's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepCheck {
    /// Step index t.
    pub step: usize,
    /// Label of every constraint of the step.
    pub labels: Vec<String>,
    /// α_j.
    pub alpha: Vec<f64>,
    /// p̂_{t,j}: share of the sampled trajectories for which constraint j holds at step t.
    pub probability: Vec<f64>,
    /// √(p̂(1 − p̂)/n).
    pub standard_error: Vec<f64>,
}

/// A (constraint, step) pair whose sampled probability falls short of α − k·SE.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shortfall {
    /// Step index t.
    pub step: usize,
    /// The constraint's label.
    pub constraint: String,
    /// Its kind.
    pub kind: ConstraintKind,
    /// α_j.
    pub alpha: f64,
    /// p̂_{t,j}.
    pub probability: f64,
    /// Its standard error.
    pub standard_error: f64,
}

/// Per constraint kind: violation shares over whole trajectories and per step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KindRates {
    /// The kind.
    pub kind: ConstraintKind,
    /// Share of trajectories that violate some constraint of the kind at some step (the union
    /// over steps and constraints).
    pub union_violation_rate: f64,
    /// Largest share, over the steps, of trajectories violating some constraint of the kind at
    /// that one step.
    pub step_violation_max: f64,
    /// The step of `step_violation_max`.
    pub step_violation_max_step: usize,
    /// Sum over the steps of the per-step shares (the union bound, ≥ the union).
    pub step_violation_sum: f64,
}

/// The sampling verdict on a final ProMP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    /// True only when every constraint at every step has p̂ ≥ α − k·SE.
    pub passed: bool,
    /// Sampled trajectories.
    pub n_samples: usize,
    /// Seed of the sampler.
    pub seed: u64,
    /// k of the pass test.
    pub se_factor: f64,
    /// Every (constraint, step) pair that falls short, by step.
    pub shortfalls: Vec<Shortfall>,
    /// The pair with the smallest p̂ − α (a shortfall when the verdict failed), if any.
    pub tightest: Option<Shortfall>,
    /// Share of trajectories that enter some obstacle at some step (0 without obstacles).
    pub obstacle_union_violation_rate: f64,
    /// Per kind present in the problem: union and per-step violation shares.
    pub kinds: Vec<KindRates>,
    /// Every step's probabilities and standard errors.
    pub steps: Vec<StepCheck>,
    /// Wall-clock time of the verification (s).
    pub time_s: f64,
}

impl Verification {
    /// The rates of one kind, if the problem has constraints of that kind.
    pub fn kind(&self, kind: ConstraintKind) -> Option<&KindRates> {
        self.kinds.iter().find(|k| k.kind == kind)
    }

    /// A one-line summary of why the verdict failed (empty when it passed).
    pub fn shortfall_summary(&self, max_listed: usize) -> String {
        let mut s: Vec<String> = self
            .shortfalls
            .iter()
            .take(max_listed)
            .map(|f| {
                format!(
                    "step {} {}: {:.5} < {} (SE {:.1e})",
                    f.step, f.constraint, f.probability, f.alpha, f.standard_error
                )
            })
            .collect();
        if self.shortfalls.len() > max_listed {
            s.push(format!("{} more", self.shortfalls.len() - max_listed));
        }
        s.join("; ")
    }
}

/// Raw counts of a sampling run.
struct Counts {
    /// Per step, per constraint: trajectories for which it holds.
    holds: Vec<Vec<u64>>,
    /// Per step, per kind: trajectories violating some constraint of the kind at that step.
    step_any: Vec<[u64; 4]>,
    /// Per kind: trajectories violating some constraint of the kind at some step.
    union: [u64; 4],
}

fn validate_sampler(s: &WeightSampler<'_>, n_dofs: usize) -> Result<()> {
    let n_w = n_dofs * s.basis.ncols();
    let checks = [
        ("w_mean", n_w, s.w_mean.len()),
        ("w_factor rows", n_w, s.w_factor.nrows()),
        ("w_factor columns", n_w, s.w_factor.ncols()),
        ("noise_var", n_dofs, s.noise_var.len()),
    ];
    for (what, expected, found) in checks {
        if expected != found {
            return Err(Error::DimensionMismatch {
                what: format!("verification: {what}"),
                expected,
                found,
            });
        }
    }
    crate::error::ensure_finite("verification w_mean", s.w_mean.as_slice())?;
    crate::error::ensure_finite("verification w_factor", s.w_factor.as_slice())?;
    crate::error::ensure_finite("verification noise_var", s.noise_var)?;
    if let Some(k) = s.noise_var.iter().position(|v| *v < 0.0) {
        return Err(Error::invalid(
            "verification noise_var",
            format!("entry {k} is negative"),
        ));
    }
    Ok(())
}

/// Draws `n_samples` trajectories and counts, per step and constraint, where they hold.
fn count<C: SampledConstraints + ?Sized>(
    sampler: &WeightSampler<'_>,
    c: &C,
    n_samples: usize,
    seed: u64,
) -> Result<Counts> {
    let nd = c.n_dofs();
    validate_sampler(sampler, nd)?;
    let (t_n, k_b) = sampler.basis.shape();
    let n_w = nd * k_b;
    let psi_t = sampler.basis.transpose();
    let l_t = sampler.w_factor.transpose();
    let noise_sd: Vec<f64> = sampler.noise_var.iter().map(|v| v.sqrt()).collect();
    let sizes: Vec<usize> = (0..t_n).map(|t| c.describe(t).labels.len()).collect();
    let empty = || Counts {
        holds: sizes.iter().map(|&n| vec![0; n]).collect(),
        step_any: vec![[0; 4]; t_n],
        union: [0; 4],
    };
    let n_chunks = n_samples.div_ceil(CHUNK);
    /// Per-thread buffers, reused from chunk to chunk (gemm with β = 0 overwrites them).
    struct Scratch {
        z: DMatrix<f64>,
        w: DMatrix<f64>,
        xs: Vec<DMatrix<f64>>,
        step_mask: Vec<u64>,
        traj_mask: Vec<u64>,
    }
    let scratch = |b_n: usize| Scratch {
        z: DMatrix::zeros(b_n, n_w),
        w: DMatrix::zeros(b_n, n_w),
        xs: (0..nd).map(|_| DMatrix::zeros(b_n, t_n)).collect(),
        step_mask: vec![0; b_n],
        traj_mask: vec![0; b_n],
    };
    let merge = |mut a: Counts, b: &Counts| {
        for (x, y) in a.holds.iter_mut().zip(&b.holds) {
            x.iter_mut().zip(y).for_each(|(x, y)| *x += y);
        }
        for (x, y) in a.step_any.iter_mut().zip(&b.step_any) {
            x.iter_mut().zip(y).for_each(|(x, y)| *x += y);
        }
        a.union.iter_mut().zip(&b.union).for_each(|(x, y)| *x += y);
        a
    };
    let counts = (0..n_chunks)
        .into_par_iter()
        .fold(
            || (None::<Scratch>, empty()),
            |(sc, mut out), chunk| {
                let b_n = CHUNK.min(n_samples - chunk * CHUNK);
                let mut sc = match sc {
                    Some(sc) if sc.z.nrows() == b_n => sc,
                    _ => scratch(b_n),
                };
                let mut rng = ChaCha8Rng::seed_from_u64(seed);
                rng.set_stream(chunk as u64);
                sc.z.iter_mut()
                    .for_each(|v| *v = rng.sample(StandardNormal));
                sc.w.gemm(1.0, &sc.z, &l_t, 0.0);
                for (j, mut col) in sc.w.column_iter_mut().enumerate() {
                    col.add_scalar_mut(sampler.w_mean[j]);
                }
                // xs[k] = W_k Ψᵀ, `b_n × n_steps`: column t holds every sample's dof k at step t.
                for (k, x) in sc.xs.iter_mut().enumerate() {
                    x.gemm(1.0, &sc.w.columns(k * k_b, k_b), &psi_t, 0.0);
                    if noise_sd[k] > 0.0 {
                        x.iter_mut()
                            .for_each(|v| *v += noise_sd[k] * rng.sample::<f64, _>(StandardNormal));
                    }
                }
                let Scratch {
                    xs,
                    step_mask,
                    traj_mask,
                    ..
                } = &mut sc;
                traj_mask.fill(0);
                let mut cols: Vec<&[f64]> = Vec::with_capacity(xs.len());
                for t in 0..t_n {
                    cols.clear();
                    cols.extend(xs.iter().map(|x| &x.as_slice()[t * b_n..(t + 1) * b_n]));
                    // `step_mask` is all zero here (allocated so, cleared by the pass below).
                    c.check(t, &cols, &mut out.holds[t], step_mask);
                    // One pass: the four kinds' counts, the trajectory masks, and the step
                    // mask cleared for the next step.
                    let mut any = [0u64; 4];
                    for (tm, sm) in traj_mask.iter_mut().zip(step_mask.iter_mut()) {
                        let m = std::mem::take(sm);
                        *tm |= m;
                        for (kind, a) in any.iter_mut().enumerate() {
                            *a += (m >> kind) & 1;
                        }
                    }
                    for (total, a) in out.step_any[t].iter_mut().zip(any) {
                        *total += a;
                    }
                }
                for (kind, u) in out.union.iter_mut().enumerate() {
                    *u += traj_mask.iter().map(|m| (m >> kind) & 1).sum::<u64>();
                }
                (Some(sc), out)
            },
        )
        .map(|(_, out)| out)
        .reduce(empty, |a, b| merge(a, &b));
    Ok(counts)
}

/// Per-kind rates from the counts (only the kinds some step has).
fn kind_rates<C: SampledConstraints + ?Sized>(c: &C, counts: &Counts, n: usize) -> Vec<KindRates> {
    let f = |k: u64| k as f64 / n as f64;
    ConstraintKind::ALL
        .iter()
        .filter(|kind| (0..counts.step_any.len()).any(|t| c.describe(t).kinds.contains(kind)))
        .map(|&kind| {
            let i = kind as usize;
            let (worst_step, worst) = counts
                .step_any
                .iter()
                .enumerate()
                .map(|(t, a)| (t, a[i]))
                .fold((0, 0), |best, x| if x.1 > best.1 { x } else { best });
            KindRates {
                kind,
                union_violation_rate: f(counts.union[i]),
                step_violation_max: f(worst),
                step_violation_max_step: worst_step,
                step_violation_sum: counts.step_any.iter().map(|a| f(a[i])).sum(),
            }
        })
        .collect()
}

/// Samples trajectories from `sampler` and checks every constraint of `c` at every step.
///
/// # Errors
/// [`Error::InvalidInput`] for fewer than [`MIN_SAMPLES`] samples or a `se_factor` that is not
/// finite and ≥ 0; [`Error::DimensionMismatch`] / [`Error::NotFinite`] for an inconsistent
/// sampler.
pub fn verify<C: SampledConstraints + ?Sized>(
    sampler: &WeightSampler<'_>,
    c: &C,
    opts: &VerifyOptions,
) -> Result<Verification> {
    let start = std::time::Instant::now();
    if opts.n_samples < MIN_SAMPLES {
        return Err(Error::invalid(
            "verification samples",
            format!(
                "{} is below the {MIN_SAMPLES} per step a verdict needs",
                opts.n_samples
            ),
        ));
    }
    if !(opts.se_factor >= 0.0 && opts.se_factor.is_finite()) {
        return Err(Error::invalid(
            "verification se_factor",
            format!("{}: expected a finite k ≥ 0", opts.se_factor),
        ));
    }
    let n = opts.n_samples;
    let counts = count(sampler, c, n, opts.seed)?;
    let mut steps = Vec::with_capacity(counts.holds.len());
    let mut shortfalls = Vec::new();
    let mut tightest: Option<(f64, Shortfall)> = None;
    for (t, holds) in counts.holds.iter().enumerate() {
        let d = c.describe(t);
        let probability: Vec<f64> = holds.iter().map(|&h| h as f64 / n as f64).collect();
        let standard_error: Vec<f64> = probability
            .iter()
            .map(|p| (p * (1.0 - p) / n as f64).sqrt())
            .collect();
        for j in 0..probability.len() {
            let (p, se, a) = (probability[j], standard_error[j], d.alpha[j]);
            let pair = || Shortfall {
                step: t,
                constraint: d.labels[j].clone(),
                kind: d.kinds[j],
                alpha: a,
                probability: p,
                standard_error: se,
            };
            if p < a - opts.se_factor * se {
                shortfalls.push(pair());
            }
            if tightest.as_ref().is_none_or(|(m, _)| p - a < *m) {
                tightest = Some((p - a, pair()));
            }
        }
        steps.push(StepCheck {
            step: t,
            labels: d.labels.clone(),
            alpha: d.alpha.clone(),
            probability,
            standard_error,
        });
    }
    let kinds = kind_rates(c, &counts, n);
    let obstacle_union_violation_rate = kinds
        .iter()
        .find(|k| k.kind == ConstraintKind::Repeller)
        .map_or(0.0, |k| k.union_violation_rate);
    Ok(Verification {
        passed: shortfalls.is_empty(),
        n_samples: n,
        seed: opts.seed,
        se_factor: opts.se_factor,
        shortfalls,
        tightest: tightest.map(|(_, s)| s),
        obstacle_union_violation_rate,
        kinds,
        steps,
        time_s: start.elapsed().as_secs_f64(),
    })
}

/// Violation shares by kind without a verdict (any number of samples ≥ 1), for reports and
/// tests that only need the rates.
///
/// # Errors
/// [`Error::InvalidInput`] for 0 samples; as [`verify`] for an inconsistent sampler.
pub fn rates<C: SampledConstraints + ?Sized>(
    sampler: &WeightSampler<'_>,
    c: &C,
    n_samples: usize,
    seed: u64,
) -> Result<Vec<KindRates>> {
    if n_samples == 0 {
        return Err(Error::invalid("Monte-Carlo samples", "must be at least 1"));
    }
    let counts = count(sampler, c, n_samples, seed)?;
    Ok(kind_rates(c, &counts, n_samples))
}

/// A factor F with F Fᵀ = Σ for sampling: the Cholesky factor, or, when rounding makes Σ
/// numerically indefinite, V·diag(√max(λ, 0)) from its eigendecomposition (sampling only needs
/// F Fᵀ = Σ, not a triangular F; nothing is added to Σ).
///
/// # Errors
/// [`Error::NotPositiveDefinite`] when Σ has a clearly negative eigenvalue.
pub fn sampling_factor(cov: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    if let Some(c) = cov.clone().cholesky() {
        return Ok(c.l());
    }
    let eig = cov.clone().symmetric_eigen();
    let floor = -1e-9 * eig.eigenvalues.amax().max(1e-300);
    if eig.eigenvalues.iter().any(|v| *v < floor || !v.is_finite()) {
        return Err(Error::NotPositiveDefinite {
            what: "optimised w_cov".into(),
            reason: "has a clearly negative eigenvalue".into(),
        });
    }
    let d = eig.eigenvalues.map(|v| v.max(0.0).sqrt());
    Ok(&eig.eigenvectors * DMatrix::from_diagonal(&d))
}
