//! Segment boundary configurations: warm-started IK along the tool line, a seeded search for a
//! collision-free solution, and a null-space ascent of the obstacle clearance.

use super::AdaptScene;
use crate::Result;
use crate::check::{CheckScene, CheckSettings, check_trajectory};
use crate::geometry::{ArmClearance, Capsule, Obstacle, distance_capsule_obstacle};
use crate::robot::{Chain, IkOptions, IkSolver, IkTarget};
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
/// Iterations of one clearance ascent.
const BOUNDARY_ASCENT_ITERATIONS: usize = 60;
/// Joint step of one ascent iteration (rad, along the normalised clearance gradient).
const BOUNDARY_ASCENT_STEP_RAD: f64 = 0.05;
/// Clearance the ascent aims for before the ground-truth check is asked (m).
const BOUNDARY_ASCENT_TARGET_M: f64 = 0.01;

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
    fn new(scene: &'a AdaptScene) -> Result<Self> {
        Ok(ObstacleClearance {
            chain: &scene.chain,
            model: ArmClearance::new(scene.geometry.clone(), scene.obstacles.clone())?,
        })
    }

    /// Smallest clearance over every (moving link, obstacle) pair (m).
    fn min(&self, q: &[f64]) -> f64 {
        let mut kin = crate::robot::Kinematics::new(self.chain);
        self.chain.fk_into(q, &mut kin);
        let n_obs = self.model.obstacles().len();
        (0..self.model.links().len() * n_obs)
            .map(|i| self.model.closest(&kin, i / n_obs, i % n_obs).distance)
            .fold(f64::INFINITY, f64::min)
    }

    /// Gradient ascent of [`ObstacleClearance::min`] (central differences), each step followed
    /// by IK back onto `target` from the stepped configuration: the damped least-squares
    /// correction undoes the step's part in the task space, so what remains moves in the null
    /// space. Stops at [`BOUNDARY_ASCENT_TARGET_M`], when the IK fails, or after
    /// [`BOUNDARY_ASCENT_ITERATIONS`]; returns the final configuration and its clearance.
    fn ascend(&self, solver: &mut IkSolver<'_>, target: &IkTarget, q0: &[f64]) -> Result<Ascent> {
        let limits = self.chain.limits();
        let mut q = q0.to_vec();
        let mut c = self.min(&q);
        let h = 1e-4;
        for _ in 0..BOUNDARY_ASCENT_ITERATIONS {
            if c >= BOUNDARY_ASCENT_TARGET_M {
                break;
            }
            let mut g = vec![0.0; q.len()];
            let mut probe = q.clone();
            for k in 0..q.len() {
                probe[k] = q[k] + h;
                let up = self.min(&probe);
                probe[k] = q[k] - h;
                let down = self.min(&probe);
                probe[k] = q[k];
                g[k] = (up - down) / (2.0 * h);
            }
            let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(norm.is_finite() && norm > 1e-12) {
                break;
            }
            let stepped: Vec<f64> = q
                .iter()
                .zip(&g)
                .zip(limits)
                .map(|((v, gk), &(lo, hi))| {
                    (v + BOUNDARY_ASCENT_STEP_RAD * gk / norm).clamp(lo, hi)
                })
                .collect();
            let r = solver.solve(target, &stepped)?;
            if !r.converged() {
                break;
            }
            q = r.q;
            c = self.min(&q);
        }
        Ok(Ascent { q, clearance_m: c })
    }
}

/// IK of a boundary pose: the warm-started solution when it is clear of every obstacle (whole-arm
/// check); otherwise, of [`BOUNDARY_IK_CANDIDATES`] seeded starts, the clear solution nearest to
/// the warm start; when none is clear, the clear end of a null-space clearance ascent from the
/// least-colliding ones ([`ObstacleClearance::ascend`]). `Err(reason)` when no clear solution
/// is found.
pub(super) fn boundary_configuration(
    scene: &AdaptScene,
    what: &str,
    p: &Vector3<f64>,
    o: &UnitQuaternion<f64>,
    initial: &[f64],
) -> Result<std::result::Result<Vec<f64>, String>> {
    use rand::{Rng, SeedableRng};
    let opts = IkOptions {
        max_iterations: 200,
        ..IkOptions::default()
    };
    let mut solver = IkSolver::new(&scene.chain, opts)?;
    let target = IkTarget::pose_wxyz(xyz(p), wxyz(o))?;
    let check = |q: &[f64]| -> Result<crate::check::CheckReport> {
        let qm = DMatrix::from_fn(2, q.len(), |_, k| q[k]);
        check_trajectory(
            &CheckScene {
                chain: &scene.chain,
                geometry: &scene.geometry,
                obstacles: &scene.obstacles,
                walls: &scene.walls,
                start: *p,
                end: *p,
            },
            &JointTrajectory::new(vec![0.0, 1.0], qm)?,
            &CheckSettings::default(),
        )
    };
    let first = solver.solve(&target, initial)?;
    let mut first_violation = None;
    if first.converged() {
        let c = check(&first.q)?;
        if c.clear {
            return Ok(Ok(first.q));
        }
        first_violation = c.violations.first().cloned();
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x000a_da97);
    let limits = scene.chain.limits().to_vec();
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut any_converged = first.converged();
    let clearance = ObstacleClearance::new(scene)?;
    let mut colliding: Vec<(f64, Vec<f64>)> = Vec::new();
    let mut best_ascent = f64::NEG_INFINITY;
    if first.converged() {
        colliding.push((clearance.min(&first.q), first.q.clone()));
    }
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
            limits
                .iter()
                .map(|&(lo, hi)| {
                    let (lo, hi) = (lo.max(-std::f64::consts::PI), hi.min(std::f64::consts::PI));
                    lo + (hi - lo) * rng.random::<f64>()
                })
                .collect()
        };
        let r = solver.solve(&target, &guess)?;
        if !r.converged() {
            continue;
        }
        any_converged = true;
        let c = check(&r.q)?;
        if !c.clear {
            first_violation
                .get_or_insert_with(|| c.violations.first().cloned().unwrap_or_default());
            colliding.push((clearance.min(&r.q), r.q));
            continue;
        }
        let d: f64 = r.q.iter().zip(initial).map(|(a, b)| (a - b).powi(2)).sum();
        if best.as_ref().is_none_or(|b| d < b.0) {
            best = Some((d, r.q));
        }
    }
    if best.is_none() {
        // No sampled solution is clear: climb the obstacle clearance in the null space from
        // the least-colliding ones (the ascent keeps the tool pose by re-solving the IK).
        colliding.sort_by(|a, b| b.0.total_cmp(&a.0));
        for (_, q0) in colliding.iter().take(BOUNDARY_ASCENT_STARTS) {
            let a = clearance.ascend(&mut solver, &target, q0)?;
            best_ascent = best_ascent.max(a.clearance_m);
            if a.clearance_m > 0.0 {
                let q = a.q;
                if check(&q)?.clear {
                    let d: f64 = q.iter().zip(initial).map(|(a, b)| (a - b).powi(2)).sum();
                    if best.as_ref().is_none_or(|b| d < b.0) {
                        best = Some((d, q));
                    }
                }
            }
        }
    }
    if let Some((_, q)) = best {
        return Ok(Ok(q));
    }
    let at = format!("({:.3}, {:.3}, {:.3})", p.x, p.y, p.z);
    Ok(Err(if any_converged {
        format!(
            "the robot collides at the {what} pose {at} in every IK solution found ({} tried; \
             a null-space ascent of the obstacle clearance from the {} least-colliding ones \
             reached at best {:.1} mm): {}",
            BOUNDARY_IK_CANDIDATES + BOUNDARY_NEAR_CANDIDATES + 1,
            colliding.len().min(BOUNDARY_ASCENT_STARTS),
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
