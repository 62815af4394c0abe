//! Diagnostics of Algorithm 2 on the varied configurations: per configuration the plan's
//! exclusions, and per execution the modes, ΔP per segment and the failure reason.
//! `cargo run --release -p tcpromp-experiments --example adapt_diag -- [scenario] [n_conf] [n_exec] [seed]`
use std::time::Instant;
use tcpromp::adapt::plan::boundary::min_obstacle_clearance;
use tcpromp::adapt::{AdaptOptions, AdaptScene, Demonstrations, Executor, NoObserver, plan};
use tcpromp_experiments::scenarios::{VariedScenario, varied_draw};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which = args.get(1).map_or("all", String::as_str);
    let n_conf: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let n_exec: u64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5);
    let seed: u64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(7);
    let demos = Demonstrations::synthetic(7, tcpromp::demo::DEFAULT_N_STEPS).unwrap();
    let opts = AdaptOptions::default();
    // DIAG_FULL: whole exclusion reasons, every swept failure, boundary clearances.
    let full = std::env::var("DIAG_FULL").is_ok();
    for sc in VariedScenario::ALL {
        if which != "all" && which != sc.name() {
            continue;
        }
        let mut ok_conf = 0;
        for c in 0..n_conf {
            let draw = varied_draw(sc, c, seed).unwrap();
            for why in &draw.rejected {
                println!("{} {c}: REDRAWN {why}", sc.name());
            }
            let scene = draw.scene;
            let s = AdaptScene::from_scene(&scene).unwrap();
            let t0 = Instant::now();
            let p = match plan(&s, &demos, &opts, &NoObserver) {
                Ok(p) => p,
                Err(e) => {
                    println!("{} {c}: PLAN FAILED {e}", sc.name());
                    if std::env::var("DIAG_PROBE").is_ok() {
                        probe_end_pose(&s);
                    }
                    continue;
                }
            };
            let off = t0.elapsed().as_secs_f64();
            let mut modes = String::new();
            for seg in &p.segments {
                modes.push_str(&format!(" | seg{} {:?}:", seg.index, seg.end_kind));
                for m in &seg.modes {
                    match &m.excluded {
                        Some(r) => modes.push_str(&format!(
                            " {}=X({})",
                            m.mode.name(),
                            &r[..if full { r.len() } else { r.len().min(160) }]
                        )),
                        None => {
                            modes.push_str(&format!(
                                " {}=ok(thr {} sep {} sweep {}/{} verified {}",
                                m.mode.name(),
                                m.threshold,
                                m.separable,
                                m.sweep.iter().filter(|p| p.clear).count(),
                                m.sweep.len(),
                                m.optimization
                                    .sampling_verified
                                    .map_or("not run".to_string(), |v| v.to_string()),
                            ));
                            if full {
                                let failures: Vec<String> =
                                    m.sweep.iter().filter_map(|p| p.violation.clone()).collect();
                                modes.push_str(&format!("; failures: {}", failures.join(" / ")));
                            }
                            modes.push(')');
                        }
                    }
                }
            }
            println!("{} {c}: offline {off:.2}s{modes}", sc.name());
            for seg in &p.segments {
                let d: f64 = seg
                    .start_q
                    .iter()
                    .zip(&seg.end_q)
                    .map(|(a, b)| (a - b).abs())
                    .sum();
                if full {
                    let arm = tcpromp::geometry::ArmClearance::new(
                        s.geometry.clone(),
                        s.obstacles.clone(),
                    )
                    .unwrap();
                    let clearance = |q: &[f64]| min_obstacle_clearance(&s.chain, &arm, q);
                    println!(
                        "   seg{} boundary clearance start {:.1} mm end {:.1} mm, q_end {:?}",
                        seg.index,
                        clearance(&seg.start_q) * 1e3,
                        clearance(&seg.end_q) * 1e3,
                        seg.end_q
                            .iter()
                            .map(|v| (v * 100.0).round() / 100.0)
                            .collect::<Vec<_>>()
                    );
                }
                println!(
                    "   seg{} start {:?} end {:?} q_start {:?} |dq|1 {d:.2}",
                    seg.index,
                    seg.start,
                    seg.end,
                    seg.start_q
                        .iter()
                        .map(|v| (v * 100.0).round() / 100.0)
                        .collect::<Vec<_>>()
                );
            }
            {
                // Straight Cartesian line IK from the first boundary configuration.
                let q0 = p.segments[0].start_q.clone();
                let (a, b) = (s.start.position, s.end.position);
                let o = s.start.orientation;
                let n = 88;
                let targets: Vec<_> = (0..n)
                    .map(|i| pose_target(&(a + (b - a) * (i as f64 / (n - 1) as f64)), &o))
                    .collect();
                let (converged, q) = ik_through(&s.chain, &targets, &q0);
                let dmin: f64 = (&q[q.len() - 1] - &q[0]).abs().sum();
                println!(
                    "   straight-line IK: converged {} dP {:.2} own min {:.2}",
                    converged,
                    tcpromp::metrics::pose_change(&q),
                    dmin
                );
            }
            let ex = Executor::new(&s, &p).unwrap();
            let mut succ = 0;
            for e in 0..n_exec {
                let t1 = Instant::now();
                let r = ex.execute(e).unwrap();
                let dt = t1.elapsed().as_secs_f64();
                let mut line = format!(
                    "   exec {e}: {} {:.1}ms online {:.2}ms minclr {}",
                    r.success,
                    dt * 1e3,
                    r.online_s * 1e3,
                    r.min_clearance_m
                        .map_or("-".to_string(), |m| format!("{:.6}mm", m * 1e3))
                );
                for seg in &r.segments {
                    line.push_str(&format!(
                        " {}(res {})",
                        seg.mode.map_or("-", |m| m.name()),
                        seg.resamples
                    ));
                }
                if let Some(t) = &r.trajectory {
                    let q: Vec<nalgebra::DVector<f64>> = (0..t.n_steps())
                        .map(|i| nalgebra::DVector::from_vec(t.step(i)))
                        .collect();
                    let dp = tcpromp::metrics::pose_change(&q);
                    let dmin: f64 = (&q[q.len() - 1] - &q[0]).abs().sum();
                    let pos: Vec<_> = (0..t.n_steps())
                        .map(|i| s.chain.fk(&t.step(i)).unwrap().tool().translation.vector)
                        .collect();
                    let l = tcpromp::metrics::path_length(&pos);
                    let lmin = (pos[pos.len() - 1] - pos[0]).norm();
                    let zmax = pos.iter().map(|p| p.z).fold(f64::MIN, f64::max);
                    let mut k0 = 0;
                    for (si, seg) in r.segments.iter().enumerate() {
                        let n = ex.segment_times()[si].len();
                        let k1 = k0 + n - 1;
                        let sdp = tcpromp::metrics::pose_change(&q[k0..=k1]);
                        let smin: f64 = (&q[k1] - &q[k0]).abs().sum();
                        let _ = seg;
                        line.push_str(&format!(" [s{si} {sdp:.2}/{smin:.2}]"));
                        k0 = k1;
                    }
                    {
                        let targets: Vec<_> = (0..t.n_steps())
                            .map(|i| {
                                let f = *s.chain.fk(&t.step(i)).unwrap().tool();
                                pose_target(&f.translation.vector, &f.rotation)
                            })
                            .collect();
                        let (_, qq) = ik_through(&s.chain, &targets, &t.step(0));
                        line.push_str(&format!(
                            " [warm-IK same path dP {:.2} end-miss {:.2}]",
                            tcpromp::metrics::pose_change(&qq),
                            (&qq[qq.len() - 1] - &q[q.len() - 1]).abs().sum()
                        ));
                    }
                    if std::env::var("DIAG_STEPS").is_ok() {
                        let steps: Vec<String> = q
                            .windows(2)
                            .map(|w| format!("{:.2}", (&w[1] - &w[0]).abs().sum()))
                            .collect();
                        line.push_str(&format!(
                            "\n      steps {}\n      z {}\n      y {}",
                            steps.join(" "),
                            pos.iter()
                                .map(|p| format!("{:.2}", p.z))
                                .collect::<Vec<_>>()
                                .join(" "),
                            pos.iter()
                                .map(|p| format!("{:.2}", p.y))
                                .collect::<Vec<_>>()
                                .join(" ")
                        ));
                    }
                    line.push_str(&format!(" dP {dp:.2} (min {dmin:.2}) L {l:.3} (min {lmin:.3}) eta {:.3} zmax {zmax:.3}", (lmin / l) * (dmin / dp)));
                }
                if r.success {
                    succ += 1;
                } else if let Some(why) = &r.reason {
                    line.push_str(&format!(" WHY {}", &why[..why.len().min(300)]));
                }
                println!("{line}");
            }
            if succ == n_exec {
                ok_conf += 1;
            }
        }
        println!(
            "== {}: {ok_conf}/{n_conf} configurations all-success",
            sc.name()
        );
    }
}

/// A brute-force probe of the end pose, independent of the planner's own search: 4000 seeded
/// uniform IK starts, each converged solution judged by the validity checker (the ground-truth
/// check's verdict) and its smallest obstacle clearance.
/// The full-pose IK target at `p` with orientation `o`.
fn pose_target(
    p: &nalgebra::Vector3<f64>,
    o: &nalgebra::UnitQuaternion<f64>,
) -> tcpromp::robot::IkTarget {
    tcpromp::robot::IkTarget::pose_wxyz([p.x, p.y, p.z], [o.w, o.i, o.j, o.k]).unwrap()
}

/// Trajectory IK through `targets` from `q0` (default options): whether every step converged,
/// and the configurations.
fn ik_through(
    chain: &tcpromp::robot::Chain,
    targets: &[tcpromp::robot::IkTarget],
    q0: &[f64],
) -> (bool, Vec<nalgebra::DVector<f64>>) {
    let mut solver = tcpromp::robot::IkSolver::new(chain, Default::default()).unwrap();
    let r = solver.solve_trajectory(targets, q0).unwrap();
    let q = r
        .steps
        .iter()
        .map(|st| nalgebra::DVector::from_vec(st.q.clone()))
        .collect();
    (r.all_converged(), q)
}

fn probe_end_pose(s: &AdaptScene) {
    use rand::SeedableRng;
    let p = s.end.position;
    let o = s.end.orientation;
    let target =
        tcpromp::robot::IkTarget::pose_wxyz([p.x, p.y, p.z], [o.w, o.i, o.j, o.k]).unwrap();
    let mut solver = tcpromp::robot::IkSolver::new(
        &s.chain,
        tcpromp::robot::IkOptions {
            max_iterations: 300,
            ..Default::default()
        },
    )
    .unwrap();
    let scene = tcpromp::check::CheckScene {
        chain: &s.chain,
        geometry: &s.geometry,
        obstacles: &s.obstacles,
        walls: &s.walls,
        start: p,
        end: p,
    };
    let mut validity =
        tcpromp::check::validity::ValidityChecker::new(&scene, &Default::default()).unwrap();
    let arm =
        tcpromp::geometry::ArmClearance::new(s.geometry.clone(), s.obstacles.clone()).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
    let (mut converged, mut valid, mut best) = (0, 0, f64::NEG_INFINITY);
    let limits = s.chain.limits().to_vec();
    for _ in 0..4000 {
        let guess = tcpromp::robot::random_start(&limits, &mut rng);
        let r = solver.solve(&target, &guess).unwrap();
        if !r.converged() {
            continue;
        }
        converged += 1;
        if validity.is_valid(&r.q) {
            valid += 1;
        }
        best = f64::max(best, min_obstacle_clearance(&s.chain, &arm, &r.q));
    }
    println!(
        "   probe of the end pose: 4000 starts, {converged} converged, {valid} valid, best obstacle clearance {:.1} mm",
        best * 1e3
    );
}
