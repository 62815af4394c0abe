//! Tests of the own L-BFGS and the argmin adapter.

use super::*;

/// Rosenbrock in n dimensions.
struct Rosenbrock(usize);

impl Objective for Rosenbrock {
    fn dim(&self) -> usize {
        self.0
    }
    fn value_and_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        g.iter_mut().for_each(|v| *v = 0.0);
        let mut f = 0.0;
        for i in 0..self.0 - 1 {
            let a = x[i + 1] - x[i] * x[i];
            let b = 1.0 - x[i];
            f += 100.0 * a * a + b * b;
            g[i] += -400.0 * a * x[i] - 2.0 * b;
            g[i + 1] += 200.0 * a;
        }
        f
    }
}

#[test]
fn own_lbfgs_finds_the_rosenbrock_minimum() {
    let r = minimize(
        &Rosenbrock(6),
        &[-1.2, 1.0, -1.2, 1.0, -1.2, 1.0],
        &LbfgsOptions::default(),
    );
    assert_eq!(r.status, LbfgsStatus::Converged, "{r:?}");
    assert!(r.x.iter().all(|v| (v - 1.0).abs() < 1e-5), "{r:?}");
}

#[test]
fn argmin_lbfgs_finds_the_rosenbrock_minimum() {
    let r = minimize_argmin(
        &Rosenbrock(6),
        &[-1.2, 1.0, -1.2, 1.0, -1.2, 1.0],
        &LbfgsOptions::default(),
    );
    assert!(r.x.iter().all(|v| (v - 1.0).abs() < 1e-4), "{r:?}");
}

/// |x₀| + 0.01 x₁²: a kink at x₀ = 0.
struct Kink;

impl Objective for Kink {
    fn dim(&self) -> usize {
        2
    }
    fn value_and_gradient(&self, x: &[f64], g: &mut [f64]) -> f64 {
        g[0] = x[0].signum();
        g[1] = 0.02 * x[1];
        x[0].abs() + 0.01 * x[1] * x[1]
    }
}

#[test]
fn a_line_search_budget_bounds_the_zoom_into_a_kink() {
    let opts = LbfgsOptions {
        max_iters: 30,
        ..LbfgsOptions::default()
    };
    let x0 = [0.3, 1.0];
    let f0 = Kink.value_and_gradient(&x0, &mut [0.0; 2]);
    let run =
        |budget: usize| minimize_warm_with(&Kink, &x0, &opts, &mut LbfgsMemory::default(), budget);
    let full = run(LINE_SEARCH_EVALUATIONS);
    let capped = run(8);
    // Each line search of the capped run (the iterations and a last, failed one) takes at
    // most 8 evaluations plus the fallback's one.
    assert!(
        capped.evaluations <= 1 + 9 * (capped.iterations + 1),
        "{capped:?}"
    );
    // The strong-Wolfe zoom into the kink costs the full budget far more.
    assert!(
        full.evaluations > 2 * capped.evaluations,
        "{full:?} vs {capped:?}"
    );
    // Both descend.
    assert!(full.value < f0 && capped.value < f0, "{full:?} {capped:?}");
}

#[test]
fn a_nonfinite_start_stops_at_once() {
    struct Bad;
    impl Objective for Bad {
        fn dim(&self) -> usize {
            1
        }
        fn value_and_gradient(&self, _x: &[f64], g: &mut [f64]) -> f64 {
            g[0] = f64::NAN;
            f64::NAN
        }
    }
    let r = minimize(&Bad, &[0.0], &LbfgsOptions::default());
    assert_eq!(r.status, LbfgsStatus::LineSearchFailed);
    assert_eq!(r.iterations, 0);
}

#[test]
fn a_reused_workspace_and_memory_give_the_iterations_of_fresh_ones() {
    let opts = LbfgsOptions {
        memory: 3,
        ..LbfgsOptions::default()
    };
    let (x6, x3) = ([-1.2, 1.0, -1.2, 1.0, -1.2, 1.0], [0.5, -0.3, 0.8]);
    let fresh = |n: usize, x0: &[f64]| {
        minimize_warm_with(
            &Rosenbrock(n),
            x0,
            &opts,
            &mut LbfgsMemory::default(),
            LINE_SEARCH_EVALUATIONS,
        )
    };
    let (f6, f3) = (fresh(6, &x6), fresh(3, &x3));
    assert_eq!(f6.status, LbfgsStatus::Converged, "{f6:?}");
    assert!(f6.iterations > 10 && f3.iterations > 5, "{f6:?} {f3:?}");
    // One workspace, one memory (emptied between problems), the two problems alternating.
    let (mut ws, mut memory) = (LbfgsWorkspace::default(), LbfgsMemory::default());
    for (n, x0, f) in [(6, &x6[..], &f6), (3, &x3[..], &f3), (6, &x6[..], &f6)] {
        memory.reset(None);
        let s = minimize_warm_in(
            &Rosenbrock(n),
            x0,
            &opts,
            &mut memory,
            LINE_SEARCH_EVALUATIONS,
            &mut ws,
        );
        let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(ws.x()), bits(&f.x), "n = {n}");
        assert_eq!(
            (s.value.to_bits(), s.iterations, s.evaluations, s.status),
            (f.value.to_bits(), f.iterations, f.evaluations, f.status)
        );
        assert!(memory.len() <= 3);
    }
    // A copied memory is the same model: the same direction from it.
    let mut copy = LbfgsMemory::preconditioned(vec![2.0; 6]);
    copy.copy_from(&memory);
    let v = [1.0, -2.0, 0.5, 0.25, 3.0, -1.0];
    let (mut a, mut b) = ([0.0; 6], [0.0; 6]);
    memory.apply_inverse(&v, &mut a);
    copy.apply_inverse(&v, &mut b);
    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    assert!(copy.inverse_diagonal().is_none());
}

/// The fixed-length two-loop recursion (θ of length 2, 4, 6) gives the bits of the general
/// one, for 0–9 pairs, with and without D, and over a memory whose pairs wrap around the ring
/// buffer (two halves).
#[test]
fn the_fixed_length_two_loop_gives_the_bits_of_the_general_one() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let mut wrapped = 0;
    for n in [2usize, 4, 6] {
        for k in 0..=9 {
            for shift in [0, 3] {
                for with_diag in [false, true] {
                    let mut random = |lo: f64, hi: f64| -> Vec<f64> {
                        (0..n).map(|_| rng.random_range(lo..hi)).collect()
                    };
                    let mut pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)> =
                        VecDeque::with_capacity(k.max(1));
                    // k pairs, then `shift` times: drop the oldest, push a new one (in a ring
                    // buffer of capacity k the newest pairs wrap around).
                    let mut pair = |i: usize| {
                        let (s, y) = (random(-1.0, 1.0), random(-1.0, 1.0));
                        let rho = 1.0 / (dot(&s, &y).abs() + 1.0 + i as f64);
                        (s, y, rho)
                    };
                    for i in 0..k {
                        pairs.push_back(pair(i));
                    }
                    for i in 0..shift.min(k) {
                        pairs.pop_front();
                        pairs.push_back(pair(k + i));
                    }
                    wrapped += usize::from(!pairs.as_slices().1.is_empty());
                    let diag = with_diag.then(|| random(0.1, 2.0));
                    let d0 = random(-2.0, 2.0);
                    let (mut fixed, mut general) = (d0.clone(), d0);
                    let (mut a_fixed, mut a_general) = (vec![0.0; k.max(1)], vec![0.0; k.max(1)]);
                    two_loop(&pairs, diag.as_deref(), &mut fixed, &mut a_fixed, 0.7);
                    two_loop_sized(
                        &pairs,
                        diag.as_deref(),
                        &mut general,
                        &mut a_general,
                        0.7,
                        usize::MAX,
                    );
                    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    assert_eq!(bits(&fixed), bits(&general), "n {n}, {k} pairs");
                    assert_eq!(bits(&a_fixed), bits(&a_general), "n {n}, {k} pairs");
                }
            }
        }
    }
    assert!(wrapped > 0, "no memory wrapped around");
}
