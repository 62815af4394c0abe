//! Time parametrisation of a joint path under velocity and acceleration limits: the step from a
//! ProMP's phase (or a trajectory's steps) to the times, velocities and accelerations a robot
//! controller takes.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_i | `q` | the path, n_steps × n_dofs (rows are steps, rad or m) |
//! | s_i = i/(n_steps − 1) | — | the phase of step i, uniform |
//! | τ = t/T | — | normalised time |
//! | s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ | [`phase_of_time`] | rest-to-rest time scaling (zero ṡ, s̈ at both ends) |
//! | T | `duration_s` | the duration (s) |
//! | v_max, a_max | [`TimingLimits`] | per-joint velocity (rad/s) and acceleration (rad/s²) limits |
//! | q̇, q̈ | `qd`, `qdd` | velocities and accelerations at the steps |
//!
//! The path keeps its points; only their times are chosen. Step i is reached at t_i = T τ_i with
//! s(τ_i) = s_i, so the motion starts and ends at rest. Path derivatives are finite differences
//! in the phase (q'_i central, one-sided at the ends; q''_i the second difference), and
//! q̇_i = q'_i ṡ(τ_i)/T, q̈_i = (q''_i ṡ(τ_i)² + q'_i s̈(τ_i))/T². With D1 the largest |Δq/Δs| of a
//! joint and D2 its largest |Δ²q/Δs²|, max ṡ = 15/8 and max |s̈| = 10/√3 give the shortest
//! duration that keeps every joint within its limits:
//!
//! T_min = max over joints of max(15/8 · D1 / v_max, √((15/8)² D2 + 10/√3 · D1) / a_max)).
//!
//! With T ≥ T_min the reported q̇_i and q̈_i are within the limits, and so are the difference
//! quotients a reader can form from the points: |q_{i+1} − q_i| / (t_{i+1} − t_i) ≤ v_max and
//! |q̇_{i+1} − q̇_i| / (t_{i+1} − t_i) ≤ a_max (mean-value bounds of the same construction). A
//! controller's interpolation between points is its own: the limits are guaranteed at the points
//! and for these quotients, not for every spline a controller may draw through them.
//!
//! A requested duration shorter than T_min is refused ([`Error::InvalidInput`] naming the joint
//! and the limit that need more time); the trajectory is never stretched silently.

use crate::{Error, Result};
use nalgebra::DMatrix;

/// Default joint acceleration limit (rad/s², m/s² for prismatic joints) when none is stated. A
/// URDF carries velocity limits but no acceleration limits; 2 rad/s² is a conservative figure,
/// below what arm controllers such as the xArm's accept, so that a trajectory made with the
/// default is gentle. State the controller's own limit with the option that sets it.
pub const DEFAULT_MAX_ACCELERATION: f64 = 2.0;

/// The largest phase rate of the rest-to-rest scaling, max ṡ over τ ∈ [0, 1] (at τ = ½).
const MAX_PHASE_RATE: f64 = 15.0 / 8.0;

/// The largest |s̈| of the rest-to-rest scaling (at τ = ½ ± 1/(2√3)): 10/√3.
const MAX_PHASE_ACCELERATION: f64 = 5.773_502_691_896_258;

/// Shortest duration when the path does not move at all (s).
pub const MIN_DURATION_S: f64 = 0.01;

/// Per-joint velocity and acceleration limits.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingLimits {
    /// Joint names, in dof order (the names a controller knows the joints by).
    pub joint_names: Vec<String>,
    /// Velocity limit per joint (rad/s or m/s), positive; `f64::INFINITY` for none.
    pub max_velocity: Vec<f64>,
    /// Acceleration limit per joint (rad/s² or m/s²), positive and finite.
    pub max_acceleration: Vec<f64>,
}

impl TimingLimits {
    /// Validated limits.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] when the lengths differ; [`Error::InvalidInput`] for a
    /// velocity limit that is not positive (∞ is allowed) or an acceleration limit that is not
    /// positive and finite.
    pub fn new(
        joint_names: Vec<String>,
        max_velocity: Vec<f64>,
        max_acceleration: Vec<f64>,
    ) -> Result<Self> {
        for (what, v) in [
            ("velocity limits", &max_velocity),
            ("acceleration limits", &max_acceleration),
        ] {
            if v.len() != joint_names.len() {
                return Err(Error::DimensionMismatch {
                    what: what.into(),
                    expected: joint_names.len(),
                    found: v.len(),
                });
            }
        }
        for (d, name) in joint_names.iter().enumerate() {
            if max_velocity[d].is_nan() || max_velocity[d] <= 0.0 {
                return Err(Error::invalid(
                    format!("velocity limit of joint {name}"),
                    format!("{} must be positive (rad/s)", max_velocity[d]),
                ));
            }
            let a = max_acceleration[d];
            if !(a.is_finite() && a > 0.0) {
                return Err(Error::invalid(
                    format!("acceleration limit of joint {name}"),
                    format!("{a} must be a positive finite number (rad/s²)"),
                ));
            }
        }
        Ok(TimingLimits {
            joint_names,
            max_velocity,
            max_acceleration,
        })
    }

    /// The velocity limits of a robot's URDF (its movable joints, in dof order) and one stated
    /// acceleration limit for every joint.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when `max_acceleration` is not positive and finite.
    pub fn from_chain(chain: &crate::robot::Chain, max_acceleration: f64) -> Result<Self> {
        let names: Vec<String> = chain.dof_names().iter().map(|s| s.to_string()).collect();
        let velocity: Vec<f64> = chain.dof_joints().map(|j| j.max_velocity).collect();
        let n = names.len();
        TimingLimits::new(names, velocity, vec![max_acceleration; n])
    }

    /// Number of joints.
    pub fn n_dofs(&self) -> usize {
        self.joint_names.len()
    }
}

/// A path with its time parametrisation: times, positions, velocities, accelerations.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedTrajectory {
    /// Joint names, in dof order.
    pub joint_names: Vec<String>,
    /// Time of each step from the start (s): 0 first, `duration_s` last, strictly increasing.
    pub times: Vec<f64>,
    /// Positions, n_steps × n_dofs (rows are time).
    pub q: DMatrix<f64>,
    /// Velocities, n_steps × n_dofs; zero at the first and last step.
    pub qd: DMatrix<f64>,
    /// Accelerations, n_steps × n_dofs; zero at the first and last step.
    pub qdd: DMatrix<f64>,
    /// The duration T (s).
    pub duration_s: f64,
    /// The shortest duration the limits allow for this path, T_min (s).
    pub min_duration_s: f64,
}

impl TimedTrajectory {
    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.q.nrows()
    }

    /// Largest |q̇| / v_max and |q̈| / a_max over steps and joints (≤ 1 within the limits).
    pub fn limit_ratios(&self, limits: &TimingLimits) -> (f64, f64) {
        let mut ratio = (0.0f64, 0.0f64);
        for i in 0..self.n_steps() {
            for d in 0..self.q.ncols() {
                ratio.0 = ratio.0.max(self.qd[(i, d)].abs() / limits.max_velocity[d]);
                ratio.1 = ratio
                    .1
                    .max(self.qdd[(i, d)].abs() / limits.max_acceleration[d]);
            }
        }
        ratio
    }
}

/// The rest-to-rest time scaling s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ with its first two derivatives
/// (ṡ, s̈ with respect to τ).
pub fn phase_of_time(tau: f64) -> (f64, f64, f64) {
    let t2 = tau * tau;
    let s = t2 * tau * (10.0 - 15.0 * tau + 6.0 * t2);
    let sd = 30.0 * t2 * (1.0 - tau) * (1.0 - tau);
    let sdd = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau);
    (s, sd, sdd)
}

/// The τ ∈ [0, 1] with s(τ) = `s` (bisection; s is strictly increasing on (0, 1)).
fn time_of_phase(s: f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if phase_of_time(mid).0 < s {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= f64::EPSILON {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// Times a path (its steps at uniform phase) under `limits`, rest to rest.
///
/// `duration_s`: the duration T; `None` takes the shortest the limits allow, rounded up to
/// 0.01 s (at least [`MIN_DURATION_S`]).
///
/// # Errors
/// [`Error::DimensionMismatch`] when `q` has another joint count than `limits`;
/// [`Error::InvalidInput`] for fewer than 2 steps, a duration that is not positive and finite,
/// or one shorter than the limits allow (the message names the joint, the limit and T_min);
/// [`Error::NotFinite`] for NaN positions.
pub fn time_parametrize(
    q: &DMatrix<f64>,
    limits: &TimingLimits,
    duration_s: Option<f64>,
) -> Result<TimedTrajectory> {
    let (n, n_dofs) = q.shape();
    if n_dofs != limits.n_dofs() {
        return Err(Error::DimensionMismatch {
            what: "path joints".into(),
            expected: limits.n_dofs(),
            found: n_dofs,
        });
    }
    if n < 2 {
        return Err(Error::invalid("path", "needs at least 2 steps to be timed"));
    }
    if let Some(i) = (0..n).find(|&i| q.row(i).iter().any(|v| !v.is_finite())) {
        return Err(Error::NotFinite {
            what: "path positions".into(),
            location: format!("step {i}"),
        });
    }
    let ds = 1.0 / (n - 1) as f64;
    // Path derivatives with respect to the phase: secants σ_i = (q_{i+1} − q_i)/Δs, central
    // first derivatives (one-sided at the ends), second differences (copied to the ends, where
    // ṡ = 0 makes them irrelevant).
    let secant = DMatrix::from_fn(n - 1, n_dofs, |i, d| (q[(i + 1, d)] - q[(i, d)]) / ds);
    let d1 = DMatrix::from_fn(n, n_dofs, |i, d| match i {
        0 => secant[(0, d)],
        _ if i == n - 1 => secant[(n - 2, d)],
        _ => 0.5 * (secant[(i - 1, d)] + secant[(i, d)]),
    });
    let d2 = DMatrix::from_fn(n, n_dofs, |i, d| {
        if n < 3 {
            return 0.0;
        }
        let c = i.clamp(1, n - 2);
        (secant[(c, d)] - secant[(c - 1, d)]) / ds
    });
    let mut t_min = 0.0f64;
    let mut binding = None;
    for d in 0..n_dofs {
        let bound1 = secant.column(d).amax();
        let bound2 = d2.column(d).amax();
        let by_velocity = MAX_PHASE_RATE * bound1 / limits.max_velocity[d];
        let by_acceleration = ((MAX_PHASE_RATE * MAX_PHASE_RATE * bound2
            + MAX_PHASE_ACCELERATION * bound1)
            / limits.max_acceleration[d])
            .sqrt();
        for (t, which) in [(by_velocity, "velocity"), (by_acceleration, "acceleration")] {
            if t > t_min {
                t_min = t;
                binding = Some((d, which));
            }
        }
    }
    let duration = match duration_s {
        None => ((t_min * 100.0).ceil() / 100.0).max(MIN_DURATION_S),
        Some(t) if !(t.is_finite() && t > 0.0) => {
            return Err(Error::invalid(
                "duration",
                format!("{t} s must be a positive finite number"),
            ));
        }
        Some(t) if t < t_min => {
            let (d, which) = binding.expect("t_min > 0 has a binding joint");
            let limit = match which {
                "velocity" => format!("{} rad/s", limits.max_velocity[d]),
                _ => format!("{} rad/s²", limits.max_acceleration[d]),
            };
            return Err(Error::invalid(
                "duration",
                format!(
                    "{t} s is shorter than the {t_min:.4} s this path needs: joint {} would \
                     exceed its {which} limit of {limit}; ask for at least {:.2} s or leave \
                     the duration out",
                    limits.joint_names[d],
                    (t_min * 100.0).ceil() / 100.0
                ),
            ));
        }
        Some(t) => t,
    };
    let mut times = Vec::with_capacity(n);
    let mut qd = DMatrix::zeros(n, n_dofs);
    let mut qdd = DMatrix::zeros(n, n_dofs);
    for i in 0..n {
        let tau = match i {
            0 => 0.0,
            _ if i == n - 1 => 1.0,
            _ => time_of_phase(i as f64 * ds),
        };
        let (_, sd, sdd) = phase_of_time(tau);
        times.push(duration * tau);
        for d in 0..n_dofs {
            // `+ 0.0` writes a zero as 0, not −0.
            qd[(i, d)] = d1[(i, d)] * sd / duration + 0.0;
            qdd[(i, d)] = (d2[(i, d)] * sd * sd + d1[(i, d)] * sdd) / (duration * duration) + 0.0;
        }
    }
    Ok(TimedTrajectory {
        joint_names: limits.joint_names.clone(),
        times,
        q: q.clone(),
        qd,
        qdd,
        duration_s: duration,
        min_duration_s: t_min,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits(n: usize, v: f64, a: f64) -> TimingLimits {
        TimingLimits::new(
            (1..=n).map(|k| format!("j{k}")).collect(),
            vec![v; n],
            vec![a; n],
        )
        .unwrap()
    }

    /// A wavy two-joint path at n steps.
    fn path(n: usize) -> DMatrix<f64> {
        DMatrix::from_fn(n, 2, |i, d| {
            let s = i as f64 / (n - 1) as f64;
            (1.0 + d as f64) * (3.0 * s).sin() - 0.4 * s * s
        })
    }

    /// Independent check from the points alone: reported values and difference quotients.
    fn within(tr: &TimedTrajectory, l: &TimingLimits, slack: f64) -> bool {
        let (rv, ra) = tr.limit_ratios(l);
        let mut ok = rv <= 1.0 + slack && ra <= 1.0 + slack;
        for i in 0..tr.n_steps() - 1 {
            let dt = tr.times[i + 1] - tr.times[i];
            for d in 0..tr.q.ncols() {
                let v = (tr.q[(i + 1, d)] - tr.q[(i, d)]).abs() / dt;
                let a = (tr.qd[(i + 1, d)] - tr.qd[(i, d)]).abs() / dt;
                ok &= v <= l.max_velocity[d] * (1.0 + slack);
                ok &= a <= l.max_acceleration[d] * (1.0 + slack);
            }
        }
        ok
    }

    #[test]
    fn the_scaling_is_rest_to_rest_with_the_stated_maxima() {
        assert_eq!(phase_of_time(0.0), (0.0, 0.0, 0.0));
        let (s, sd, sdd) = phase_of_time(1.0);
        assert!((s - 1.0).abs() < 1e-15 && sd.abs() < 1e-15 && sdd.abs() < 1e-12);
        let (mut m1, mut m2) = (0.0f64, 0.0f64);
        for k in 0..=100_000 {
            let (_, sd, sdd) = phase_of_time(k as f64 / 100_000.0);
            m1 = m1.max(sd);
            m2 = m2.max(sdd.abs());
        }
        assert!(m1 <= MAX_PHASE_RATE && MAX_PHASE_RATE - m1 < 1e-9, "{m1}");
        assert!(m2 <= MAX_PHASE_ACCELERATION + 1e-12 && MAX_PHASE_ACCELERATION - m2 < 1e-6);
        for s in [0.0, 1e-6, 0.3, 0.5, 0.999] {
            assert!((phase_of_time(time_of_phase(s)).0 - s).abs() < 1e-14, "{s}");
        }
    }

    #[test]
    fn the_shortest_duration_meets_the_limits_and_is_tight() {
        for (n, v, a) in [
            (30, 1.0, 2.0),
            (100, 0.5, 20.0),
            (7, 3.0, 0.3),
            (2, 1.0, 1.0),
        ] {
            let l = limits(2, v, a);
            let q = path(n);
            let tr = time_parametrize(&q, &l, None).unwrap();
            assert!(tr.duration_s >= tr.min_duration_s);
            assert!(within(&tr, &l, 1e-12), "n = {n}");
            let exact = time_parametrize(&q, &l, Some(tr.min_duration_s)).unwrap();
            assert!(within(&exact, &l, 1e-12), "n = {n} at T_min");
            // Tight: the limits are what set T_min, so 10 % less is refused by name.
            let e = time_parametrize(&q, &l, Some(0.9 * tr.min_duration_s))
                .unwrap_err()
                .to_string();
            assert!(e.contains("shorter than") && e.contains("joint j"), "{e}");
            // Rest to rest, first and last points as given.
            let last = tr.n_steps() - 1;
            assert!(tr.qd.row(0).amax() == 0.0 && tr.qd.row(last).amax() < 1e-12);
            assert!(tr.qdd.row(0).amax() == 0.0 && tr.qdd.row(last).amax() < 1e-9);
            assert!((tr.times[last] - tr.duration_s).abs() < 1e-12 && tr.times[0] == 0.0);
            assert!(tr.times.windows(2).all(|w| w[1] > w[0]));
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(20_261_216),
            ..proptest::prelude::ProptestConfig::default()
        })]
        /// Any path, any limits: at T_min and above, the points and their difference quotients
        /// are within the limits (the bounds of the module header hold, not only for smooth
        /// paths).
        #[test]
        fn any_path_at_its_shortest_duration_is_within_the_limits(
            values in proptest::collection::vec(-3.0f64..3.0, 2 * 3..2 * 40),
            v in 0.1f64..5.0,
            a in 0.1f64..20.0,
            stretch in 1.0f64..3.0,
        ) {
            let n = values.len() / 2;
            let q = DMatrix::from_row_slice(n, 2, &values[..2 * n]);
            let l = limits(2, v, a);
            let shortest = time_parametrize(&q, &l, None).unwrap();
            proptest::prop_assert!(within(&shortest, &l, 1e-9));
            let t = shortest.min_duration_s.max(MIN_DURATION_S) * stretch;
            let longer = time_parametrize(&q, &l, Some(t)).unwrap();
            proptest::prop_assert!(within(&longer, &l, 1e-9));
            proptest::prop_assert!((longer.times[n - 1] - t).abs() <= 1e-12 * t);
        }
    }

    #[test]
    fn a_longer_duration_scales_velocities_down() {
        let l = limits(2, 1.0, 2.0);
        let q = path(30);
        let a = time_parametrize(&q, &l, Some(20.0)).unwrap();
        let b = time_parametrize(&q, &l, Some(40.0)).unwrap();
        assert!((&a.qd - &b.qd * 2.0).amax() < 1e-12);
        assert!((&a.qdd - &b.qdd * 4.0).amax() < 1e-12);
        // The reported velocities agree with the positions (the difference quotients) to the
        // finite-difference error of this smooth path.
        let mid = 15;
        let fd = (a.q[(mid + 1, 0)] - a.q[(mid - 1, 0)]) / (a.times[mid + 1] - a.times[mid - 1]);
        assert!(
            (fd - a.qd[(mid, 0)]).abs() < 0.02 * a.qd[(mid, 0)].abs().max(0.1),
            "{fd}"
        );
    }

    #[test]
    fn a_resting_path_gets_the_minimum_duration_and_unlimited_velocity_is_allowed() {
        let l = TimingLimits::new(vec!["a".into()], vec![f64::INFINITY], vec![1.0]).unwrap();
        let tr = time_parametrize(&DMatrix::from_element(5, 1, 0.3), &l, None).unwrap();
        assert!((tr.duration_s - MIN_DURATION_S).abs() < 1e-15 && tr.qd.amax() == 0.0);
        let moving = DMatrix::from_fn(5, 1, |i, _| i as f64);
        assert!(time_parametrize(&moving, &l, None).unwrap().min_duration_s > 0.0);
    }

    #[test]
    fn bad_limits_durations_and_paths_are_named() {
        let names = vec!["a".to_string()];
        for (v, a, needle) in [
            (0.0, 1.0, "velocity limit of joint a"),
            (1.0, f64::INFINITY, "acceleration limit of joint a"),
            (1.0, -1.0, "acceleration limit"),
        ] {
            let e = TimingLimits::new(names.clone(), vec![v], vec![a]).unwrap_err();
            assert!(e.to_string().contains(needle), "{e}");
        }
        let l = limits(2, 1.0, 1.0);
        for d in [0.0, -1.0, f64::NAN] {
            assert!(time_parametrize(&path(5), &l, Some(d)).is_err());
        }
        assert!(time_parametrize(&path(5).columns(0, 1).into_owned(), &l, None).is_err());
        assert!(time_parametrize(&DMatrix::zeros(1, 2), &l, None).is_err());
        let mut q = path(5);
        q[(2, 1)] = f64::NAN;
        let e = time_parametrize(&q, &l, None).unwrap_err().to_string();
        assert!(e.contains("step 2"), "{e}");
    }

    #[test]
    #[allow(clippy::approx_constant)] // 3.14: the URDF's figure, not π
    fn the_xarm_urdf_limits_are_used() {
        let chain = crate::robot::builtin("xarm7").unwrap();
        let l = TimingLimits::from_chain(&chain, DEFAULT_MAX_ACCELERATION).unwrap();
        assert_eq!(l.n_dofs(), 7);
        assert!(l.max_velocity.iter().all(|&v| (v - 3.14).abs() < 1e-12));
        assert_eq!(l.joint_names[0], "joint1");
    }
}
