//! Ref. \[22\]'s constrained ProMPs: one loss evaluation and a whole run on a Table 4 segment
//! problem, and ours (Algorithm 1 + refit) against ref. \[22\] on the task-space problems, in the
//! same run.
//!
//! Run: `cargo bench -p tcpromp-baselines --bench cpromp -- --warm-up-time 1 --measurement-time 3`
//! (a filter such as `segment` or `ours_vs_cpromp` selects groups). The whole run at the default
//! budget takes tens of seconds, so it is timed once, outside criterion, and only when the
//! filter names it: `cargo bench -p tcpromp-baselines --bench cpromp -- segment_full_run`.
//! `CPROMP_SCENARIO=single` (or segment_2, segment_3) runs these two on another scenario.
//! On a shared machine the wall-clock time depends on the load, so `segment_cpu` (300 loss
//! evaluations with gradient) and `segment_full_run` also print the process CPU time (user +
//! system, all threads, from `/proc/self/stat`; Linux only, otherwise not printed).

#[path = "../../tcpromp/tests/optimize_support/shipped.rs"]
mod shipped;

use criterion::Criterion;
use std::hint::black_box;
use tcpromp::optimize::Algorithm1Options;
use tcpromp_baselines::cpromp::{self, CpLoss, CpOptions, CpProblem, UtConstraints};
use tcpromp_baselines::cpromp_robot::RobotUt;
use tcpromp_experiments::problems::{self, BuildOptions};

/// The Table 4 problem of the benchmarks: segment 1 (or the scenario in the environment
/// variable `CPROMP_SCENARIO`: single, segment_1, segment_2, segment_3), nominal configuration,
/// seed 7 (the experiment's default), default builder options (35 basis functions per joint).
fn segment_problem() -> problems::Problem {
    let scenario = std::env::var("CPROMP_SCENARIO").unwrap_or_else(|_| "segment_1".into());
    let opts = BuildOptions::default();
    let spec = problems::spec(&scenario, 0, 7, &opts).expect("Table 4 scenario");
    problems::build(spec, &opts).expect("Table 4 problem")
}

/// The segment problem with its per-step sigma-point constraint sets and basis matrix.
struct Segment {
    problem: problems::Problem,
    sets: Vec<RobotUt>,
    basis: nalgebra::DMatrix<f64>,
}

impl Segment {
    fn load() -> Self {
        let problem = segment_problem();
        let m = problem.promp.marginals();
        let sets = (0..problem.promp.n_steps())
            .map(|t| RobotUt::new(&problem.task, t, &m.mu[t], &m.sigma[t]))
            .collect();
        let basis = problem.promp.basis().matrix(problem.promp.n_steps());
        Segment {
            problem,
            sets,
            basis,
        }
    }

    /// Ref. \[22\]'s problem over the initial ProMP.
    fn cp(&self) -> CpProblem<'_> {
        let promp = &self.problem.promp;
        CpProblem {
            basis: &self.basis,
            w_mean0: promp.w_mean(),
            w_cov0: promp.w_cov(),
            noise_var: promp.noise_var(),
            steps: self.sets.iter().map(|s| s as &dyn UtConstraints).collect(),
        }
    }
}

impl Segment {
    /// Every step's multipliers at ref. \[22\]'s λ⁰.
    fn initial_multipliers(&self, opts: &CpOptions) -> Vec<Vec<f64>> {
        self.sets
            .iter()
            .map(|s| vec![opts.lambda0; s.n_constraints()])
            .collect()
    }
}

/// The segment problem's loss (default options, initial multipliers), its initial point and a
/// gradient buffer, handed to `f`.
fn with_segment_loss<R>(f: impl FnOnce(&CpLoss<'_>, &[f64], &mut [f64]) -> R) -> R {
    let seg = Segment::load();
    let cp = seg.cp();
    let opts = CpOptions::default();
    let lambda = seg.initial_multipliers(&opts);
    let loss = CpLoss::new(&cp, &opts, &lambda).expect("loss");
    let x = loss.initial_point().expect("x0");
    let mut grad = vec![0.0; x.len()];
    f(&loss, &x, &mut grad)
}

fn segment(c: &mut Criterion) {
    with_segment_loss(|loss, x, grad| {
        let mut group = c.benchmark_group("cpromp_segment");
        group.sample_size(20);
        group.bench_function("loss_and_gradient", |b| {
            b.iter(|| black_box(loss.evaluate(black_box(x), Some(&mut *grad))))
        });
        group.bench_function("loss_only", |b| {
            b.iter(|| black_box(loss.evaluate(black_box(x), None)))
        });
        group.finish();
    });
}

/// CPU time (user + system, all threads) of this process so far, s; None off Linux.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let rest = stat.get(stat.rfind(')')? + 2..)?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux architecture tcpromp targets.
    Some(ticks / 100.0)
}

/// 300 loss evaluations with gradient on the segment problem: wall and CPU time per evaluation.
fn segment_cpu() {
    with_segment_loss(|loss, x, grad| {
        let n = 300;
        let (wall0, cpu0) = (std::time::Instant::now(), cpu_seconds());
        for _ in 0..n {
            black_box(loss.evaluate(black_box(x), Some(&mut *grad)));
        }
        let wall = wall0.elapsed().as_secs_f64();
        let cpu = cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
        println!(
            "cpromp_segment/cpu: {n} evaluations with gradient, wall {:.3} ms each, CPU {} ({} threads)",
            1e3 * wall / f64::from(n),
            cpu.map_or("n/a".into(), |c| format!(
                "{:.3} ms each",
                1e3 * c / f64::from(n)
            )),
            rayon::current_num_threads(),
        );
    });
}

/// One whole run of ref. \[22\] at its default budget on the segment problem, timed once, after
/// one run of ours on the same problem.
fn segment_full_run() {
    let seg = Segment::load();
    let (p, sets) = (&seg.problem, &seg.sets);
    let cp = seg.cp();
    // Ours (Algorithm 1 + refit, Table 4's defaults) on the same problem, in the same run.
    let (start, cpu0) = (std::time::Instant::now(), cpu_seconds());
    let ours = tcpromp::optimize::robot::optimize_promp(
        &p.promp,
        &p.task,
        &Algorithm1Options::default(),
        &tcpromp::optimize::refit::RefitOptions::default(),
    );
    let (secs, cpu) = (
        start.elapsed().as_secs_f64(),
        cpu_seconds().zip(cpu0).map(|(b, a)| b - a),
    );
    match ours {
        Ok(o) => println!(
            "ours (Algorithm 1 + refit) on the same problem: {secs:.3} s wall, CPU {}, time_s {:.3} \
             (Optimisation 1 {:.3} s)",
            cpu.map_or("n/a".into(), |c| format!("{c:.3} s")),
            o.time_s,
            o.time_optimization1_s,
        ),
        Err(e) => println!("ours on the same problem: {e}"),
    }
    let opts = CpOptions::default();
    let (start, cpu0) = (std::time::Instant::now(), cpu_seconds());
    let r = cpromp::optimize(&cp, &opts).expect("ref. [22] run");
    let secs = start.elapsed().as_secs_f64();
    let cpu = cpu_seconds().zip(cpu0).map(|(b, a)| b - a);
    let n_cons: usize = sets.iter().map(|s| s.n_constraints()).sum();
    let max_g =
        r.g.iter()
            .flatten()
            .fold(f64::NEG_INFINITY, |a, b| a.max(*b));
    println!(
        "cpromp_segment/full_run ({}): {secs:.3} s wall, CPU {}, {} rounds, {} L-BFGS iterations, {} evaluations \
         ({:.3} ms each), status {:?}, rounds {:?}, KL {:.6}, max g {max_g:.3e}, {} constraints \
         over {} steps, {} parameters",
        p.spec.scenario,
        cpu.map_or("n/a".into(), |c| format!("{c:.3} s")),
        r.rounds,
        r.iterations,
        r.evaluations,
        1e3 * secs / r.evaluations as f64,
        r.status,
        r.lbfgs_status,
        r.kl,
        n_cons,
        sets.len(),
        r.optimized_parameters,
    );
}

fn ours_vs_cpromp(c: &mut Criterion) {
    let mut group = c.benchmark_group("ours_vs_cpromp");
    group.sample_size(10);
    for (name, problem) in shipped::problems() {
        let opts = Algorithm1Options::default();
        group.bench_function(format!("{name}/ours"), |b| {
            b.iter(|| problem.solve_ours(black_box(&opts)).unwrap())
        });
        let sets = cpromp::task_space::step_constraints(&problem);
        let noise = vec![0.0; problem.n_dims()];
        let cp = CpProblem {
            basis: &problem.basis,
            w_mean0: &problem.w_mean,
            w_cov0: &problem.w_cov,
            noise_var: &noise,
            steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
        };
        let cp_opts = CpOptions::default();
        group.bench_function(format!("{name}/cpromp"), |b| {
            b.iter(|| cpromp::optimize(black_box(&cp), &cp_opts).unwrap())
        });
    }
    group.finish();
}

fn main() {
    if std::env::args().any(|a| a == "segment_full_run") {
        segment_full_run();
        return;
    }
    if std::env::args().any(|a| a == "segment_cpu") {
        segment_cpu();
        return;
    }
    let mut c = Criterion::default().configure_from_args();
    segment(&mut c);
    ours_vs_cpromp(&mut c);
    c.final_summary();
}
