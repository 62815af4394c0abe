//! `experiment taskspace`: seeded instances of ref. \[22\]'s 2-D obstacle environment (Frank et
//! al. 2021) and the comparison of Algorithm 1 with ref. \[22\] on them, in its default setting
//! (with the joint-range constraint μ⁰ ± 2σ⁰ both methods carry) and its official one (without,
//! and with the official code's unscented transform, `CpOptions::official_code`).
//!
//! The environment (issue 10 item 2): 101 steps, 10 normalised Gaussian basis functions per
//! dimension (centres i/9, width 1/9, as `problems/make_problems.py`), a prior N(μ_w, 0.8 I)
//! fitted to a straight line and conditioned on via-points, 1–3 circular obstacles of radius
//! 0.3–0.6 near the prior's mean path, at most 10⁻³ probability of being inside an obstacle per
//! step.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | Ψ | `basis` | 101 × 10 |
//! | (t_v, y_v, r_v) | via-point | step, point, observation variance of the conditioning |
//! | c, r | obstacle | centre, radius |
//! | d | `offset` | signed distance of the centre from the mean path, along its normal |
//!
//! Instance i of seed s draws from `ChaCha8Rng::seed_from_u64(s · 1000 + i)`:
//! start (−3, U(−0.5, 0.5)), end (3, U(−0.5, 0.5)); the prior mean is the least-squares fit of
//! the line between them, Σ_w = 0.8 I; it is conditioned on the start and the end (observation
//! standard deviation 0.1) and on 1–2 interior via-points at steps U{25..75} placed
//! N(0, 0.8²) off the line (standard deviation 0.1). Obstacles: radius U(0.3, 0.6), centre at a
//! step U{20..80} of the conditioned mean path, offset d ~ U(−(r + 0.5), r + 0.5) along the
//! path's normal (|d| < r: the mean path runs through it), at least r_i + r_j + 0.2 apart, and
//! its surface at least [`VIA_CLEARANCE`] from the conditioned mean at every via-point step, the
//! start and end included (redrawn up to 200 times).

use crate::{ExperimentOptions, ExperimentSummary, Outputs, Result};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::task_space::{ProblemFile, RepellerSpec, TaskSpaceProblem, TaskSpaceReport};
use tcpromp_baselines::cpromp::{self, CpOptions};

/// Steps of the environment.
pub const N_STEPS: usize = 101;
/// Basis functions per dimension.
pub const N_BASIS: usize = 10;
/// Prior weight variance before conditioning.
pub const PRIOR_VARIANCE: f64 = 0.8;
/// Per-step bound on the probability of being inside an obstacle.
pub const VIOLATION_MAX: f64 = 1e-3;
/// Least distance of an obstacle's surface from the conditioned mean at every via-point step:
/// twice the via-points' observation standard deviation (0.1), so the demonstrated via-point
/// region (its 2σ disc) is free. A via-point inside an obstacle contradicts the task: on
/// `gen_s1_06` of the first generator (no such rule) the prior's range box μ⁰ ± 2σ⁰ at the
/// via-point step lay entirely inside the obstacle, so no distribution meets the range and the
/// per-step bound there (ours, ref. \[22\] and ref. \[22\]-official all failed the sampling
/// verification).
pub const VIA_CLEARANCE: f64 = 0.2;
/// Instances of a full run.
pub const DEFAULT_COUNT: usize = 30;
/// Instances of a quick run.
pub const QUICK_COUNT: usize = 3;

/// The basis Ψ: normalised Gaussians, centres i/(K − 1), width 1/(K − 1), phase t/(T − 1).
pub fn basis() -> DMatrix<f64> {
    let k = N_BASIS as f64 - 1.0;
    let mut psi = DMatrix::from_fn(N_STEPS, N_BASIS, |t, i| {
        let z = t as f64 / (N_STEPS as f64 - 1.0);
        (-0.5 * ((z - i as f64 / k) * k).powi(2)).exp()
    });
    for mut row in psi.row_iter_mut() {
        let s = row.sum();
        row /= s;
    }
    psi
}

/// Conditions the dimension block (`w`, `cov`) on ψ_tᵀw = `y` observed with variance `r`.
fn condition(w: &mut DVector<f64>, cov: &mut DMatrix<f64>, psi_t: &DVector<f64>, y: f64, r: f64) {
    let s = &*cov * psi_t;
    let denom = psi_t.dot(&s) + r;
    let gain = &s / denom;
    *w += &gain * (y - psi_t.dot(w));
    *cov -= &gain * s.transpose();
    // Symmetric in rounding.
    let sym = (&*cov + cov.transpose()) * 0.5;
    *cov = sym;
}

/// Instance `index` of `seed` (module header).
pub fn generate(seed: u64, index: usize) -> ProblemFile {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(1000).wrapping_add(index as u64));
    let psi = basis();
    let start = [-3.0, rng.random_range(-0.5..0.5)];
    let end = [3.0, rng.random_range(-0.5..0.5)];
    let line = |t: usize, k: usize| {
        let s = t as f64 / (N_STEPS as f64 - 1.0);
        start[k] + s * (end[k] - start[k])
    };
    // Least-squares fit of the line (tiny ridge), per dimension.
    let ata = psi.transpose() * &psi + DMatrix::identity(N_BASIS, N_BASIS) * 1e-9;
    let chol = ata.cholesky().expect("ΨᵀΨ + ridge is positive definite");
    let off = Normal::new(0.0, 0.8).expect("valid");
    let n_via = rng.random_range(1..=2usize);
    let mut vias: Vec<(usize, [f64; 2])> = vec![(0, start), (N_STEPS - 1, end)];
    for _ in 0..n_via {
        let t = rng.random_range(25..=75usize);
        let p = [line(t, 0), line(t, 1) + off.sample(&mut rng)];
        vias.push((t, p));
    }
    let mut w_mean = Vec::new();
    let mut blocks = Vec::new();
    for k in 0..2 {
        let y = DVector::from_fn(N_STEPS, |t, _| line(t, k));
        let mut w = chol.solve(&(psi.transpose() * y));
        let mut cov = DMatrix::identity(N_BASIS, N_BASIS) * PRIOR_VARIANCE;
        for (t, p) in &vias {
            let psi_t = psi.row(*t).transpose();
            condition(&mut w, &mut cov, &psi_t, p[k], 0.1 * 0.1);
        }
        w_mean.extend(w.iter().copied());
        blocks.push(cov);
    }
    let n_w = 2 * N_BASIS;
    let mut w_cov = vec![vec![0.0; n_w]; n_w];
    for (k, b) in blocks.iter().enumerate() {
        for i in 0..N_BASIS {
            for j in 0..N_BASIS {
                w_cov[k * N_BASIS + i][k * N_BASIS + j] = b[(i, j)];
            }
        }
    }
    // The conditioned mean path, for the obstacles.
    let wm = DVector::from_vec(w_mean.clone());
    let path: Vec<[f64; 2]> = (0..N_STEPS)
        .map(|t| {
            let row = psi.row(t);
            [
                row.dot(&wm.rows(0, N_BASIS).transpose()),
                row.dot(&wm.rows(N_BASIS, N_BASIS).transpose()),
            ]
        })
        .collect();
    let n_obstacles = rng.random_range(1..=3usize);
    let mut repellers: Vec<RepellerSpec> = Vec::new();
    for _ in 0..200 {
        if repellers.len() == n_obstacles {
            break;
        }
        let r: f64 = rng.random_range(0.3..0.6);
        let t = rng.random_range(20..=80usize);
        let d: f64 = rng.random_range(-(r + 0.5)..(r + 0.5));
        let (a, b) = (path[t - 1], path[t + 1]);
        let (ux, uy) = (b[0] - a[0], b[1] - a[1]);
        let un = (ux * ux + uy * uy).sqrt().max(1e-12);
        let c = [path[t][0] - d * uy / un, path[t][1] + d * ux / un];
        let clear = repellers.iter().all(|o| {
            let dist = ((o.center[0] - c[0]).powi(2) + (o.center[1] - c[1]).powi(2)).sqrt();
            dist >= o.radius + r + 0.2
        }) && vias.iter().all(|(tv, _)| {
            // The conditioned mean at a via-point step, with its 2σ observation disc, stays
            // outside the obstacle (module header).
            let q = path[*tv];
            (q[0] - c[0]).hypot(q[1] - c[1]) >= r + VIA_CLEARANCE
        });
        if clear {
            repellers.push(RepellerSpec {
                center: c.to_vec(),
                radius: r,
            });
        }
    }
    ProblemFile {
        name: Some(format!("gen_s{seed}_{index:02}")),
        n_dims: 2,
        basis: psi
            .row_iter()
            .map(|r| r.iter().copied().collect())
            .collect(),
        w_mean,
        w_cov,
        repellers,
        walls: Vec::new(),
        waypoints: Vec::new(),
        violation_probability_max: VIOLATION_MAX,
    }
}

/// One method's result on one instance.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    /// Instance name.
    pub instance: String,
    /// "ours", "ref22" (default: with the range constraint) or "ref22-official" (without).
    pub method: String,
    /// Optimisation time (s), sampling excluded.
    pub time_s: f64,
    /// Monte-Carlo share of trajectories inside some obstacle at some step.
    pub union_violation: f64,
    /// Largest per-step Monte-Carlo share inside an obstacle.
    pub step_violation_max: f64,
    /// KL to the prior over the weights.
    pub kl: f64,
    /// The method's own claim that every constraint is met (an estimate, not the check).
    pub claims_feasible: bool,
    /// The sampling verdict (`optimize::verify`): every constraint at every step holds within
    /// 3 SE on the same samples. `tcpromp optimize` exits 0 only when it is true.
    pub verified: bool,
}

impl Row {
    fn of(instance: &str, method: &str, r: &TaskSpaceReport) -> Self {
        Self {
            instance: instance.to_string(),
            method: method.to_string(),
            time_s: r.time_s,
            union_violation: r.violation_rate,
            step_violation_max: r.step_violation_max,
            kl: r.kl,
            claims_feasible: r.estimated_all_feasible,
            verified: r.verification.passed,
        }
    }
}

/// Item 2's targets for ours against ref. \[22\] (default setting) on one instance.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct Targets {
    /// Ours' union violation ≤ max(2 × ref. \[22\]'s, 2·10⁻³).
    pub union: bool,
    /// Ours' KL ≤ 2 × ref. \[22\]'s.
    pub kl: bool,
    /// Ours' time ≤ ref. \[22\]'s.
    pub time: bool,
}

impl Targets {
    /// The targets of `ours` against `reference`.
    pub fn of(ours: &Row, reference: &Row) -> Self {
        Self {
            union: ours.union_violation <= (2.0 * reference.union_violation).max(2e-3),
            kl: ours.kl <= 2.0 * reference.kl,
            time: ours.time_s <= reference.time_s,
        }
    }
}

/// Runs ours, ref. \[22\] default and ref. \[22\] official on one problem, one after another,
/// each with its sampling verification; then `time_repeats − 1` more rounds of the three
/// optimisations alone (interleaved, so a load on the machine falls on all three alike), and
/// each row's time is the median over the `time_repeats` runs (the results are deterministic;
/// only the time varies).
///
/// # Errors
/// A method's error (inconsistent input, a result without Cholesky factor).
pub fn compare(
    problem: &TaskSpaceProblem,
    instance: &str,
    n_samples: usize,
    seed: u64,
    time_repeats: usize,
) -> Result<[Row; 3]> {
    let opts = Algorithm1Options::default();
    let ours = problem.run_ours(&opts, n_samples, seed)?;
    let mut with_range = problem.clone();
    with_range.range_constraints = true;
    let ref22 = cpromp::task_space::run(&with_range, &CpOptions::default(), n_samples, seed)?;
    let mut official = problem.clone();
    official.range_constraints = false;
    let ref22_off =
        cpromp::task_space::run(&official, &CpOptions::official_code(), n_samples, seed)?;
    let mut rows = [
        Row::of(instance, "ours", &ours),
        Row::of(instance, "ref22", &ref22),
        Row::of(instance, "ref22-official", &ref22_off),
    ];
    let mut times: [Vec<f64>; 3] = rows.clone().map(|r| vec![r.time_s]);
    for _ in 1..time_repeats.max(1) {
        times[0].push(problem.solve_ours(&opts)?.time_s);
        times[1].push(time_ref22(&with_range, &CpOptions::default())?);
        times[2].push(time_ref22(&official, &CpOptions::official_code())?);
    }
    for (row, t) in rows.iter_mut().zip(&mut times) {
        t.sort_by(f64::total_cmp);
        row.time_s = t[t.len() / 2];
    }
    Ok(rows)
}

/// The timed region of `cpromp::task_space::run` (constraint sets and the optimisation, no
/// sampling) once more, for the repeated timings of [`compare`].
fn time_ref22(problem: &TaskSpaceProblem, opts: &CpOptions) -> Result<f64> {
    let start = std::time::Instant::now();
    let sets = cpromp::task_space::step_constraints(problem);
    let noise = vec![0.0; problem.n_dims()];
    let cp = cpromp::CpProblem {
        basis: &problem.basis,
        w_mean0: &problem.w_mean,
        w_cov0: &problem.w_cov,
        noise_var: &noise,
        steps: sets
            .iter()
            .map(|s| s as &dyn cpromp::UtConstraints)
            .collect(),
    };
    cpromp::optimize(&cp, opts)?;
    Ok(start.elapsed().as_secs_f64())
}

/// Timed runs per method and instance in a full run (the median is reported); 1 in a quick run.
pub const TIME_REPEATS: usize = 5;

/// Writes the instances (`gen_XX.json`), `comparison.json` and `comparison.md` into the output
/// folder and returns the table as the summary.
///
/// # Errors
/// As [`compare`], and the writes' I/O errors.
pub fn run(opts: &ExperimentOptions) -> Result<ExperimentSummary> {
    let count = opts.configurations.unwrap_or(if opts.quick {
        QUICK_COUNT
    } else {
        DEFAULT_COUNT
    });
    let n_samples = if opts.quick { 20_000 } else { 100_000 };
    let repeats = if opts.quick { 1 } else { TIME_REPEATS };
    let mut out = Outputs::new(&opts.out_dir);
    let mut rows = Vec::new();
    let mut targets = Vec::new();
    for i in 0..count {
        let file = generate(opts.seed, i);
        let name = file.name.clone().unwrap_or_default();
        out.write(
            &format!("{name}.json"),
            serde_json::to_string(&file).expect("serialisable") + "\n",
        )?;
        let problem = TaskSpaceProblem::new(file)?;
        let r = compare(&problem, &name, n_samples, opts.seed, repeats)?;
        targets.push((name, Targets::of(&r[0], &r[1])));
        rows.extend(r);
    }
    let text = table(&rows, &targets, n_samples, repeats);
    out.write(
        "comparison.json",
        serde_json::to_string_pretty(&serde_json::json!({
            "seed": opts.seed,
            "n_samples": n_samples,
            "time_repeats": repeats,
            "rows": rows,
            "targets": targets,
        }))
        .expect("serialisable")
            + "\n",
    )?;
    out.write("comparison.md", text.clone())?;
    Ok(ExperimentSummary {
        files: out.into_files(),
        text,
    })
}

/// The comparison as a Markdown table with the targets and a count of the instances meeting
/// each.
pub fn table(
    rows: &[Row],
    targets: &[(String, Targets)],
    n_samples: usize,
    time_repeats: usize,
) -> String {
    let mut s = String::from(
        "| instance | method | time (ms) | union violation | worst per-step violation | KL | claims feasible (estimate) | verified (sampling) |\n\
         |---|---|---:|---:|---:|---:|---|---|\n",
    );
    for r in rows {
        s += &format!(
            "| {} | {} | {:.1} | {:.4} | {:.5} | {:.3} | {} | {} |\n",
            r.instance,
            r.method,
            r.time_s * 1e3,
            r.union_violation,
            r.step_violation_max,
            r.kl,
            r.claims_feasible,
            r.verified
        );
    }
    let n = targets.len();
    let count = |f: &dyn Fn(&Targets) -> bool| targets.iter().filter(|(_, t)| f(t)).count();
    s += &format!(
        "\nMonte-Carlo with {n_samples} trajectories per result; times are medians of \
         {time_repeats} runs (optimisation only, the three methods interleaved). Ours against ref. [22] (default \
         setting), per instance: union violation ≤ max(2 × ref. [22]'s, 2e-3) on {} of {n}; \
         KL ≤ 2 × ref. [22]'s on {} of {n}; time ≤ ref. [22]'s on {} of {n}; all three on {} of {n}.\n",
        count(&|t| t.union),
        count(&|t| t.kl),
        count(&|t| t.time),
        count(&|t| t.union && t.kl && t.time),
    );
    let ours_ms: Vec<f64> = rows
        .iter()
        .filter(|r| r.method == "ours")
        .map(|r| r.time_s * 1e3)
        .collect();
    s += &format!(
        "Ours ≤ 20 ms on {} of {}; sampling verification passed by ours on {}, ref. [22] on {}, \
         ref. [22]-official on {}.\n",
        ours_ms.iter().filter(|&&t| t <= 20.0).count(),
        ours_ms.len(),
        rows.iter()
            .filter(|r| r.method == "ours" && r.verified)
            .count(),
        rows.iter()
            .filter(|r| r.method == "ref22" && r.verified)
            .count(),
        rows.iter()
            .filter(|r| r.method == "ref22-official" && r.verified)
            .count(),
    );
    let fails: Vec<&str> = targets
        .iter()
        .filter(|(_, t)| !(t.union && t.kl && t.time))
        .map(|(n, _)| n.as_str())
        .collect();
    if !fails.is_empty() {
        s += &format!("Instances missing a target: {}.\n", fails.join(", "));
    }
    s
}
