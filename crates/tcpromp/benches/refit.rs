//! Optimisation 2 (the refit) on the robot segment problem (xArm7 + gripper, three-obstacle
//! scene, 7 dofs × 35 basis functions, 30 steps): the targets are the Optimisation-1 marginals.
//! Before the timing it prints how well the refit reproduces them (σ residuals at feature and
//! non-feature steps, mean residuals) and the share of the initial 2σ ranges kept before and
//! after the refit. `7x35` is the first refit (prior: the learned ProMP), `7x35_second_pass` a
//! later pass's (prior: that refit's result, the feature steps asked again).
//!
//! Run: `cargo bench -p tcpromp --bench refit -- --warm-up-time 1 --measurement-time 3`

#[path = "../tests/optimize_support/segment.rs"]
mod segment;

use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use tcpromp::optimize::promp::{initial_marginals, refit_promp};
use tcpromp::optimize::refit::RefitOptions;
use tcpromp::optimize::robot::range_kept;
use tcpromp::optimize::{Algorithm1Options, optimize_marginals};

fn bench(c: &mut Criterion) {
    let Some((promp, task)) = segment::for_bench() else {
        return;
    };
    let (initial, sets) = segment::prior_and_sets(&promp, &task);
    let step_constraints = segment::uniform(&sets, task.alpha);
    let r = optimize_marginals(&initial, &step_constraints, &Algorithm1Options::default()).unwrap();
    let opts = RefitOptions::default();
    let start = std::time::Instant::now();
    let (refitted, fit) = refit_promp(&promp, &r.marginals, &opts).unwrap();
    let elapsed = start.elapsed().as_secs_f64();
    let after = initial_marginals(&refitted).unwrap();
    let before_kept = range_kept(&initial, &r.marginals).unwrap();
    let after_kept = range_kept(&initial, &after).unwrap();
    let (mut feat, mut other) = (Vec::new(), Vec::new());
    let (mut mfeat, mut mother) = (0.0f64, 0.0f64);
    for t in 0..initial.n_steps() {
        for k in 0..initial.n_dofs() {
            let rel = after.sigma[(t, k)] / r.marginals.sigma[(t, k)] - 1.0;
            let dm = (after.mu[(t, k)] - r.marginals.mu[(t, k)]).abs();
            if r.feature_steps.contains(&t) {
                feat.push(rel);
                mfeat = mfeat.max(dm);
            } else {
                other.push(rel);
                mother = mother.max(dm);
            }
        }
    }
    let stats = |v: &[f64]| {
        let n = v.len().max(1) as f64;
        let mean = v.iter().sum::<f64>() / n;
        let mean_abs = v.iter().map(|x| x.abs()).sum::<f64>() / n;
        let max_abs = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        format!("mean {mean:+.3e}, mean |.| {mean_abs:.3e}, max |.| {max_abs:.3e}")
    };
    let basis = promp.basis().matrix(promp.n_steps());
    let sv = basis.clone().svd(false, false).singular_values;
    eprintln!(
        "robot segment: {} feature steps {:?}; basis {}×{} singular values {:.3e}..{:.3e}",
        r.feature_steps.len(),
        r.feature_steps,
        basis.nrows(),
        basis.ncols(),
        sv.min(),
        sv.max()
    );
    eprintln!(
        "refit: {elapsed:.4} s, {} iterations, {:?}, {} targets raised to the noise floor; Σ_w* Cholesky {}",
        fit.iterations,
        fit.status,
        fit.targets_raised,
        if fit.w_cov.clone().cholesky().is_some() {
            "ok"
        } else {
            "FAILS"
        }
    );
    eprintln!("σ(refit)/σ* − 1 at feature steps: {}", stats(&feat));
    eprintln!("σ(refit)/σ* − 1 at other steps:   {}", stats(&other));
    eprintln!("|μ(refit) − μ*| max: feature steps {mfeat:.3e} rad, other steps {mother:.3e} rad");
    eprintln!(
        "residuals reported: mean max {:.3e}, rms {:.3e}; σ max {:.3e}, rel max {:.3e}",
        fit.mean_residual_max,
        fit.mean_residual_rms,
        fit.sigma_residual_max,
        fit.sigma_residual_rel_max
    );
    eprintln!("range kept: before the refit {before_kept:.4}, after {after_kept:.4}");

    // A later pass's refit as the re-detection passes run it: the prior is the refitted ProMP
    // (built from its factor), the targets its own marginals with the feature steps asked again
    // for the part of the change the first refit did not reach.
    let mut second = after.clone();
    for &t in &r.feature_steps {
        for k in 0..second.n_dofs() {
            second.mu[(t, k)] = r.marginals.mu[(t, k)];
            second.sigma[(t, k)] = r.marginals.sigma[(t, k)];
        }
    }
    let (_, fit2) = refit_promp(&refitted, &second, &opts).unwrap();
    eprintln!(
        "second-pass refit: {} iterations, {:?}, objective {:.4e}",
        fit2.iterations, fit2.status, fit2.covariance_objective
    );

    let mut group = c.benchmark_group("refit_robot_segment");
    group.sample_size(10);
    group.bench_function("7x35", |b| {
        b.iter(|| refit_promp(black_box(&promp), &r.marginals, &opts).unwrap())
    });
    group.bench_function("7x35_second_pass", |b| {
        b.iter(|| refit_promp(black_box(&refitted), &second, &opts).unwrap())
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
