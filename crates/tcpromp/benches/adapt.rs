//! Algorithm 2 benchmarks (issue 11 targets on the 2-core machine): offline ≤ 1 s per segment,
//! one online execution ≤ 0.5 ms median without the ground-truth checks, the final check ≤ 1 ms.
//!
//! Run: `cargo bench -p tcpromp --bench adapt -- --warm-up-time 1 --measurement-time 5`
//!
//! `online_single_obstacle` is timed with the executor's own clock (`Execution::online_s`, which
//! leaves out every ground-truth check); `final_check_*` is the dense check of an executed
//! trajectory alone.

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::path::Path;
use std::time::Duration;
use tcpromp::adapt::{AdaptOptions, AdaptScene, Demonstrations, Executor, NoObserver, plan};
use tcpromp::check::{CheckScene, CheckSettings, check_trajectory};
use tcpromp::demo::DEFAULT_N_STEPS;
use tcpromp::scene::Scene;

fn scene(name: &str) -> AdaptScene {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(name);
    AdaptScene::from_scene(&Scene::load(&p).expect("shipped scene")).expect("adapt scene")
}

fn adapt(c: &mut Criterion) {
    let demos = Demonstrations::synthetic(7, DEFAULT_N_STEPS).unwrap();
    let opts = AdaptOptions::default();
    let mut g = c.benchmark_group("adapt_offline");
    g.sample_size(10);
    for name in ["single_obstacle.toml", "three_obstacles.toml"] {
        let s = scene(name);
        g.bench_function(name.trim_end_matches(".toml"), |b| {
            b.iter(|| black_box(plan(&s, &demos, &opts, &NoObserver).unwrap().segments.len()))
        });
    }
    g.finish();
    for name in ["single_obstacle.toml", "three_obstacles.toml"] {
        let s = scene(name);
        let p = plan(&s, &demos, &opts, &NoObserver).unwrap();
        let ex = Executor::new(&s, &p).unwrap();
        let label = name.trim_end_matches(".toml");
        let mut seed = 0;
        c.bench_function(&format!("online_{label}"), |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    seed += 1;
                    let e = ex.execute(seed).unwrap();
                    total += Duration::from_secs_f64(e.online_s);
                }
                total
            })
        });
        let e = ex.execute(1).unwrap();
        let traj = e.trajectory.unwrap();
        let check_scene = CheckScene {
            chain: &s.chain,
            geometry: &s.geometry,
            obstacles: &s.obstacles,
            walls: &s.walls,
            start: s.start.position,
            end: s.end.position,
        };
        c.bench_function(&format!("final_check_{label}"), |b| {
            b.iter(|| {
                black_box(
                    check_trajectory(&check_scene, &traj, &CheckSettings::default())
                        .unwrap()
                        .clear,
                )
            })
        });
    }
}

criterion_group!(benches, adapt);
criterion_main!(benches);
