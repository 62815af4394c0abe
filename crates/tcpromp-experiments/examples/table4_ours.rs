//! Diagnostics of ours (Algorithm 1 with the re-detection passes) on the Table 4 problems, without
//! ref. [22]: per problem the time split (Optimisation 1, refits, detection, verification), the
//! steps of every pass, why the passes stopped, the sampling verdict and the range kept; then the
//! means. The problems are those of `experiment table4` (full build, same seeds).
//! `cargo run --release -p tcpromp-experiments --example table4_ours -- [n_conf] [first_conf] [seed] [scenario|all] [refit_max_iters] [refit_grad_tol]`
//!
//! Environment switches: `OMEGA=w` (the passes' over-relaxation ω), `OMEGA_FIRST=w` (the first
//! pass's), `SECANT=0|1` (the passes' secant targets), `OMEGA_MAX=w` (the secant ω's bound), `ABOVE_WEIGHT=w`
//! (the refit's weight of a variance above its target), `ABOVE_CHANGED_ONLY=0|1`
//! (that weight at the changed steps only), `LINE_SEARCH_EVALS=n`
//! (the robot path's line-search budget; 80 is the task-space default), `MAX_EVALS=n` (each
//! step's evaluation budget), `GRAD_TOL=g` (the robot path's inner gradient tolerance),
//! `BUDGET_LOOKAHEAD=0|1` (the robot path's budget lookahead), `NO_HARM=0|1`, `ESCALATIONS=n`, `FRESH_START=0|1` (the rules for a step left short,
//! `LeftShortOptions`), `FRESH_LIMIT=n` (fresh starts per step), `MARGIN_SE=k`, `SAMPLING_ROUNDS=n`, `FLAG_SE=k`, `PLAIN_FALLBACK=0|1` (the verified path's
//! target margin and sampling rounds, `VerifiedTargets`), `MEAN_GUARD=0|1` (the repellers' mean
//! guard, `Repellers::mean_guard`), `COVARIANCE_FIT=block|conditioning|stationary`
//! (the refit's covariance fit), `REFIT_PROGRESS_TOL=ρ` (the block fit's progress rule,
//! `RefitOptions::progress_tol`), `DIAG_STEPS` (every step report), `DIAG_FEASIBLE` (for a problem
//! whose passes stop `Infeasible`: each unmet constraint and at how many demonstrations' own
//! configurations it holds), `DIAG_PASSES`, `DIAG_INFEASIBLE`, `DIAG_VERIFY` (each
//! (step, constraint) the verification finds short: its moment-matched F at the optimised
//! marginals, a Monte-Carlo of the step with independent dofs, the sampled p̂, and whether it
//! holds at the mean configuration), `DIAG_MEAN` (each (step, repeller) of the result whose
//! mean configuration is not clear, or that the mean guard puts below α where the corners do
//! not: F without and with the guard, the sampled p̂), `BENCH_REFIT`, `PROBE_REFIT` (the first pass's
//! refit by the block L-BFGS fit at 100 and 2000 iterations and by the stationary fit: objective,
//! iterations, time, range kept).
use rayon::prelude::*;
use tcpromp::optimize::Algorithm1Options;
use tcpromp::optimize::refit::RefitOptions;
use tcpromp::optimize::robot::optimize_promp;
use tcpromp_experiments::problems::{self, BuildOptions, SCENARIOS};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n_conf: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    let first: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let seed: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(7);
    let which = args.get(4).map_or("all", String::as_str);
    let build = BuildOptions::default();
    let mut opts = Algorithm1Options::default();
    let mut refit_opts = RefitOptions::default();
    // Experiment switches: OMEGA (the passes' over-relaxation), COVARIANCE_FIT (block|conditioning).
    if let Some(w) = std::env::var("OMEGA").ok().and_then(|s| s.parse().ok()) {
        opts.redetect.overrelaxation = w;
    }
    if let Some(w) = std::env::var("OMEGA_FIRST")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        opts.redetect.first_overrelaxation = w;
    }
    if let Ok(v) = std::env::var("SECANT") {
        opts.redetect.secant = v == "1";
    }
    if let Some(w) = std::env::var("OMEGA_MAX").ok().and_then(|s| s.parse().ok()) {
        opts.redetect.max_overrelaxation = w;
    }
    if let Some(n) = std::env::var("MAX_EVALS").ok().and_then(|s| s.parse().ok()) {
        opts.robot_max_evaluations = n;
    }
    if let Some(n) = std::env::var("LINE_SEARCH_EVALS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        opts.robot_line_search_evaluations = n;
    }
    if let Some(g) = std::env::var("GRAD_TOL").ok().and_then(|s| s.parse().ok()) {
        opts.robot_grad_tol = g;
    }
    if let Ok(v) = std::env::var("BUDGET_LOOKAHEAD") {
        opts.robot_budget_lookahead = v == "1";
    }
    if let Some(b) = std::env::var("NO_HARM")
        .ok()
        .and_then(|s| s.parse::<u8>().ok())
    {
        opts.robot_left_short.no_harm = b != 0;
    }
    if let Some(n) = std::env::var("ESCALATIONS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        opts.robot_left_short.escalations = n;
    }
    if let Some(b) = std::env::var("FRESH_START")
        .ok()
        .and_then(|s| s.parse::<u8>().ok())
    {
        opts.robot_left_short.fresh_start = b != 0;
    }
    if let Some(n) = std::env::var("FRESH_LIMIT")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        opts.robot_left_short.fresh_starts_per_step = n;
    }
    if let Some(m) = std::env::var("MARGIN_SE").ok().and_then(|s| s.parse().ok()) {
        opts.robot_verified.margin_se = m;
    }
    if let Some(n) = std::env::var("SAMPLING_ROUNDS")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        opts.robot_verified.sampling_rounds = n;
    }
    if let Some(b) = std::env::var("PLAIN_FALLBACK")
        .ok()
        .and_then(|s| s.parse::<u8>().ok())
    {
        opts.robot_verified.plain_fallback = b != 0;
    }
    if let Some(k) = std::env::var("FLAG_SE").ok().and_then(|s| s.parse().ok()) {
        opts.robot_verified.flag_se = k;
    }
    match std::env::var("COVARIANCE_FIT").as_deref() {
        Ok("block") => refit_opts.covariance = tcpromp::optimize::refit::CovarianceFit::BlockLbfgs,
        Ok("conditioning") => {
            refit_opts.covariance = tcpromp::optimize::refit::CovarianceFit::Conditioning
        }
        Ok("stationary") => {
            refit_opts.covariance = tcpromp::optimize::refit::CovarianceFit::Stationary
        }
        _ => {}
    }
    if let Some(w) = std::env::var("ABOVE_WEIGHT")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        refit_opts.above_weight = w;
    }
    if let Ok(v) = std::env::var("ABOVE_CHANGED_ONLY") {
        refit_opts.above_changed_only = v == "1";
    }
    if let Some(r) = std::env::var("REFIT_PROGRESS_TOL")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        refit_opts.progress_tol = r;
    }
    if let Some(it) = args.get(5).and_then(|s| s.parse().ok()) {
        refit_opts.lbfgs.max_iters = it;
    }
    if let Some(g) = args.get(6).and_then(|s| s.parse().ok()) {
        refit_opts.lbfgs.grad_tol = g;
    }
    let mean_guard = std::env::var("MEAN_GUARD")
        .ok()
        .and_then(|s| s.parse::<u8>().ok())
        .map(|b| b != 0);
    let mut sums = [0.0f64; 6];
    let (mut n, mut passed) = (0usize, 0usize);
    let mut sampling_s = 0.0;
    for scenario in SCENARIOS {
        if which != "all" && which != scenario {
            continue;
        }
        let built: Vec<_> = (first..first + n_conf)
            .into_par_iter()
            .map(|c| problems::build(problems::spec(scenario, c, seed, &build).unwrap(), &build))
            .collect();
        for (i, p) in built.into_iter().enumerate() {
            let c = first + i;
            let mut p = match p {
                Ok(p) => p,
                Err(e) => {
                    println!("{scenario} c{c}: BUILD FAILED {e}");
                    continue;
                }
            };
            if let (Some(on), Some(r)) = (mean_guard, p.task.repellers.as_mut()) {
                r.mean_guard = on;
            }
            if p.boundaries_remade {
                println!(
                    "{scenario} c{c}: boundary configurations remade (a link was inside an obstacle)"
                );
            }
            if std::env::var("BENCH_REFIT").is_ok() {
                bench_refit(&p, &opts, &refit_opts);
            }
            if std::env::var("PROBE_REFIT").is_ok() {
                probe_refit(&p, &opts, &refit_opts);
            }
            if std::env::var("DIAG_PASSES").is_ok() {
                diag(&p, &opts, &refit_opts);
            }
            let r = match optimize_promp(&p.promp, &p.task, &opts, &refit_opts) {
                Ok(r) => r,
                Err(e) => {
                    println!("{scenario} c{c}: ERROR {e}");
                    continue;
                }
            };
            if std::env::var("DIAG_STEPS").is_ok() {
                for rep in &r.marginals.reports {
                    println!(
                        "  step {} {:?} evals {} rounds {} back {} inner {} kl {:.3} min F {:.4}",
                        rep.step,
                        rep.status,
                        rep.evaluations,
                        rep.outer_iterations,
                        rep.rounds_taken_back,
                        rep.inner_iterations,
                        rep.kl,
                        rep.probabilities
                            .iter()
                            .copied()
                            .fold(f64::INFINITY, f64::min)
                    );
                }
            }
            if std::env::var("DIAG_FEASIBLE").is_ok()
                && r.redetect_stop == tcpromp::optimize::passes::PassStop::Infeasible
            {
                diag_feasible(&p, &r);
            }
            if std::env::var("DIAG_VERIFY").is_ok() {
                diag_verify(&p, &r);
            }
            if std::env::var("DIAG_MEAN").is_ok() {
                diag_mean(&p, &r);
            }
            if std::env::var("DIAG_INFEASIBLE").is_ok() {
                for rep in r
                    .marginals
                    .reports
                    .iter()
                    .filter(|r| r.status == tcpromp::optimize::StepStatus::Infeasible)
                {
                    let worst = rep
                        .probabilities
                        .iter()
                        .zip(&rep.alpha)
                        .map(|(f, a)| f - a)
                        .fold(f64::INFINITY, f64::min);
                    println!(
                        "  infeasible step {} evals {} kl {:.2} worst F-α {:.3e}",
                        rep.step, rep.evaluations, rep.kl, worst
                    );
                }
            }
            n += 1;
            passed += usize::from(r.verification.passed);
            sampling_s += r.sampling.time_s;
            let row = [
                r.time_optimization1_s,
                r.time_refit_s,
                r.time_detection_s,
                r.time_s,
                r.time_verification_s,
                r.steps_per_pass.len() as f64,
            ];
            for (s, v) in sums.iter_mut().zip(row) {
                *s += v;
            }
            let evals: usize = r.marginals.reports.iter().map(|s| s.evaluations).sum();
            println!(
                "{scenario} c{c}: {evals} evaluations; opt1 {:.1} refit {:.1} detect {:.1} total {:.1} ms, verify {:.0} ms; passes {:?} stop {:?}; refit iters {} {:?}; verified {} {}; range kept {:.3}; sampling rounds {} kept {} {:.0} ms named {:?} fallback {:?}",
                1e3 * row[0],
                1e3 * row[1],
                1e3 * row[2],
                1e3 * row[3],
                1e3 * row[4],
                r.steps_per_pass,
                r.redetect_stop,
                r.refit.iterations,
                r.refit.status,
                r.verification.passed,
                r.verification.shortfall_summary(3),
                r.range_kept,
                r.sampling.rounds,
                r.sampling.kept,
                1e3 * r.sampling.time_s,
                r.sampling.named.iter().map(Vec::len).collect::<Vec<_>>(),
                r.sampling.fallback
            );
        }
    }
    let m = |i: usize| sums[i] / n.max(1) as f64;
    println!(
        "mean over {n}: opt1 {:.1} refit {:.1} detect {:.1} total {:.1} ms, verify {:.0} ms, passes {:.2}; verified {passed}/{n}; sampling rounds {:.1} ms",
        1e3 * m(0),
        1e3 * m(1),
        1e3 * m(2),
        1e3 * m(3),
        1e3 * m(4),
        m(5),
        1e3 * sampling_s / n.max(1) as f64
    );
}

/// Per pass: the violating constraints at the refitted marginals (worst 6) and σ range.
fn diag(p: &problems::Problem, opts: &Algorithm1Options, refit_opts: &RefitOptions) {
    use tcpromp::constraints::ConstraintSet;
    use tcpromp::optimize::promp::initial_marginals;
    let initial = initial_marginals(&p.promp).unwrap();
    let sets = p.task.for_steps(&initial.mu, &initial.sigma).unwrap();
    for rounds in 0..8 {
        let mut o = opts.clone();
        o.redetect.rounds = rounds;
        let r = optimize_promp(&p.promp, &p.task, &o, refit_opts).unwrap();
        let m = initial_marginals(&r.promp).unwrap();
        if rounds == 0 {
            for rep in &r.marginals.reports {
                let low: Vec<String> = rep
                    .probabilities
                    .iter()
                    .zip(&rep.labels)
                    .zip(&rep.initial_probabilities)
                    .filter(|((f, _), _)| **f < p.task.alpha - 1e-4)
                    .map(|((f, l), f0)| format!("{l} {f0:.3e}->{f:.4}"))
                    .collect();
                println!(
                    "  pass 1 step {} {:?} evals {} kl {:.2}: {:?}",
                    rep.step, rep.status, rep.evaluations, rep.kl, low
                );
            }
        }
        let mut worst: Vec<(f64, usize, String)> = Vec::new();
        for (t, set) in sets.iter().enumerate() {
            let probs = tcpromp::optimize::step::probabilities(set, &m.mu_at(t), &m.sigma_at(t));
            for (j, f) in probs.iter().enumerate() {
                if *f < p.task.alpha - 5e-4 {
                    worst.push((*f, t, set.label(j)));
                }
            }
        }
        worst.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap());
        let ratio = m.sigma.component_div(&initial.sigma);
        println!(
            "  after pass {}: {} violations, σ/σ⁰ in [{:.3e}, {:.3e}], refit rel σ resid max {:.3} : {:?}",
            rounds + 1,
            worst.len(),
            ratio.min(),
            ratio.max(),
            r.refit.sigma_residual_rel_max,
            worst
                .iter()
                .take(6)
                .map(|(f, t, l)| format!("t{t} {l} {f:.4}"))
                .collect::<Vec<_>>()
        );
    }
}

/// Times 20 refits of the prior to the first pass's targets (min and median, ms).
fn bench_refit(p: &problems::Problem, opts: &Algorithm1Options, refit_opts: &RefitOptions) {
    let mut o = opts.clone();
    o.redetect.rounds = 0;
    let r = optimize_promp(&p.promp, &p.task, &o, refit_opts).unwrap();
    let targets = &r.marginals.marginals;
    let mut times: Vec<f64> = (0..20)
        .map(|_| {
            let t0 = std::time::Instant::now();
            let out = tcpromp::optimize::promp::refit_promp(&p.promp, targets, refit_opts).unwrap();
            std::hint::black_box(out);
            1e3 * t0.elapsed().as_secs_f64()
        })
        .collect();
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    println!(
        "  refit: min {:.2} ms, median {:.2} ms",
        times[0], times[10]
    );
}

/// The first pass's refit three ways (block L-BFGS at 100 and at 2000 iterations, the stationary
/// Newton fit): the summed block objective, iterations, status, time, the range kept after it.
fn probe_refit(p: &problems::Problem, opts: &Algorithm1Options, refit_opts: &RefitOptions) {
    use tcpromp::optimize::promp::{initial_marginals, refit_promp};
    use tcpromp::optimize::refit::CovarianceFit;
    let mut o = opts.clone();
    o.redetect.rounds = 0;
    let r = optimize_promp(&p.promp, &p.task, &o, refit_opts).unwrap();
    let targets = &r.marginals.marginals;
    let initial = initial_marginals(&p.promp).unwrap();
    let kept_before = tcpromp::optimize::robot::range_kept(&initial, targets).unwrap();
    let mut long = refit_opts.clone();
    long.covariance = CovarianceFit::BlockLbfgs;
    long.lbfgs.max_iters = 2000;
    long.lbfgs.cost_tol = 0.0;
    long.lbfgs.grad_tol = 1e-14;
    let variants = [
        (
            "block100",
            RefitOptions {
                covariance: CovarianceFit::BlockLbfgs,
                ..refit_opts.clone()
            },
        ),
        ("block2000", long),
        (
            "stationary",
            RefitOptions {
                covariance: CovarianceFit::Stationary,
                ..refit_opts.clone()
            },
        ),
    ];
    let mut line = format!("  probe: targets keep {kept_before:.4}");
    for (name, ro) in variants {
        let t0 = std::time::Instant::now();
        let (out, fit) = refit_promp(&p.promp, targets, &ro).unwrap();
        let ms = 1e3 * t0.elapsed().as_secs_f64();
        let after = initial_marginals(&out).unwrap();
        let kept = tcpromp::optimize::robot::range_kept(&initial, &after).unwrap();
        line += &format!(
            "; {name}: obj {:.6e} iters {} {:?} {ms:.1} ms kept {kept:.4} relσ {:.3}",
            fit.covariance_objective,
            fit.iterations,
            fit.status,
            fit.sigma_residual_rel_max_reachable
        );
    }
    println!("{line}");
}

/// For each step that ended `Infeasible` in the last pass: its unmet constraints, and at how many
/// of the demonstrations' own configurations at that step (σ = 10⁻⁷ rad: the configuration
/// itself) each of them holds, and the constraint's F at the prior.
fn diag_feasible(p: &problems::Problem, r: &tcpromp::optimize::robot::PrompOptimization) {
    use tcpromp::constraints::ConstraintSet;
    use tcpromp::optimize::promp::initial_marginals;
    let initial = initial_marginals(&p.promp).unwrap();
    let sets = p.task.for_steps(&initial.mu, &initial.sigma).unwrap();
    let last = r.steps_per_pass.last().copied().unwrap_or(0);
    let reports = &r.marginals.reports[r.marginals.reports.len() - last..];
    for rep in reports
        .iter()
        .filter(|r| r.status == tcpromp::optimize::StepStatus::Infeasible)
    {
        let t = rep.step;
        let set = &sets[t];
        for (j, (f, a)) in rep.probabilities.iter().zip(&rep.alpha).enumerate() {
            if *f >= a - 1e-4 {
                continue;
            }
            let held = p
                .joint_trajectories
                .iter()
                .filter(|q| {
                    let qt: Vec<f64> = q.row(t).iter().copied().collect();
                    let probs =
                        tcpromp::optimize::step::probabilities(set, &qt, &vec![1e-7; qt.len()]);
                    probs[j] >= 0.5
                })
                .count();
            println!(
                "  feasibility: step {t} {} F {:.3e} (prior {:.3e}); holds at {held} of {} demonstrations' configurations",
                set.label(j),
                f,
                rep.initial_probabilities[j],
                p.joint_trajectories.len()
            );
        }
    }
}

/// For each (step, constraint) the verification finds short: the moment-matched F at the optimised
/// ProMP's marginals, a 10⁴-sample Monte-Carlo of that step with independent dofs at the same
/// marginals (the optimiser's model without the moment matching), and the verification's p̂ (the
/// ProMP with its correlations).
fn diag_verify(p: &problems::Problem, r: &tcpromp::optimize::robot::PrompOptimization) {
    use tcpromp::constraints::{ConstraintSet, monte_carlo};
    use tcpromp::optimize::promp::initial_marginals;
    let initial = initial_marginals(&p.promp).unwrap();
    let sets = p.task.for_steps(&initial.mu, &initial.sigma).unwrap();
    let m = initial_marginals(&r.promp).unwrap();
    for f in &r.verification.shortfalls {
        let t = f.step;
        let j = (0..sets[t].n_constraints())
            .find(|&j| sets[t].label(j) == f.constraint)
            .unwrap();
        let moment =
            tcpromp::optimize::step::probabilities(&sets[t], &m.mu_at(t), &m.sigma_at(t))[j];
        let mc = monte_carlo(&sets[t], &m.mu_at(t), &m.sigma_at(t), 10_000, 5).unwrap()[j];
        let mut kin = tcpromp::robot::Kinematics::new(sets[t].chain());
        let (mut clearance, mut ok) = (Vec::new(), vec![false; sets[t].n_constraints()]);
        sets[t].holds_at(&m.mu_at(t), &mut kin, &mut clearance, &mut ok);
        println!(
            "  short: step {t} {}: moment {moment:.4}, independent-dof sample {mc:.4}, ProMP sample {:.4}; holds at the mean: {}",
            f.constraint, f.probability, ok[j]
        );
    }
}

/// For each (step, repeller) of the optimised ProMP whose mean configuration does not clear the
/// margin, or whose F with the mean guard is below α where the corners' is not: the
/// moment-matched F without and with the guard, and the verification's p̂.
fn diag_mean(p: &problems::Problem, r: &tcpromp::optimize::robot::PrompOptimization) {
    use tcpromp::constraints::ConstraintSet;
    use tcpromp::optimize::promp::initial_marginals;
    let initial = initial_marginals(&p.promp).unwrap();
    let with_guard = |on: bool| {
        let mut task = p.task.clone();
        if let Some(rep) = task.repellers.as_mut() {
            rep.mean_guard = on;
        }
        task.for_steps(&initial.mu, &initial.sigma).unwrap()
    };
    let (plain, guarded) = (with_guard(false), with_guard(true));
    let m = initial_marginals(&r.promp).unwrap();
    let alpha = p.task.alpha - 1e-3;
    let (mut n_inside, mut n_rejected) = (0, 0);
    for (t, set) in plain.iter().enumerate() {
        let mut kin = tcpromp::robot::Kinematics::new(set.chain());
        let (mut clearance, mut ok) = (Vec::new(), vec![false; set.n_constraints()]);
        set.holds_at(&m.mu_at(t), &mut kin, &mut clearance, &mut ok);
        let f0 = tcpromp::optimize::step::probabilities(set, &m.mu_at(t), &m.sigma_at(t));
        let f1 = tcpromp::optimize::step::probabilities(&guarded[t], &m.mu_at(t), &m.sigma_at(t));
        for j in 0..set.n_constraints() {
            let rejected = f1[j] < alpha && f0[j] >= alpha;
            if !set.label(j).starts_with("repeller") || (ok[j] && !rejected) {
                continue;
            }
            n_inside += usize::from(!ok[j]);
            n_rejected += usize::from(rejected);
            let sampled = r
                .verification
                .steps
                .iter()
                .find(|s| s.step == t)
                .map(|s| s.probability[j]);
            println!(
                "  guard: step {t} {}: mean clear {}, F corners {:.4}, guarded {:.4}, sampled {:?}",
                set.label(j),
                ok[j],
                f0[j],
                f1[j],
                sampled
            );
        }
    }
    println!(
        "  mean not clear at {n_inside} (step, repeller) pairs; the guard below α where the corners are not at {n_rejected}"
    );
}
