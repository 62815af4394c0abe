//! The robot constraint sets' log form (method.md §5, issue 10 item 3): ln F and its gradient
//! for every constraint kind (joint range, waypoint, wall, repeller) against central differences
//! of ln F, at F ≈ 1e-30 and where F has underflowed to exactly 0; and Algorithm 1 driving a
//! step that starts there to α.

use nalgebra::Vector3;
use std::sync::Arc;
use tcpromp::constraints::{
    ConstraintSet, Evaluation, JointRange, MomentSet, Repellers, StepConstraints, VirtualWall,
    Waypoint,
};
use tcpromp::geometry::{ArmClearance, Cylinder, Obstacle, RobotGeometry, Wall};
use tcpromp::optimize::{StepOptions, StepStatus, optimize_step};
use tcpromp::robot::xarm7_gripper;

const MU: [f64; 7] = [0.1, -0.3, 0.2, 1.0, -0.2, 0.6, 0.1];
const SIGMA: [f64; 7] = [0.03, 0.04, 0.03, 0.05, 0.03, 0.04, 0.05];

/// The four kinds, one constraint each, `x` placing it (range: its lower bound above μ₃;
/// waypoint: the target's distance from the mean tool point; wall: how far the mean tool point
/// is beyond it; repeller: a cylinder's radius around the mean tool point).
fn set(kind: usize, x: f64) -> StepConstraints {
    let chain = Arc::new(xarm7_gripper());
    let kin = chain.fk(&MU).unwrap();
    let tool = kin.tool().translation.vector;
    let tf = chain.tool_frame();
    let (mut ranges, mut waypoints, mut walls, mut repellers) = (vec![], vec![], vec![], None);
    match kind {
        0 => ranges.push(JointRange {
            dof: 3,
            lower: MU[3] + x,
            upper: MU[3] + x + 0.3,
        }),
        1 => waypoints.push(Waypoint {
            frame: tf,
            target: tool + Vector3::new(x, 0.3 * x, -0.2 * x),
            tolerance_m: 0.001,
        }),
        2 => walls.push(VirtualWall {
            frame: tf,
            wall: Wall {
                normal: Vector3::y(),
                offset: tool.y - x,
            },
        }),
        _ => {
            let geometry = RobotGeometry::xarm7(&chain).unwrap();
            let cyl = Cylinder::new(tool.x + 0.01, tool.y - 0.02, 0.0, 0.8, x).unwrap();
            let model =
                Arc::new(ArmClearance::new(geometry, vec![Obstacle::Cylinder(cyl)]).unwrap());
            repellers = Some(Repellers::with_witnesses(model, 0.0));
        }
    }
    StepConstraints::new(
        chain,
        MomentSet::Corners,
        ranges,
        waypoints,
        walls,
        repellers,
    )
    .unwrap()
}

fn eval(c: &StepConstraints, mu: &[f64], sigma: &[f64]) -> Evaluation {
    let mut e = Evaluation::default();
    c.evaluate(mu, sigma, true, &mut e);
    e
}

/// The constraint of `c` with the lowest ln F (the repeller set has one per link).
fn lowest(e: &Evaluation) -> usize {
    (0..e.log_probabilities.len())
        .min_by(|&a, &b| e.log_probabilities[a].total_cmp(&e.log_probabilities[b]))
        .unwrap()
}

/// x with ln F(x) = `target` by bisection on [lo, hi] (ln F falls with x for every kind).
fn place(kind: usize, target: f64, mut lo: f64, mut hi: f64, sigma: &[f64]) -> f64 {
    for _ in 0..60 {
        let x = 0.5 * (lo + hi);
        let e = eval(&set(kind, x), &MU, sigma);
        if e.log_probabilities[lowest(&e)] > target {
            lo = x;
        } else {
            hi = x;
        }
    }
    0.5 * (lo + hi)
}

/// The log-form gradient row of the lowest constraint against central differences of its ln F.
fn check_gradient(kind: usize, x: f64, expect_zero_f: bool) {
    let c = set(kind, x);
    let e = eval(&c, &MU, &SIGMA);
    let j = lowest(&e);
    let (f, lf) = (e.probabilities[j], e.log_probabilities[j]);
    assert!(lf.is_finite(), "kind {kind}: ln F = {lf}");
    if expect_zero_f {
        assert!(
            f == 0.0 && lf < -745.0,
            "kind {kind}: F = {f:e}, ln F = {lf}"
        );
    } else {
        assert!(
            (f / 1e-30).ln().abs() < 0.5,
            "kind {kind}: F = {f:e}, expected ≈ 1e-30"
        );
    }
    let n = 7;
    let row_mu = &e.log_grad_mu[j * n..(j + 1) * n];
    let row_ls = &e.log_grad_log_sigma[j * n..(j + 1) * n];
    let norm = row_mu
        .iter()
        .chain(row_ls)
        .fold(0.0f64, |m, g| m.max(g.abs()));
    assert!(
        norm > 1.0,
        "kind {kind}: the log-form gradient is not useful ({norm:e})"
    );
    let h = 1e-6;
    for k in 0..n {
        for (which, row) in [(0, row_mu), (1, row_ls)] {
            let at = |d: f64| {
                let (mut m, mut s) = (MU.to_vec(), SIGMA.to_vec());
                if which == 0 {
                    m[k] += d;
                } else {
                    s[k] *= d.exp();
                }
                eval(&c, &m, &s).log_probabilities[j]
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            let tol = 1e-5 * norm + 1e-6 * fd.abs();
            assert!(
                (row[k] - fd).abs() <= tol,
                "kind {kind} ({}) dof {k} {}: analytic {:e} vs central {fd:e} (tolerance {tol:e})",
                c.label(j),
                if which == 0 { "mu" } else { "log sigma" },
                row[k]
            );
        }
    }
    // The direct gradient is F times the log form's (0 where F underflowed): exactly so for the
    // Cartesian kinds (∂F = F·∂ln F is how they are assembled), within rounding for the joint
    // range, whose ∂F comes from its own closed form (φ differences).
    for (k, (direct, log)) in e.grad_mu[j * n..(j + 1) * n].iter().zip(row_mu).enumerate() {
        assert!(
            (direct - f * log).abs() <= 1e-9 * (f * log).abs(),
            "kind {kind} dof {k}: ∂F {direct:e} vs F·∂ln F {:e}",
            f * log
        );
    }
}

#[test]
fn log_form_gradients_match_central_differences_at_f_1e_minus_30() {
    let target = 1e-30f64.ln();
    let brackets = [(0.0, 2.0), (0.0, 0.5), (0.0, 2.0), (0.05, 0.6)];
    for (kind, &(lo, hi)) in brackets.iter().enumerate() {
        let x = place(kind, target, lo, hi, &SIGMA);
        check_gradient(kind, x, false);
    }
}

#[test]
fn log_form_gradients_match_central_differences_where_f_is_zero() {
    // ln F ≈ −1000: F and ∂F are exactly 0 there, ln F and its gradient are not.
    let brackets = [(0.0, 5.0), (0.0, 2.0), (0.0, 2.0), (0.05, 0.9)];
    for (kind, &(lo, hi)) in brackets.iter().enumerate() {
        let x = place(kind, -1000.0, lo, hi, &SIGMA);
        check_gradient(kind, x, true);
    }
}

/// Algorithm 1 from a step where a joint range or a wall has F = 0 exactly (ln F ≈ −760, no
/// gradient in the paper's term): the log form leads it to α. The step's σ is a fifth of the
/// others' (so z ≈ −39 is a move of centimetres, within the arm's reach), and it gets 1000
/// evaluations instead of the default 200.
#[test]
fn a_robot_step_starting_at_zero_probability_reaches_alpha() {
    let opts = StepOptions {
        max_evaluations: 1000,
        max_outer: 60,
        ..StepOptions::default()
    };
    let sigma: Vec<f64> = SIGMA.iter().map(|s| 0.2 * s).collect();
    for kind in [0, 2] {
        let x = place(kind, -760.0, 0.0, if kind == 0 { 5.0 } else { 2.0 }, &sigma);
        let c = set(kind, x);
        let e = eval(&c, &MU, &sigma);
        assert!(e.probabilities.contains(&0.0), "kind {kind}");
        let alpha = vec![0.95; c.n_constraints()];
        let r = optimize_step(0, &c, &MU, &sigma, &alpha, &opts);
        assert!(
            matches!(r.status, StepStatus::Converged | StepStatus::MaxIters),
            "kind {kind}: {:?}, F {:?}, {r:?}",
            r.status,
            r.probabilities
        );
        assert!(
            r.probabilities.iter().all(|p| *p >= 0.95 - 1e-4),
            "kind {kind}: {:?}",
            r.probabilities
        );
    }
}
