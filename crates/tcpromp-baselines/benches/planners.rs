//! RRT-Connect and STOMP on the shipped scenes (`scenes/single_obstacle.toml`,
//! `scenes/three_obstacles.toml`) and on the single-obstacle scene with its bottle made
//! unbounded in height (`single_unbounded`, the paper's "infinitely high" case): the validity
//! test of one configuration and of one straight motion, and whole plans (search, smoothing and
//! time parametrisation). Each plan iteration uses the next seed, so the median is over seeds.
//!
//! Run: `cargo bench -p tcpromp-baselines --bench planners -- --warm-up-time 1 --measurement-time 3`.
//! After criterion, a summary over 50 seeds per planner and scene is printed (outside
//! criterion): ground-truth success rate, median and 90th-percentile planning time, median
//! count of configurations tested (a load-independent measure of the work), tool path
//! length over the straight line, pose change and energy efficiency (method.md §8). Set
//! `PLANNERS_SUMMARY=0` to skip it.

use criterion::Criterion;
use std::hint::black_box;
use std::path::PathBuf;
use tcpromp::check::CheckSettings;
use tcpromp::geometry::{Cylinder, Obstacle};
use tcpromp::scene::Scene;
use tcpromp_baselines::planner::{EndpointIk, MotionPlanner, PlanningProblem, plan_and_check};
use tcpromp_baselines::rrt_connect::RrtConnect;
use tcpromp_baselines::stomp::Stomp;

fn scene(name: &str) -> Scene {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(format!("{name}.toml"));
    Scene::load(&path).expect("shipped scene")
}

fn problems() -> Vec<(&'static str, PlanningProblem)> {
    let ik = EndpointIk::default();
    let settings = CheckSettings::default();
    let mut unbounded = scene("single_obstacle");
    for o in &mut unbounded.obstacles {
        if let Obstacle::Cylinder(c) = o {
            *o = Obstacle::Cylinder(Cylinder::unbounded(c.x, c.y, c.radius).unwrap());
        }
    }
    unbounded.name = "single_unbounded".into();
    vec![
        (
            "single_obstacle",
            PlanningProblem::from_scene(&scene("single_obstacle"), settings, &ik).unwrap(),
        ),
        (
            "three_obstacles",
            PlanningProblem::from_scene(&scene("three_obstacles"), settings, &ik).unwrap(),
        ),
        (
            "single_unbounded",
            PlanningProblem::from_scene(&unbounded, settings, &ik).unwrap(),
        ),
    ]
}

fn bench_validity(c: &mut Criterion, problems: &[(&str, PlanningProblem)]) {
    let mut g = c.benchmark_group("validity");
    for (name, p) in problems {
        let mut checker = p.validity_checker().unwrap();
        g.bench_function(format!("{name}/start_configuration"), |b| {
            b.iter(|| checker.is_valid(black_box(&p.q_start)))
        });
        let n = tcpromp::check::validity::ValidityChecker::n_intervals(&p.q_start, &p.q_goal, 0.01);
        g.bench_function(format!("{name}/start_to_goal_motion_{n}_intervals"), |b| {
            b.iter(|| checker.is_motion_valid(black_box(&p.q_start), &p.q_goal, 0.01))
        });
    }
    g.finish();
}

fn bench_plans(c: &mut Criterion, problems: &[(&str, PlanningProblem)]) {
    let planners: Vec<Box<dyn MotionPlanner>> =
        vec![Box::new(RrtConnect::default()), Box::new(Stomp::default())];
    for planner in &planners {
        let mut g = c.benchmark_group(planner.name());
        for (name, p) in problems {
            let mut seed = 0;
            g.bench_function(*name, |b| {
                b.iter(|| {
                    seed += 1;
                    planner.plan(p, seed).unwrap()
                })
            });
        }
        g.finish();
    }
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn summary(problems: &[(&str, PlanningProblem)]) {
    let planners: Vec<Box<dyn MotionPlanner>> =
        vec![Box::new(RrtConnect::default()), Box::new(Stomp::default())];
    println!(
        "\nplanner      scene             n  success  t_median_ms  t_p90_ms  checks_median  L/L_min        ΔP_rad       η"
    );
    for planner in &planners {
        for (name, p) in problems {
            let n = 50;
            let (mut times, mut ratio, mut dp, mut eta) = (vec![], vec![], vec![], vec![]);
            let mut checks = vec![];
            let mut ok = 0;
            for seed in 0..n {
                let j = plan_and_check(planner.as_ref(), p, seed).unwrap();
                times.push(1e3 * j.report.planning_time_s);
                checks.push(j.report.validity_checks as f64);
                if j.success {
                    ok += 1;
                    let m = j.metrics.unwrap();
                    ratio.push(m.path_length_m / m.straight_line_m);
                    dp.push(m.pose_change_rad);
                    eta.push(m.energy_efficiency);
                }
            }
            times.sort_by(f64::total_cmp);
            checks.sort_by(f64::total_cmp);
            let range = |v: &mut Vec<f64>| {
                v.sort_by(f64::total_cmp);
                if v.is_empty() {
                    "-".to_string()
                } else {
                    let mean = v.iter().sum::<f64>() / v.len() as f64;
                    format!("{mean:.2} [{:.2}, {:.2}]", v[0], v[v.len() - 1])
                }
            };
            println!(
                "{:<12} {:<16} {:>3} {:>8.2} {:>12.3} {:>9.3} {:>14}  {:<14} {:<12} {}",
                planner.name(),
                name,
                n,
                ok as f64 / n as f64,
                quantile(&times, 0.5),
                quantile(&times, 0.9),
                quantile(&checks, 0.5),
                range(&mut ratio),
                range(&mut dp),
                range(&mut eta),
            );
        }
    }
}

fn main() {
    let problems = problems();
    let mut c = Criterion::default().configure_from_args();
    bench_validity(&mut c, &problems);
    bench_plans(&mut c, &problems);
    c.final_summary();
    if std::env::var("PLANNERS_SUMMARY").as_deref() != Ok("0") {
        summary(&problems);
    }
}
