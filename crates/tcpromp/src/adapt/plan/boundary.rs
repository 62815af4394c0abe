//! Segment boundary configurations: warm-started IK along the tool line, a seeded search for a
//! collision-free solution, and a null-space ascent of the obstacle clearance. The search
//! ([`boundary_configuration`]) also makes the shared start and end configurations of the
//! Table 4 problem builder (`tcpromp-experiments`' `problems`), so both stages pick boundary
//! postures by one rule.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | c(q) | [`min_obstacle_clearance`] | smallest signed clearance, any moving link to any obstacle (m) |
//! | c_wanted | [`BOUNDARY_CLEARANCE_M`] | clearance a boundary configuration should have (m) |
//! | policy | [`BoundaryPolicy`] | how a configuration is chosen among the clear IK solutions |

use super::AdaptScene;
use crate::Result;
use crate::check::{CheckScene, CheckSettings, check_trajectory};
use crate::geometry::{ArmClearance, Capsule, Obstacle, distance_capsule_obstacle};
use crate::robot::{Chain, IkOptions, IkSolver, IkTarget, Kinematics};
use crate::trajectory::JointTrajectory;
use nalgebra::{DMatrix, UnitQuaternion, Vector3};

pub(super) fn wxyz(q: &UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

pub(super) fn xyz(p: &Vector3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn describe(o: &Obstacle) -> String {
    match o {
        Obstacle::Cylinder(c) => format!(
            "cylinder at ({:.3}, {:.3}), radius {:.3} m, z {}–{} m",
            c.x, c.y, c.radius, c.z_min, c.z_max
        ),
        Obstacle::Sphere(s) => format!(
            "sphere at ({:.3}, {:.3}, {:.3}), radius {:.3} m",
            s.center.x, s.center.y, s.center.z, s.radius
        ),
        Obstacle::Box(b) => format!(
            "box at ({:.3}, {:.3}, {:.3})",
            b.center.x, b.center.y, b.center.z
        ),
    }
}

/// Reasons a task point cannot be used: inside an obstacle. `None` when clear.
pub(super) fn point_inside(scene: &AdaptScene, what: &str, p: &Vector3<f64>) -> Option<String> {
    let probe = Capsule {
        a: *p,
        b: *p,
        radius: 0.0,
    };
    scene.obstacles.iter().enumerate().find_map(|(i, o)| {
        let d = distance_capsule_obstacle(&probe, o).distance;
        (d < 0.0).then(|| {
            format!(
                "the {what} ({:.3}, {:.3}, {:.3}) is {:.1} mm inside obstacle {i} ({})",
                p.x,
                p.y,
                p.z,
                -d * 1e3,
                describe(o)
            )
        })
    })
}

/// Seeded random initial guesses, uniform within the limits, tried for a boundary configuration
/// when the warm-started solution collides or does not converge.
const BOUNDARY_IK_CANDIDATES: usize = 64;
/// Further seeded guesses near the warm start (Gaussian, σ = [`BOUNDARY_NEAR_SIGMA_RAD`]).
const BOUNDARY_NEAR_CANDIDATES: usize = 32;
/// σ of the near candidates of a boundary configuration (rad).
const BOUNDARY_NEAR_SIGMA_RAD: f64 = 0.3;
/// Steps of the straight tool line along which a boundary configuration is tracked from the
/// previous one.
const BOUNDARY_TRACK_STEPS: usize = 24;

/// The warm start of a boundary configuration: the previous boundary configuration carried along
/// the straight tool line from the previous boundary pose to this one (positions interpolated,
/// orientations slerped) by warm-started IK, so that the configuration is the one a smooth motion
/// reaches and adjacent boundaries lie on one IK branch. A direct solve from the previous
/// configuration can land on another branch (several radians away in the null space), and every
/// trajectory between the two boundaries then has to swing the arm through that difference. When
/// the tracking fails at some step, the previous configuration itself.
pub(super) fn tracked_warm_start(
    scene: &AdaptScene,
    from: (&Vector3<f64>, &UnitQuaternion<f64>),
    to: (&Vector3<f64>, &UnitQuaternion<f64>),
    q_from: &[f64],
) -> Result<Vec<f64>> {
    let mut solver = IkSolver::new(&scene.chain, IkOptions::default())?;
    let targets = (1..=BOUNDARY_TRACK_STEPS)
        .map(|i| {
            let s = i as f64 / BOUNDARY_TRACK_STEPS as f64;
            let p = from.0 + (to.0 - from.0) * s;
            IkTarget::pose_wxyz(xyz(&p), wxyz(&from.1.slerp(to.1, s)))
        })
        .collect::<Result<Vec<_>>>()?;
    let r = solver.solve_trajectory(&targets, q_from)?;
    Ok(match r.steps.last() {
        Some(last) if r.all_converged() => last.q.clone(),
        _ => q_from.to_vec(),
    })
}

/// Colliding IK solutions of a boundary pose from which the clearance ascent starts.
const BOUNDARY_ASCENT_STARTS: usize = 8;
/// Clear but thin solutions (nearest the warm start first) from which the ascent also starts.
const BOUNDARY_THIN_STARTS: usize = 4;
/// Iterations of one clearance ascent.
const BOUNDARY_ASCENT_ITERATIONS: usize = 80;
/// First joint step of one ascent iteration (rad, along the normalised clearance gradient); it
/// is halved after a step that does not raise the clearance.
const BOUNDARY_ASCENT_STEP_RAD: f64 = 0.05;
/// The ascent stops when its step falls below this (rad).
const BOUNDARY_ASCENT_MIN_STEP_RAD: f64 = 0.002;
/// Obstacle clearance a boundary configuration should have (m): the steps of the segments that
/// meet at a boundary pass within a few centimetres of its configuration, so a configuration
/// that clears an obstacle by a millimetre leaves every trajectory into it colliding just before
/// the boundary. When the offline stage remakes the boundaries with the clearance preference
/// (see [`plan`](super::plan())), a clear solution below this is widened by the null-space
/// ascent, and the widest is kept when none reaches it.
pub const BOUNDARY_CLEARANCE_M: f64 = 0.02;

/// Smallest signed clearance over every (moving link, obstacle) pair of `model` at the joint
/// configuration `q` (m; negative inside an obstacle, +∞ without obstacles).
pub fn min_obstacle_clearance(chain: &Chain, model: &ArmClearance, q: &[f64]) -> f64 {
    let mut kin = Kinematics::new(chain);
    chain.fk_into(q, &mut kin);
    let n_obs = model.obstacles().len();
    (0..model.links().len() * n_obs)
        .map(|i| model.closest(&kin, i / n_obs, i % n_obs).distance)
        .fold(f64::INFINITY, f64::min)
}

/// Where a clearance ascent ended.
struct Ascent {
    q: Vec<f64>,
    clearance_m: f64,
}

/// The smallest whole-arm obstacle clearance of a configuration, and its ascent in the null
/// space of the tool pose.
struct ObstacleClearance<'a> {
    chain: &'a Chain,
    model: ArmClearance,
}

impl<'a> ObstacleClearance<'a> {
    fn new(scene: &CheckScene<'a>) -> Result<Self> {
        Ok(ObstacleClearance {
            chain: scene.chain,
            model: ArmClearance::new(scene.geometry.clone(), scene.obstacles.to_vec())?,
        })
    }

    /// Smallest clearance over every (moving link, obstacle) pair (m).
    fn min(&self, q: &[f64]) -> f64 {
        min_obstacle_clearance(self.chain, &self.model, q)
    }

    /// Gradient ascent of [`ObstacleClearance::min`] (central differences), each step followed
    /// by IK back onto `target` from the stepped configuration: the damped least-squares
    /// correction undoes the step's part in the task space, so what remains moves in the null
    /// space. A step is kept only when it raises the clearance, else it is halved. Stops at
    /// [`BOUNDARY_CLEARANCE_M`], below [`BOUNDARY_ASCENT_MIN_STEP_RAD`], or after
    /// [`BOUNDARY_ASCENT_ITERATIONS`]; returns the final configuration and its clearance.
    fn ascend(&self, solver: &mut IkSolver<'_>, target: &IkTarget, q0: &[f64]) -> Result<Ascent> {
        let limits = self.chain.limits();
        let mut q = q0.to_vec();
        let mut c = self.min(&q);
        let h = 1e-4;
        let mut step = BOUNDARY_ASCENT_STEP_RAD;
        let mut g = vec![0.0; q.len()];
        let mut fresh = false;
        for _ in 0..BOUNDARY_ASCENT_ITERATIONS {
            if c >= BOUNDARY_CLEARANCE_M || step < BOUNDARY_ASCENT_MIN_STEP_RAD {
                break;
            }
            if !fresh {
                let mut probe = q.clone();
                for k in 0..q.len() {
                    probe[k] = q[k] + h;
                    let up = self.min(&probe);
                    probe[k] = q[k] - h;
                    let down = self.min(&probe);
                    probe[k] = q[k];
                    g[k] = (up - down) / (2.0 * h);
                }
                fresh = true;
            }
            let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(norm.is_finite() && norm > 1e-12) {
                break;
            }
            let stepped: Vec<f64> = q
                .iter()
                .zip(&g)
                .zip(limits)
                .map(|((v, gk), &(lo, hi))| (v + step * gk / norm).clamp(lo, hi))
                .collect();
            let r = solver.solve(target, &stepped)?;
            let better = r.converged().then(|| self.min(&r.q)).filter(|&cn| cn > c);
            match better {
                Some(cn) => {
                    q = r.q;
                    c = cn;
                    fresh = false;
                }
                None => step *= 0.5,
            }
        }
        Ok(Ascent { q, clearance_m: c })
    }
}

/// How a boundary configuration is chosen among the clear IK solutions of its pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoundaryPolicy {
    /// Any clearance > 0 is enough: the warm-started solution when clear, else the clear one
    /// nearest to the warm start (the arm stays on one IK branch along the task).
    Near,
    /// At least [`BOUNDARY_CLEARANCE_M`] when some solution (or ascent) reaches it, nearest to
    /// the warm start among those; else the widest.
    Wide,
    /// The warm start's own branch first: the null-space clearance ascent from the
    /// warm-started solution, kept when it reaches [`BOUNDARY_CLEARANCE_M`] and passes the
    /// check (the posture moves only as far as the clearance needs, so trajectories warm-started
    /// from the old posture stay on its branch); otherwise as [`BoundaryPolicy::Wide`], the
    /// ascent's end among the candidates. The Table 4 problem builder's policy.
    Widen,
}

/// IK of a boundary pose: the warm-started solution when it is clear of every obstacle
/// (whole-arm check) by at least the policy's clearance (0 for [`BoundaryPolicy::Near`],
/// [`BOUNDARY_CLEARANCE_M`] for [`BoundaryPolicy::Wide`]); otherwise, of the warm-started
/// solution, `BOUNDARY_IK_CANDIDATES` (64) uniform and `BOUNDARY_NEAR_CANDIDATES` (32) near seeded
/// starts and the ends of null-space clearance ascents (`ObstacleClearance::ascend`) from the
/// warm-started solution, the thin clear ones nearest to the warm start and the least-colliding
/// ones: the clear solution nearest to the warm start among those with at least the policy's
/// clearance, else the one with the largest clearance. The ascents run only when no solution
/// found has the policy's clearance. `Err(reason)` when no
/// clear solution is found. `scene` gives the robot, obstacles and walls (its start and end are
/// not used: the pose is `p`, `o`).
///
/// # Errors
/// Those of IK and of the check (bad poses or initial values).
pub fn boundary_configuration(
    scene: &CheckScene<'_>,
    what: &str,
    p: &Vector3<f64>,
    o: &UnitQuaternion<f64>,
    initial: &[f64],
    policy: BoundaryPolicy,
) -> Result<std::result::Result<Vec<f64>, String>> {
    use rand::{Rng, SeedableRng};
    let wanted = match policy {
        BoundaryPolicy::Near => 0.0,
        BoundaryPolicy::Wide | BoundaryPolicy::Widen => BOUNDARY_CLEARANCE_M,
    };
    let opts = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(scene.chain, opts)?;
    let target = IkTarget::pose_wxyz(xyz(p), wxyz(o))?;
    let check = |q: &[f64]| -> Result<crate::check::CheckReport> {
        let qm = DMatrix::from_fn(2, q.len(), |_, k| q[k]);
        check_trajectory(
            &CheckScene {
                start: *p,
                end: *p,
                ..*scene
            },
            &JointTrajectory::new(vec![0.0, 1.0], qm)?,
            &CheckSettings::default(),
        )
    };
    let distance = |q: &[f64]| -> f64 { q.iter().zip(initial).map(|(a, b)| (a - b).powi(2)).sum() };
    let clearance = ObstacleClearance::new(scene)?;
    // Clear solutions as (clearance, squared distance to the warm start, q); colliding ones as
    // (clearance, q).
    let mut clear: Vec<(f64, f64, Vec<f64>)> = Vec::new();
    let mut colliding: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut first_violation = None;
    let first = solver.solve(&target, initial)?;
    let mut any_converged = first.converged();
    let mut best_ascent = f64::NEG_INFINITY;
    let mut n_ascents = 0;
    if first.converged() {
        let c = check(&first.q)?;
        let m = clearance.min(&first.q);
        if c.clear {
            if m >= wanted {
                return Ok(Ok(first.q));
            }
            clear.push((m, distance(&first.q), first.q.clone()));
        } else {
            first_violation = c.violations.first().cloned();
            colliding.push((m, first.q.clone()));
        }
        if policy == BoundaryPolicy::Widen {
            let a = clearance.ascend(&mut solver, &target, &first.q)?;
            n_ascents += 1;
            best_ascent = a.clearance_m;
            if a.clearance_m > 0.0 && check(&a.q)?.clear {
                if a.clearance_m >= wanted {
                    return Ok(Ok(a.q));
                }
                clear.push((a.clearance_m, distance(&a.q), a.q));
            }
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x000a_da97);
    let limits = scene.chain.limits().to_vec();
    let mut near_rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x000a_da98);
    for c in 0..BOUNDARY_IK_CANDIDATES + BOUNDARY_NEAR_CANDIDATES {
        let guess: Vec<f64> = if c >= BOUNDARY_IK_CANDIDATES {
            limits
                .iter()
                .zip(initial)
                .map(|(&(lo, hi), &q0)| {
                    let z: f64 = near_rng.sample(rand_distr::StandardNormal);
                    (q0 + BOUNDARY_NEAR_SIGMA_RAD * z).clamp(lo, hi)
                })
                .collect()
        } else {
            crate::robot::random_start(&limits, &mut rng)
        };
        let r = solver.solve(&target, &guess)?;
        if !r.converged() {
            continue;
        }
        any_converged = true;
        let c = check(&r.q)?;
        let m = clearance.min(&r.q);
        if c.clear {
            clear.push((m, distance(&r.q), r.q));
        } else {
            first_violation
                .get_or_insert_with(|| c.violations.first().cloned().unwrap_or_default());
            colliding.push((m, r.q));
        }
    }
    if !clear.iter().any(|c| c.0 >= wanted) {
        // No solution found has the clearance: climb the obstacle clearance in the null space
        // (the ascent keeps the tool pose by re-solving the IK) from the warm-started solution
        // (its branch), the thin clear solutions nearest to the warm start and the
        // least-colliding ones.
        let mut starts: Vec<Vec<f64>> = Vec::new();
        if first.converged() && policy != BoundaryPolicy::Widen {
            starts.push(first.q.clone());
        }
        let mut thin: Vec<&(f64, f64, Vec<f64>)> = clear.iter().collect();
        thin.sort_by(|a, b| a.1.total_cmp(&b.1));
        starts.extend(thin.iter().take(BOUNDARY_THIN_STARTS).map(|c| c.2.clone()));
        colliding.sort_by(|a, b| b.0.total_cmp(&a.0));
        starts.extend(
            colliding
                .iter()
                .take(BOUNDARY_ASCENT_STARTS)
                .map(|c| c.1.clone()),
        );
        n_ascents += starts.len();
        for q0 in &starts {
            let a = clearance.ascend(&mut solver, &target, q0)?;
            best_ascent = best_ascent.max(a.clearance_m);
            if a.clearance_m > 0.0 && check(&a.q)?.clear {
                clear.push((a.clearance_m, distance(&a.q), a.q));
            }
        }
    }
    let wide = clear
        .iter()
        .filter(|c| c.0 >= wanted)
        .min_by(|a, b| a.1.total_cmp(&b.1));
    let chosen = wide.or_else(|| clear.iter().max_by(|a, b| a.0.total_cmp(&b.0)));
    if let Some((_, _, q)) = chosen {
        return Ok(Ok(q.clone()));
    }
    let at = format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z);
    Ok(Err(if any_converged {
        format!(
            "the robot collides at the {what} pose {at} in every IK solution found ({} tried; \
             null-space ascents of the obstacle clearance from the {n_ascents} least-colliding \
             ones reached at best {:.1} mm): {}",
            BOUNDARY_IK_CANDIDATES + BOUNDARY_NEAR_CANDIDATES + 1,
            best_ascent * 1e3,
            first_violation.unwrap_or_default()
        )
    } else {
        format!(
            "the {what} pose {at} is out of reach of the robot (best IK residual {:.1} mm, {:.3} rad)",
            first.position_error_m * 1e3,
            first.rotation_error_rad
        )
    }))
}
