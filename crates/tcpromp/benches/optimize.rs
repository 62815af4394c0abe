//! Algorithm 1 benchmarks: Optimisation 1 on the robot segment problem with the default
//! (DualNewton) schedule and the paper's (`StepOptions::paper`), printing evaluations, Σ KL, the
//! duality gap, the lowest probability and the lowest Monte-Carlo (10⁵) probability per schedule
//! before timing; on a segment-like joint-space problem (7 dofs, 128-corner moment matching,
//! ≥ 10 feature steps) with both inner L-BFGS back ends; and the whole method (Optimisation 1 +
//! refit) on the task-space problems of `problems/`.
//!
//! Run: `cargo bench -p tcpromp --bench optimize -- --warm-up-time 1 --measurement-time 3`

#[path = "../tests/optimize_support/segment.rs"]
mod segment;
#[path = "../tests/optimize_support/shipped.rs"]
mod shipped;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::DMatrix;
use std::hint::black_box;
use tcpromp::constraints::ConstraintSet;
use tcpromp::optimize::task_space::{TaskConstraint, TaskSpaceSet};
use tcpromp::optimize::{
    ALPHA, Algorithm1Options, InnerSolver, Marginals, StepOptions, StepStatus, optimize_marginals,
};

/// A joint-space stand-in for a segment: 7 dofs, 30 steps, per step the 7 joint ranges
/// μ⁰ ± 2σ⁰, 3 hyperspherical "obstacles" in joint space (repellers, 128 corners each) and 2
/// hyperplanes, with the mean passing near the obstacles at 10+ steps.
fn segment_like() -> (Marginals, Vec<TaskSpaceSet>) {
    let (n_steps, n) = (30, 7);
    let mu = DMatrix::from_fn(n_steps, n, |t, k| {
        -0.6 + 1.2 * t as f64 / (n_steps - 1) as f64 + 0.05 * k as f64
    });
    let sigma = DMatrix::from_fn(n_steps, n, |t, k| 0.05 + 0.01 * ((t + k) % 3) as f64);
    let marginals = Marginals::new(mu.clone(), sigma.clone()).unwrap();
    let sets = (0..n_steps)
        .map(|t| {
            let mut cs = Vec::new();
            let mut labels = Vec::new();
            for k in 0..n {
                let (m, s) = (mu[(t, k)], sigma[(t, k)]);
                cs.push(TaskConstraint::Range {
                    dim: k,
                    lo: m - 2.0 * s,
                    hi: m + 2.0 * s,
                });
                labels.push(format!("range q{k}"));
            }
            for (i, c) in [-0.25, 0.0, 0.25].iter().enumerate() {
                let center: Vec<f64> = (0..n)
                    .map(|k| c + 0.05 * k as f64 + if k == 0 { 0.3 } else { 0.0 })
                    .collect();
                cs.push(TaskConstraint::Repeller {
                    center,
                    radius: 0.3,
                });
                labels.push(format!("repeller {i}"));
            }
            for (i, (k, b)) in [(1usize, 1.2), (2, 1.3)].iter().enumerate() {
                let mut normal = vec![0.0; n];
                normal[*k] = 1.0;
                cs.push(TaskConstraint::Wall { normal, offset: *b });
                labels.push(format!("wall {i}"));
            }
            TaskSpaceSet::new(n, cs, labels)
        })
        .collect();
    (marginals, sets)
}

/// One line per schedule: evaluations, rounds, Σ KL, duality gap, lowest F and lowest
/// Monte-Carlo probability over the steps that met their constraints, and the statuses; then one
/// line per step.
fn summarize(
    name: &str,
    r: &tcpromp::optimize::MarginalsResult,
    sets: &[tcpromp::constraints::StepConstraints],
) {
    let n = r.reports.len().max(1);
    let evals: usize = r.reports.iter().map(|r| r.evaluations).sum();
    let rounds: usize = r.reports.iter().map(|r| r.outer_iterations).sum();
    let met: Vec<_> = r
        .reports
        .iter()
        .filter(|r| matches!(r.status, StepStatus::Converged | StepStatus::MaxIters))
        .collect();
    let kl: f64 = met.iter().map(|r| r.kl).sum();
    let gap: f64 = met.iter().map(|r| r.duality_gap).sum();
    let lowest = |p: &[f64]| p.iter().fold(1.0f64, |a, b| a.min(*b));
    let mut lowest_f = 1.0f64;
    let mut lowest_mc = 1.0f64;
    let mut lines = Vec::new();
    for rep in &r.reports {
        let mc =
            tcpromp::constraints::monte_carlo(&sets[rep.step], &rep.mu, &rep.sigma, 100_000, 7)
                .unwrap();
        let (f, m) = (lowest(&rep.probabilities), lowest(&mc));
        if matches!(rep.status, StepStatus::Converged | StepStatus::MaxIters) {
            lowest_f = lowest_f.min(f);
            lowest_mc = lowest_mc.min(m);
        }
        lines.push(format!(
            "    step {:>2} {:?}: rounds {} (taken back {}), evaluations {}, KL {:.4}, gap {:+.1e}, \
             lowest F {f:.4}, lowest Monte-Carlo (1e5) {m:.4}",
            rep.step,
            rep.status,
            rep.outer_iterations,
            rep.rounds_taken_back,
            rep.evaluations,
            rep.kl,
            rep.duality_gap
        ));
    }
    let count = |s: StepStatus| r.reports.iter().filter(|r| r.status == s).count();
    eprintln!(
        "{name}: {} feature steps, {evals} evaluations ({:.1} per step), {rounds} rounds; over the {} \
         steps that met α: Σ KL {kl:.4}, Σ duality gap {gap:+.2e}, lowest F {lowest_f:.4}, lowest \
         Monte-Carlo (1e5) {lowest_mc:.4}; Converged {}, MaxIters {}, Infeasible {}",
        r.reports.len(),
        evals as f64 / n as f64,
        met.len(),
        count(StepStatus::Converged),
        count(StepStatus::MaxIters),
        count(StepStatus::Infeasible)
    );
    for l in lines {
        eprintln!("{l}");
    }
}

/// Algorithm 1 on the robot segment problem (xArm7 + gripper, three obstacles, 7 joint ranges,
/// 4 walls, 2 waypoints, 8 links × 3 obstacles repellers): Optimisation 1 with the default
/// schedule and with the paper's, and the refit.
fn bench_robot(c: &mut Criterion) {
    let Some((promp, task)) = segment::for_bench() else {
        return;
    };
    let (initial, sets) = segment::prior_and_sets(&promp, &task);
    let step_constraints = segment::uniform(&sets, task.alpha);
    eprintln!(
        "robot segment: {} constraints per step",
        sets[1].n_constraints()
    );
    let presets = [
        ("default", StepOptions::default()),
        ("paper", StepOptions::paper()),
    ];
    let results: Vec<_> = presets
        .iter()
        .map(|(name, step)| {
            let opts = Algorithm1Options {
                step: step.clone(),
                sequential: false,
                ..Algorithm1Options::default()
            };
            let r = optimize_marginals(&initial, &step_constraints, &opts).unwrap();
            summarize(&format!("robot segment, {name} schedule"), &r, &sets);
            r
        })
        .collect();
    // Σ KL over the steps that every schedule met, so the sums compare like with like.
    let met = |r: &tcpromp::optimize::StepReport| {
        matches!(r.status, StepStatus::Converged | StepStatus::MaxIters)
    };
    let common: Vec<usize> = results[0]
        .reports
        .iter()
        .enumerate()
        .filter(|(i, _)| results.iter().all(|r| met(&r.reports[*i])))
        .map(|(i, _)| i)
        .collect();
    for ((name, _), r) in presets.iter().zip(&results) {
        let kl: f64 = common.iter().map(|&i| r.reports[i].kl).sum();
        eprintln!(
            "robot segment, {name} schedule: Σ KL over the {} steps every schedule met: {kl:.4}",
            common.len()
        );
    }
    let r = &results[0];
    let mut group = c.benchmark_group("algorithm1_robot_segment");
    group.sample_size(10);
    for (name, step) in &presets {
        let opts = Algorithm1Options {
            step: step.clone(),
            sequential: false,
            ..Algorithm1Options::default()
        };
        group.bench_function(format!("optimization1/{name}/rayon"), |b| {
            b.iter(|| optimize_marginals(black_box(&initial), &step_constraints, &opts).unwrap())
        });
    }
    let mut e = tcpromp::constraints::Evaluation::default();
    let (mu, sigma) = (initial.mu_at(14), initial.sigma_at(14));
    group.bench_function("one_evaluation_with_gradient", |b| {
        b.iter(|| sets[14].evaluate(black_box(&mu), &sigma, true, &mut e))
    });
    group.bench_function("refit", |b| {
        b.iter(|| {
            tcpromp::optimize::promp::refit_promp(
                &promp,
                &r.marginals,
                &tcpromp::optimize::refit::RefitOptions::default(),
            )
            .unwrap()
        })
    });
    group.finish();
}

fn bench(c: &mut Criterion) {
    let (marginals, sets) = segment_like();
    let step_constraints = segment::uniform(&sets, ALPHA);
    let features = tcpromp::optimize::feature_steps(&marginals, &step_constraints).unwrap();
    eprintln!(
        "segment-like: {} feature steps of {}",
        features.len(),
        marginals.n_steps()
    );
    let mut group = c.benchmark_group("algorithm1_segment_like");
    group.sample_size(10);
    for (name, solver) in [
        ("own_lbfgs", InnerSolver::Own),
        ("argmin_lbfgs", InnerSolver::Argmin),
    ] {
        for (schedule, step, sequential) in [
            ("default", StepOptions::default(), false),
            ("default", StepOptions::default(), true),
            ("paper", StepOptions::paper(), false),
        ] {
            let opts = Algorithm1Options {
                step: StepOptions {
                    inner_solver: solver,
                    ..step
                },
                sequential,
                ..Algorithm1Options::default()
            };
            let r = optimize_marginals(&marginals, &step_constraints, &opts).unwrap();
            let evals: usize = r.reports.iter().map(|r| r.evaluations).sum();
            let iters: usize = r.reports.iter().map(|r| r.inner_iterations).sum();
            let rounds: usize = r.reports.iter().map(|r| r.outer_iterations).sum();
            let kl: f64 = r.reports.iter().map(|r| r.kl).sum();
            let margin = r
                .reports
                .iter()
                .flat_map(|r| r.probabilities.iter().zip(&r.alpha).map(|(p, a)| p - a))
                .fold(f64::INFINITY, f64::min);
            let statuses: Vec<String> = r
                .reports
                .iter()
                .map(|r| format!("{:?}", r.status))
                .collect();
            eprintln!(
                "{name} {schedule} sequential={sequential}: {} evaluations, {iters} inner iterations, \
                 {rounds} rounds, Σ KL {kl:.4}, min F − α {margin:+.2e}, {statuses:?}",
                evals
            );
            let label = format!(
                "{name}/{schedule}/{}",
                if sequential { "1_thread" } else { "rayon" }
            );
            group.bench_function(label, |b| {
                b.iter(|| {
                    optimize_marginals(black_box(&marginals), &step_constraints, &opts).unwrap()
                })
            });
        }
    }
    group.finish();

    let mut group = c.benchmark_group("ours_task_space");
    group.sample_size(10);
    for (name, problem) in shipped::problems() {
        let opts = Algorithm1Options::default();
        group.bench_function(name, |b| {
            b.iter(|| problem.solve_ours(black_box(&opts)).unwrap())
        });
    }
    group.finish();
}

criterion_group!(benches, bench_robot, bench);
criterion_main!(benches);
