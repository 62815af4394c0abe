//! The seam between motion planners and the experiments: a [`PlanningProblem`] (robot, scene,
//! start and goal configurations), the [`MotionPlanner`] trait (RRT-Connect, STOMP, and our
//! Algorithm 2 through an adapter), and [`plan_and_check`], which lets the ground-truth check
//! (`tcpromp::check`, method.md §7) alone decide success.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_s, q_g | `q_start`, `q_goal` | start and goal joint configurations (rad) |
//! | p_s, p_g | `start_position`, `goal_position` | their tool positions (m), which the check requires |
//! | ΔP, L, η | [`PathMetrics`] | pose change, tool path length, energy efficiency (method.md §8) |
//!
//! A planner's own status says what *it* believes ([`PlanStatus`]); whether a trajectory is a
//! success is [`JudgedPlan::success`]: a trajectory exists and the ground-truth check finds it
//! clear. The planners use [`tcpromp::check::validity::ValidityChecker`], which has the check's
//! model, but a planner's belief is never reported as success.

use crate::{Error, Result};
use nalgebra::{DVector, Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use std::time::Instant;
use tcpromp::check::validity::ValidityChecker;
use tcpromp::check::{CheckReport, CheckScene, CheckSettings, check_trajectory};
use tcpromp::geometry::{Obstacle, RobotGeometry, Wall};
use tcpromp::robot::{Chain, IkOptions, IkSolver, IkTarget};
use tcpromp::scene::Scene;
use tcpromp::trajectory::JointTrajectory;

/// A motion planning problem: the robot, what it must avoid, and the start and goal
/// configurations (for a scene, the IK solutions of its start and end tool poses).
#[derive(Debug, Clone)]
pub struct PlanningProblem {
    /// Problem name (the scene's).
    pub name: String,
    /// The robot chain.
    pub chain: Chain,
    /// Its capsules and self-collision pairs.
    pub geometry: RobotGeometry,
    /// Obstacles (world frame).
    pub obstacles: Vec<Obstacle>,
    /// Walls (world frame).
    pub walls: Vec<Wall>,
    /// Settings of the ground-truth check (margin, wall points, sub-steps, endpoint tolerance).
    pub settings: CheckSettings,
    /// Start configuration (rad).
    pub q_start: Vec<f64>,
    /// Goal configuration (rad).
    pub q_goal: Vec<f64>,
    /// Tool position at `q_start` (m): the check's required start.
    pub start_position: Vector3<f64>,
    /// Tool position at `q_goal` (m): the check's required end.
    pub goal_position: Vector3<f64>,
}

/// How the start and goal configurations of a scene are found by IK.
#[derive(Debug, Clone, PartialEq)]
pub struct EndpointIk {
    /// IK settings (tolerances, iterations); `restarts` is not used, the attempts below are.
    pub ik: IkOptions,
    /// Initial guesses tried per endpoint (the first is the home configuration for the start
    /// and the start solution for the goal, the rest uniform within the limits).
    pub attempts: usize,
    /// Seed of the random initial guesses.
    pub seed: u64,
}

impl Default for EndpointIk {
    fn default() -> Self {
        EndpointIk {
            ik: IkOptions::default(),
            attempts: 30,
            seed: 0,
        }
    }
}

impl PlanningProblem {
    /// A problem with given start and goal configurations.
    ///
    /// # Errors
    /// [`Error::Core`] with a dimension or finiteness error for a bad configuration, or an
    /// invalid obstacle, wall, geometry or check setting (see [`ValidityChecker::new`]).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        name: &str,
        chain: Chain,
        geometry: RobotGeometry,
        obstacles: Vec<Obstacle>,
        walls: Vec<Wall>,
        settings: CheckSettings,
        q_start: Vec<f64>,
        q_goal: Vec<f64>,
    ) -> Result<Self> {
        let start_position = chain.fk(&q_start)?.tool().translation.vector;
        let goal_position = chain.fk(&q_goal)?.tool().translation.vector;
        let problem = PlanningProblem {
            name: name.to_string(),
            chain,
            geometry,
            obstacles,
            walls,
            settings,
            q_start,
            q_goal,
            start_position,
            goal_position,
        };
        problem.validity_checker()?;
        Ok(problem)
    }

    /// The problem of a scene: its robot with the built-in xArm7 capsules, its obstacles and
    /// walls, and the IK solutions of its start and end tool poses. Per endpoint, the first
    /// converged IK solution that is also valid is taken; when every converged solution is in
    /// collision the first one is kept (the planners then report the invalid endpoint).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] when the scene has no start or end pose, [`Error::Core`] for the
    /// robot model, and [`tcpromp::Error::NoSolution`] when IK reaches a pose from no attempt.
    pub fn from_scene(scene: &Scene, settings: CheckSettings, ik: &EndpointIk) -> Result<Self> {
        let chain = scene.chain()?;
        let geometry = RobotGeometry::xarm7(&chain)?;
        let pose = |p: &Option<tcpromp::scene::TaskPose>, what: &str| {
            p.map(|p| Isometry3::from_parts(p.position.into(), p.orientation))
                .ok_or_else(|| Error::InvalidInput {
                    what: format!("scene {}", scene.name),
                    reason: format!("has no [{what}] pose; planning needs [start] and [end]"),
                })
        };
        let (start, end) = (pose(&scene.start, "start")?, pose(&scene.end, "end")?);
        let check_scene = CheckScene {
            chain: &chain,
            geometry: &geometry,
            obstacles: &scene.obstacles,
            walls: &scene.walls,
            start: start.translation.vector,
            end: end.translation.vector,
        };
        let mut checker = ValidityChecker::new(&check_scene, &settings)?;
        let mut rng = ChaCha8Rng::seed_from_u64(ik.seed);
        let mut solver = IkSolver::new(
            &chain,
            IkOptions {
                restarts: 0,
                ..ik.ik.clone()
            },
        )?;
        let mut solve = |target: &Isometry3<f64>, first: &[f64], what: &str| -> Result<Vec<f64>> {
            let mut fallback = None;
            let mut best_error = f64::INFINITY;
            for attempt in 0..ik.attempts.max(1) {
                let initial: Vec<f64> = if attempt == 0 {
                    first.to_vec()
                } else {
                    chain
                        .limits()
                        .iter()
                        .map(|&(lo, hi)| rng.random_range(lo..=hi))
                        .collect()
                };
                let r = solver.solve(&IkTarget::Pose(*target), &initial)?;
                best_error = best_error.min(r.position_error_m);
                if !r.converged() {
                    continue;
                }
                if checker.is_valid(&r.q) {
                    return Ok(r.q);
                }
                fallback.get_or_insert(r.q);
            }
            fallback.ok_or_else(|| {
                Error::Core(tcpromp::Error::NoSolution(format!(
                    "scene {}: the {what} tool pose is out of reach (IK from {} initial guesses, \
                     best position error {best_error:.4} m)",
                    scene.name,
                    ik.attempts.max(1)
                )))
            })
        };
        let q_start = solve(&start, chain.home(), "start")?;
        let q_goal = solve(&end, &q_start, "end")?;
        PlanningProblem::new(
            &scene.name,
            chain.clone(),
            geometry.clone(),
            scene.obstacles.clone(),
            scene.walls.clone(),
            settings,
            q_start,
            q_goal,
        )
    }

    /// The ground-truth check's view of this problem.
    pub fn check_scene(&self) -> CheckScene<'_> {
        CheckScene {
            chain: &self.chain,
            geometry: &self.geometry,
            obstacles: &self.obstacles,
            walls: &self.walls,
            start: self.start_position,
            end: self.goal_position,
        }
    }

    /// A fresh validity checker for this problem (one per thread).
    ///
    /// # Errors
    /// As [`ValidityChecker::new`].
    pub fn validity_checker(&self) -> Result<ValidityChecker> {
        Ok(ValidityChecker::new(&self.check_scene(), &self.settings)?)
    }

    /// The checks every planner makes before it starts: start and goal fit the chain (count,
    /// finite, within the limits), then the validity checker of the problem.
    ///
    /// # Errors
    /// [`Error::Core`] for a configuration that does not fit the chain, and those of
    /// [`PlanningProblem::validity_checker`].
    pub fn checked_validity_checker(&self) -> Result<ValidityChecker> {
        self.chain.validate_q(&self.q_start)?;
        self.chain.validate_q(&self.q_goal)?;
        self.validity_checker()
    }

    /// The first of start and goal that `checker` finds invalid: the status a planner reports
    /// for it and the violation (`start: …` or `goal: …`). `None` when both are valid.
    pub fn invalid_end(&self, checker: &mut ValidityChecker) -> Option<(PlanStatus, String)> {
        if let Some(v) = checker.first_violation(&self.q_start) {
            return Some((PlanStatus::StartInvalid, format!("start: {v}")));
        }
        let v = checker.first_violation(&self.q_goal)?;
        Some((PlanStatus::GoalInvalid, format!("goal: {v}")))
    }
}

/// What a planner believes about its result. Success is decided by the check, not by this.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum PlanStatus {
    /// The planner found a trajectory it believes valid.
    Solved,
    /// The time budget ran out.
    Timeout,
    /// The iteration budget ran out, or the planner stopped without a trajectory it believes
    /// valid.
    Failed,
    /// The start configuration is invalid (in collision, beyond a limit or a wall).
    StartInvalid,
    /// The goal configuration is invalid.
    GoalInvalid,
}

/// A planner's result.
#[derive(Debug, Clone, Serialize)]
pub struct PlanReport {
    /// The planner's name.
    pub planner: String,
    /// Its status.
    pub status: PlanStatus,
    /// The joint trajectory (rows are time), when the planner has one to offer (STOMP returns
    /// its last trajectory also when it believes it collides).
    #[serde(skip)]
    pub trajectory: Option<JointTrajectory>,
    /// Wall-clock planning time (s), everything from the start of `plan` to its return.
    pub planning_time_s: f64,
    /// Iterations of the planner's main loop.
    pub iterations: usize,
    /// Configurations tested by the validity checker.
    pub validity_checks: u64,
    /// Details: the invalid endpoint's violation, the budget that ran out, tree sizes.
    pub message: String,
}

/// A planner's clock, started at the top of `plan`: every report it makes carries the planner's
/// name and the time since then, so no return path can forget either.
pub(crate) struct PlanClock {
    planner: &'static str,
    started: Instant,
}

impl PlanClock {
    /// Starts the clock of `planner`.
    pub(crate) fn start(planner: &'static str) -> Self {
        PlanClock {
            planner,
            started: Instant::now(),
        }
    }

    /// Seconds since the start.
    pub(crate) fn elapsed_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// The report of a `plan` that returns now.
    pub(crate) fn report(
        &self,
        status: PlanStatus,
        trajectory: Option<JointTrajectory>,
        iterations: usize,
        validity_checks: u64,
        message: String,
    ) -> PlanReport {
        PlanReport {
            planner: self.planner.into(),
            status,
            trajectory,
            planning_time_s: self.elapsed_s(),
            iterations,
            validity_checks,
            message,
        }
    }
}

/// A motion planner: RRT-Connect, STOMP, or our method through an adapter.
pub trait MotionPlanner: Sync {
    /// Short name used in result files ("rrt_connect", "stomp", "ours").
    fn name(&self) -> &str;

    /// Plans from `problem.q_start` to `problem.q_goal`; the same `seed` gives the same result.
    ///
    /// # Errors
    /// Bad input only (see each implementation); failing to find a path is a status.
    fn plan(&self, problem: &PlanningProblem, seed: u64) -> Result<PlanReport>;
}

/// Pose change, tool path length and energy efficiency of a joint trajectory (method.md §8),
/// one function for every method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PathMetrics {
    /// ΔP = Σ_i Σ_k |q_{i+1,k} − q_{i,k}| (rad).
    pub pose_change_rad: f64,
    /// L = Σ |p_{i+1} − p_i| of the tool (m).
    pub path_length_m: f64,
    /// |p_end − p_1| (m).
    pub straight_line_m: f64,
    /// η = (L_min/L)(ΔP_min/ΔP).
    pub energy_efficiency: f64,
}

impl PathMetrics {
    /// The measures of `trajectory` on `chain`, from the tool positions at its steps.
    ///
    /// # Errors
    /// [`Error::Core`] for a trajectory that does not fit the chain or does not move.
    pub fn of(chain: &Chain, trajectory: &JointTrajectory) -> Result<Self> {
        let mut q = Vec::with_capacity(trajectory.n_steps());
        let mut p = Vec::with_capacity(trajectory.n_steps());
        for i in 0..trajectory.n_steps() {
            let qi = trajectory.step(i);
            p.push(chain.fk(&qi)?.tool().translation.vector);
            q.push(DVector::from_vec(qi));
        }
        Ok(PathMetrics {
            pose_change_rad: tcpromp::metrics::pose_change(&q),
            path_length_m: tcpromp::metrics::path_length(&p),
            straight_line_m: (p[p.len() - 1] - p[0]).norm(),
            energy_efficiency: tcpromp::metrics::energy_efficiency(&p, &q)?,
        })
    }
}

/// A plan judged by the ground-truth check.
#[derive(Debug, Clone, Serialize)]
pub struct JudgedPlan {
    /// The planner's report.
    pub report: PlanReport,
    /// The ground-truth check of its trajectory (none without a trajectory).
    pub check: Option<CheckReport>,
    /// True only when there is a trajectory and the check finds it clear.
    pub success: bool,
    /// The measures of the trajectory, when there is one.
    pub metrics: Option<PathMetrics>,
}

/// Runs `planner` on `problem` and judges its trajectory with the ground-truth check.
///
/// # Errors
/// The planner's errors, and those of the check for a malformed trajectory.
pub fn plan_and_check(
    planner: &dyn MotionPlanner,
    problem: &PlanningProblem,
    seed: u64,
) -> Result<JudgedPlan> {
    let report = planner.plan(problem, seed)?;
    let (check, metrics) = match &report.trajectory {
        Some(t) => (
            Some(check_trajectory(
                &problem.check_scene(),
                t,
                &problem.settings,
            )?),
            PathMetrics::of(&problem.chain, t).ok(),
        ),
        None => (None, None),
    };
    let success = check.as_ref().is_some_and(|c| c.clear);
    Ok(JudgedPlan {
        report,
        check,
        success,
        metrics,
    })
}

/// Duration given to a path that does not move (s): a trajectory needs two distinct times.
pub const STANDING_STILL_S: f64 = 1e-3;

/// Rest-to-rest time parametrisation of a piecewise-linear joint path: each segment follows a
/// trapezoidal (or triangular) speed profile within the joints' velocity and acceleration
/// limits, and is sampled at equal joint-space intervals of at most `max_step_rad` in every
/// joint. Consecutive duplicate waypoints are dropped; a path that does not move becomes two
/// equal steps [`STANDING_STILL_S`] apart.
///
/// # Errors
/// [`Error::InvalidInput`] for no waypoints, waypoints of different lengths, limits that are not
/// positive, or a step that is not positive.
pub fn time_parametrize(
    waypoints: &[Vec<f64>],
    max_velocity: &[f64],
    max_acceleration: &[f64],
    max_step_rad: f64,
) -> Result<JointTrajectory> {
    let positive = |v: &[f64]| v.iter().all(|&x| x > 0.0 && !x.is_nan());
    if !(max_step_rad > 0.0 && positive(max_velocity) && positive(max_acceleration)) {
        return Err(Error::InvalidInput {
            what: "time parametrisation".into(),
            reason: "step, velocity and acceleration limits must be positive".into(),
        });
    }
    let n_dofs = max_velocity.len();
    if waypoints.iter().any(|w| w.len() != n_dofs) {
        return Err(Error::InvalidInput {
            what: "joint path".into(),
            reason: format!("every waypoint needs {n_dofs} joint values (one per velocity limit)"),
        });
    }
    let mut rows: Vec<f64> = waypoints.first().cloned().unwrap_or_default();
    let mut times = vec![0.0];
    let mut t0 = 0.0;
    for w in waypoints.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let delta: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
        let span = delta.iter().fold(0.0f64, |m, d| m.max(d.abs()));
        if span == 0.0 {
            continue;
        }
        // Path parameter s ∈ [0, 1]: q = a + s Δ, ṡ ≤ v_k / |Δ_k|, s̈ ≤ a_k / |Δ_k|.
        let (mut sd, mut sdd) = (f64::INFINITY, f64::INFINITY);
        for k in 0..n_dofs {
            if delta[k] != 0.0 {
                sd = sd.min(max_velocity[k] / delta[k].abs());
                sdd = sdd.min(max_acceleration[k] / delta[k].abs());
            }
        }
        let (t_acc, s_acc, duration) = if sd * sd / sdd >= 1.0 {
            let t = (1.0 / sdd).sqrt();
            (t, 0.5, 2.0 * t)
        } else {
            let t = sd / sdd;
            let s = 0.5 * sd * t;
            (t, s, 2.0 * t + (1.0 - 2.0 * s) / sd)
        };
        let v_top = sdd * t_acc;
        let time_of = |s: f64| -> f64 {
            if s <= s_acc {
                (2.0 * s / sdd).sqrt()
            } else if s >= 1.0 - s_acc {
                duration - (2.0 * (1.0 - s) / sdd).max(0.0).sqrt()
            } else {
                t_acc + (s - s_acc) / v_top
            }
        };
        let n = ((span / max_step_rad).ceil() as usize).max(1);
        for j in 1..=n {
            let s = j as f64 / n as f64;
            if j == n {
                rows.extend_from_slice(b);
                times.push(t0 + duration);
            } else {
                rows.extend(a.iter().zip(&delta).map(|(x, d)| x + s * d));
                times.push(t0 + time_of(s));
            }
        }
        t0 += duration;
    }
    if waypoints.is_empty() {
        return Err(Error::InvalidInput {
            what: "joint path".into(),
            reason: "has no waypoints".into(),
        });
    }
    if times.len() < 2 {
        // A path that does not move (start = goal): two equal steps, STANDING_STILL_S apart.
        rows.extend_from_slice(&waypoints[0]);
        times.push(STANDING_STILL_S);
    }
    let q = nalgebra::DMatrix::from_row_slice(times.len(), n_dofs, &rows);
    Ok(JointTrajectory::new(times, q)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_parametrisation_respects_the_limits_and_the_step() {
        let path = vec![
            vec![0.0, 0.0],
            vec![1.0, -0.5],
            vec![1.0, -0.5],
            vec![0.2, 0.3],
        ];
        let (v, a) = ([1.0, 2.0], [4.0, 4.0]);
        let t = time_parametrize(&path, &v, &a, 0.05).unwrap();
        assert_eq!(t.step(0), path[0]);
        assert_eq!(t.step(t.n_steps() - 1), path[3]);
        for i in 1..t.n_steps() {
            let dt = t.times[i] - t.times[i - 1];
            for (k, vk) in v.iter().enumerate() {
                let dq = (t.q[(i, k)] - t.q[(i - 1, k)]).abs();
                assert!(dq <= 0.05 + 1e-12, "step {i} joint {k}: {dq}");
                // Mean velocity over a sample interval stays within the limit.
                assert!(
                    dq / dt <= vk * (1.0 + 1e-9),
                    "step {i} joint {k}: {}",
                    dq / dt
                );
            }
        }
        // Segment 1: joint 0 moves 1 rad at ≤ 1 rad/s with 4 rad/s²: 0.25 s ramps, 1.25 s.
        let corner = (0..t.n_steps())
            .find(|&i| t.step(i) == path[1])
            .expect("the corner is a step");
        assert!(
            (t.times[corner] - 1.25).abs() < 1e-12,
            "{}",
            t.times[corner]
        );
        let still = time_parametrize(&path[..1], &v, &a, 0.05).unwrap();
        assert_eq!(still.n_steps(), 2);
        assert_eq!(still.step(0), still.step(1));
        assert!(time_parametrize(&[], &v, &a, 0.05).is_err());
        assert!(time_parametrize(&[vec![0.0]], &v, &a, 0.05).is_err());
        assert!(time_parametrize(&path, &v, &[0.0, 1.0], 0.05).is_err());
    }
}
