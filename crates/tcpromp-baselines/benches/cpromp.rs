//! Ref. \[22\]'s constrained ProMPs: one loss evaluation and a whole run on a Table 4 segment
//! problem, and ours (Algorithm 1 + refit) against ref. \[22\] on the task-space problems, in the
//! same run.
//!
//! Run: `cargo bench -p tcpromp-baselines --bench cpromp -- --warm-up-time 1 --measurement-time 3`
//! (a filter such as `segment` or `ours_vs_cpromp` selects groups). The whole run at the default
//! budget takes tens of seconds, so it is timed once, outside criterion, and only when the
//! filter names it: `cargo bench -p tcpromp-baselines --bench cpromp -- segment_full_run`.
//! On a shared machine the wall-clock time depends on the load, so `segment_cpu` (300 loss
//! evaluations with gradient) and `segment_full_run` also print the process CPU time (user +
//! system, all threads, from `/proc/self/stat`; Linux only, otherwise not printed).

use criterion::Criterion;
use std::hint::black_box;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::task_space::TaskSpaceProblem;
use tcpromp_baselines::cpromp::{self, CpLoss, CpOptions, CpProblem, UtConstraints};
use tcpromp_experiments::problems::{self, BuildOptions};
use tcpromp_experiments::table4::RobotUt;

/// The Table 4 problem of the benchmarks: segment 1, nominal configuration, seed 7 (the
/// experiment's default), default builder options (35 basis functions per joint).
fn segment_problem() -> problems::Problem {
    let opts = BuildOptions::default();
    let spec = problems::spec("segment_1", 0, 7, &opts).expect("segment_1 spec");
    problems::build(spec, &opts).expect("segment_1 problem")
}

fn robot_sets(p: &problems::Problem) -> Vec<RobotUt> {
    let m = p.promp.marginals();
    (0..p.promp.n_steps())
        .map(|t| RobotUt::new(&p.task, t, &m.mu[t], &m.sigma[t]))
        .collect()
}

fn segment(c: &mut Criterion) {
    let p = segment_problem();
    let sets = robot_sets(&p);
    let basis = p.promp.basis().matrix(p.promp.n_steps());
    let cp = CpProblem {
        basis: &basis,
        w_mean0: p.promp.w_mean(),
        w_cov0: p.promp.w_cov(),
        noise_var: p.promp.noise_var(),
        steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
    };
    let opts = CpOptions::default();
    let lambda: Vec<Vec<f64>> = sets
        .iter()
        .map(|s| vec![opts.lambda0; s.n_constraints()])
        .collect();
    let loss = CpLoss::new(&cp, &opts, &lambda).expect("loss");
    let x = loss.initial_point().expect("x0");
    let mut grad = vec![0.0; x.len()];
    let mut group = c.benchmark_group("cpromp_segment");
    group.sample_size(20);
    group.bench_function("loss_and_gradient", |b| {
        b.iter(|| black_box(loss.evaluate(black_box(&x), Some(&mut grad))))
    });
    group.bench_function("loss_only", |b| {
        b.iter(|| black_box(loss.evaluate(black_box(&x), None)))
    });
    group.finish();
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
    let p = segment_problem();
    let sets = robot_sets(&p);
    let basis = p.promp.basis().matrix(p.promp.n_steps());
    let cp = CpProblem {
        basis: &basis,
        w_mean0: p.promp.w_mean(),
        w_cov0: p.promp.w_cov(),
        noise_var: p.promp.noise_var(),
        steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
    };
    let opts = CpOptions::default();
    let lambda: Vec<Vec<f64>> = sets
        .iter()
        .map(|s| vec![opts.lambda0; s.n_constraints()])
        .collect();
    let loss = CpLoss::new(&cp, &opts, &lambda).expect("loss");
    let x = loss.initial_point().expect("x0");
    let mut grad = vec![0.0; x.len()];
    let n = 300;
    let (wall0, cpu0) = (std::time::Instant::now(), cpu_seconds());
    for _ in 0..n {
        black_box(loss.evaluate(black_box(&x), Some(&mut grad)));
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
}

/// One whole run of ref. \[22\] at its default budget on the segment problem, timed once.
fn segment_full_run() {
    let p = segment_problem();
    let sets = robot_sets(&p);
    let basis = p.promp.basis().matrix(p.promp.n_steps());
    let cp = CpProblem {
        basis: &basis,
        w_mean0: p.promp.w_mean(),
        w_cov0: p.promp.w_cov(),
        noise_var: p.promp.noise_var(),
        steps: sets.iter().map(|s| s as &dyn UtConstraints).collect(),
    };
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
        "cpromp_segment/full_run: {secs:.3} s wall, CPU {}, {} rounds, {} L-BFGS iterations, {} evaluations \
         ({:.3} ms each), status {:?}, rounds {:?}, KL {:.6}, max g {max_g:.3e}, {} constraints \
         over {} steps, {} parameters",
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
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../problems");
    let mut group = c.benchmark_group("ours_vs_cpromp");
    group.sample_size(10);
    for name in ["one_obstacle", "three_obstacles", "obstacle_wall_waypoints"] {
        let path = format!("{dir}/{name}.json");
        let Ok(text) = std::fs::read_to_string(&path) else {
            eprintln!("skipping {path}: not found");
            continue;
        };
        let problem = TaskSpaceProblem::parse(&text, &path).unwrap();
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
