//! Is a Table 4 problem solvable as built? For one problem: the kept trajectories' smallest
//! link–obstacle clearance at the given steps, and, for each step, a brute-force probe of the
//! tool pose (1000 seeded uniform IK starts; the first trajectory's pose at steps 0 and T − 1,
//! which all trajectories share, every trajectory's at the others): how many converge, how many
//! are clear of every obstacle, and the best clearance.
//! `cargo run --release -p tcpromp-experiments --example table4_probe -- SCENARIO CONF STEPS [seed] [box]`
//! (STEPS comma-separated, e.g. `0,25,26,29`).
//!
//! With `box`, instead of the IK probe: the largest whole-arm obstacle clearance inside each step's
//! learned joint-range box (μ⁰ ± 2σ⁰ of the ProMP's marginals, within the hardware limits), by
//! 20000 seeded uniform samples and a coordinate ascent from the best 8. When it is below the
//! repellers' margin (0), no distribution meets that step's ranges and repellers at α = 0.95 each
//! (P(in the box and clear) ≥ 1 − 2·0.05 > 0 would need a clear point in the box): the problem is
//! infeasible as built, whatever the optimiser does.
use rand::SeedableRng;
use tcpromp::adapt::plan::boundary::min_obstacle_clearance;
use tcpromp::geometry::ArmClearance;
use tcpromp::robot::{IkOptions, IkSolver, IkTarget, random_start};
use tcpromp_experiments::problems::{self, BuildOptions};
use tcpromp_experiments::scenarios;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 4 {
        eprintln!("usage: table4_probe SCENARIO CONF STEPS [seed]");
        std::process::exit(2);
    }
    let (scenario, c) = (&args[1], args[2].parse::<usize>().expect("CONF"));
    let steps: Vec<usize> = args[3]
        .split(',')
        .map(|s| s.parse().expect("STEPS"))
        .collect();
    let seed: u64 = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(7);
    let build = BuildOptions::default();
    let spec = problems::spec(scenario, c, seed, &build).expect("spec");
    let tools = problems::tool_trajectories(&spec).expect("tool trajectories");
    let p = problems::build(spec, &build).expect("build");
    let model = ArmClearance::new(p.geometry.clone(), p.spec.obstacles()).expect("clearance model");
    let clearance = |q: &[f64]| min_obstacle_clearance(&p.chain, &model, q);
    if args.get(5).map(String::as_str) == Some("box") {
        let m = tcpromp::optimize::promp::initial_marginals(&p.promp).expect("marginals");
        for &t in &steps {
            let (lo, hi): (Vec<f64>, Vec<f64>) = (0..m.n_dofs())
                .map(|k| {
                    let (mu, s) = (m.mu[(t, k)], m.sigma[(t, k)]);
                    let (l, h) = p.chain.limits()[k];
                    ((mu - 2.0 * s).max(l), (mu + 2.0 * s).min(h))
                })
                .unzip();
            let best = box_max_clearance(&lo, &hi, &clearance);
            println!(
                "{scenario} c{c} step {t}: largest clearance in the learned range box {:.2} mm",
                best * 1e3
            );
        }
        return;
    }
    println!(
        "{scenario} c{c}: kept {} (IK failed {}, tool unsafe {}), boundaries remade {}",
        p.joint_trajectories.len(),
        p.ik_failures,
        p.tool_unsafe,
        p.boundaries_remade
    );
    for (i, q) in p.joint_trajectories.iter().enumerate() {
        let at: Vec<String> = steps
            .iter()
            .map(|&t| {
                let row: Vec<f64> = q.row(t).iter().copied().collect();
                format!("{:.1}", clearance(&row) * 1e3)
            })
            .collect();
        println!(
            "  trajectory {i}: clearance (mm) at steps {steps:?}: {}",
            at.join(" ")
        );
    }
    let o = scenarios::tool_orientation();
    let ik = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&p.chain, ik).expect("IK solver");
    let limits = p.chain.limits().to_vec();
    let last = p.spec.template.positions.len() - 1;
    for &t in &steps {
        let shared = t == 0 || t == last;
        for (i, tool) in tools
            .iter()
            .enumerate()
            .take(if shared { 1 } else { tools.len() })
        {
            let x = tool.positions[t];
            let target = IkTarget::pose_wxyz([x.x, x.y, x.z], [o.w, o.i, o.j, o.k]).expect("pose");
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(99);
            let (mut converged, mut clear, mut best) = (0, 0, f64::NEG_INFINITY);
            for _ in 0..1000 {
                let r = solver
                    .solve(&target, &random_start(&limits, &mut rng))
                    .expect("IK");
                if !r.converged() {
                    continue;
                }
                converged += 1;
                let m = clearance(&r.q);
                clear += usize::from(m > 0.0);
                best = best.max(m);
            }
            println!(
                "  step {t} tool {i} ({:.3}, {:.3}, {:.3}): 1000 starts, {converged} converged, {clear} clear, best clearance {:.1} mm",
                x.x,
                x.y,
                x.z,
                best * 1e3
            );
        }
    }
}

/// The largest `clearance` over the box [lo, hi]: 20000 seeded uniform samples, then a coordinate
/// ascent (steps from a quarter of each side, halved 12 times) from the best 8.
fn box_max_clearance(lo: &[f64], hi: &[f64], clearance: &dyn Fn(&[f64]) -> f64) -> f64 {
    use rand::Rng;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(17);
    let mut samples: Vec<(f64, Vec<f64>)> = (0..20000)
        .map(|_| {
            let q: Vec<f64> = lo
                .iter()
                .zip(hi)
                .map(|(l, h)| l + (h - l) * rng.random::<f64>())
                .collect();
            (clearance(&q), q)
        })
        .collect();
    samples.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut best = f64::NEG_INFINITY;
    for (mut c, mut q) in samples.into_iter().take(8) {
        let mut step: Vec<f64> = lo.iter().zip(hi).map(|(l, h)| 0.25 * (h - l)).collect();
        for _ in 0..12 {
            let mut improved = true;
            while improved {
                improved = false;
                for k in 0..q.len() {
                    for dir in [-1.0, 1.0] {
                        let mut x = q.clone();
                        x[k] = (x[k] + dir * step[k]).clamp(lo[k], hi[k]);
                        let cx = clearance(&x);
                        if cx > c {
                            (c, q) = (cx, x);
                            improved = true;
                        }
                    }
                }
            }
            step.iter_mut().for_each(|s| *s *= 0.5);
        }
        best = best.max(c);
    }
    best
}
