//! The shared start and end configurations of a Table 4 training set, remade when one is
//! inside an obstacle.
//!
//! Every trajectory of a set shares the first one's start and end configurations, so the 1 mm
//! waypoints pin the whole distribution there. A shared configuration with some link inside an
//! obstacle makes the problem unsolvable: no ProMP through the waypoint meets that step's
//! repeller. The rule, for every problem: such a configuration is made again by Algorithm 2's
//! boundary search ([`boundary_configuration`]) with each of [`REMAKE_POLICIES`] in turn —
//! first [`BoundaryPolicy::Widen`] (the null-space clearance ascent from the set's own posture
//! towards [`BOUNDARY_CLEARANCE_M`](tcpromp::adapt::plan::BOUNDARY_CLEARANCE_M): the posture
//! stays on its IK branch, so the trajectories solved into it do not jump in the null space),
//! then [`BoundaryPolicy::Near`] (the clear IK solution nearest to it) — and the set is solved
//! again between the new boundaries; the first remade set in which at least two trajectories
//! survive IK and the tool filter is kept. (Keeping instead, of both remade sets, the one with
//! the smallest largest per-step joint change was tried, seed 7: 2 of the first 8 remade
//! problems verified, against 7 of 8 with this order.)
//!
//! A set whose trajectories all have a link inside an obstacle at some interior step (Table 4:
//! link 6 at steps 25–26, next to a thin end configuration; no posture in the learned ranges
//! there is clear, so the problem is unsolvable as built) is remade the same way from the
//! boundary nearer to that step, even when the boundary itself is clear, and the remade set is
//! kept only when fewer interior steps are blocked.
//!
//! A thin but clear boundary is left as it is otherwise: widening every boundary that clears by less
//! than [`BOUNDARY_CLEARANCE_M`](tcpromp::adapt::plan::BOUNDARY_CLEARANCE_M) was tried (seed 7):
//! it remade 86 of the 120 problems, 108/120 verified instead of 118/120, and the range kept
//! fell (segment_1 0.87 → 0.80, segment_2 → 0.77).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | q_start, q_end | rows 0 and T − 1 of [`JointSet::joint_trajectories`] | shared boundary configurations |
//! | c(q) | [`min_obstacle_clearance`] | smallest signed link–obstacle clearance (m) |
//! | c_wanted | [`BOUNDARY_CLEARANCE_M`](tcpromp::adapt::plan::BOUNDARY_CLEARANCE_M) | the clearance the ascent aims at (m) |

use super::{DANGER_LINKS, TOOL_LINKS};
use crate::Result;
use crate::scenarios;
use tcpromp::adapt::ik::{JointSet, SegmentScene, joint_set};
use tcpromp::adapt::plan::boundary::{
    BoundaryPolicy, boundary_configuration, min_obstacle_clearance,
};
use tcpromp::demo::Trajectory;
use tcpromp::geometry::ArmClearance;
use tcpromp::robot::IkSolver;

/// The set remade between clear boundaries (module documentation), and whether it was remade.
/// `set` comes back unchanged when both boundaries are clear, when no search finds a clear
/// one, or when no remade set keeps two trajectories.
///
/// # Errors
/// Those of IK and of the check.
pub(super) fn widened(
    solver: &mut IkSolver<'_>,
    scene: &SegmentScene<'_>,
    tools: &[Trajectory],
    set: JointSet,
) -> Result<(JointSet, bool)> {
    let Some(first) = set.joint_trajectories.first() else {
        return Ok((set, false));
    };
    let model = ArmClearance::new(scene.geometry.clone(), scene.obstacles.to_vec())?;
    let clearance = |q: &[f64]| min_obstacle_clearance(scene.chain, &model, q);
    let o = scenarios::tool_orientation();
    let row = |t: usize| first.row(t).iter().copied().collect::<Vec<f64>>();
    let old = [row(0), row(first.nrows() - 1)];
    let mut inside = old.iter().map(|q| clearance(q) < 0.0).collect::<Vec<_>>();
    // Interior steps at which every trajectory has a link inside an obstacle: the learned
    // ranges there hold no clear posture (`table4_probe … box`), so the set is remade from the
    // boundary nearer to the first of them, and the remade set is kept only when it has fewer.
    let blocked = blocked_steps(&set, &clearance);
    let by_blocked = !inside.iter().any(|&b| b) && !blocked.is_empty();
    if by_blocked {
        let n = first.nrows();
        inside[usize::from(2 * blocked[0] >= n)] = true;
    }
    if !inside.iter().any(|&b| b) {
        return Ok((set, false));
    }
    let names = |l: &[&str]| l.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    for policy in REMAKE_POLICIES {
        let mut new = old.clone();
        for (k, (what, p)) in [("start", scene.start), ("end", scene.end)]
            .into_iter()
            .enumerate()
        {
            if inside[k] {
                if let Ok(q) = boundary_configuration(scene, what, &p, &o, &old[k], policy)? {
                    new[k] = q;
                }
            }
        }
        if new == old {
            continue;
        }
        let remade = joint_set(
            solver,
            scene,
            tools,
            &o,
            &new[0],
            Some(&new[1]),
            &names(&TOOL_LINKS),
            &names(&DANGER_LINKS),
        )?;
        if remade.joint_trajectories.len() >= 2
            && !(by_blocked && blocked_steps(&remade, &clearance).len() >= blocked.len())
        {
            return Ok((remade, true));
        }
    }
    Ok((set, false))
}

/// The interior steps (ascending) at which every trajectory of `set` has some link inside an
/// obstacle (`clearance` < 0).
fn blocked_steps(set: &JointSet, clearance: &dyn Fn(&[f64]) -> f64) -> Vec<usize> {
    let Some(first) = set.joint_trajectories.first() else {
        return Vec::new();
    };
    (1..first.nrows().saturating_sub(1))
        .filter(|&t| {
            set.joint_trajectories.iter().all(|q| {
                let row: Vec<f64> = q.row(t).iter().copied().collect();
                clearance(&row) < 0.0
            })
        })
        .collect()
}

/// The boundary searches tried in turn for a shared configuration inside an obstacle: the
/// null-space ascent from the set's own posture (same IK branch), then the clear IK solution
/// nearest to it.
pub const REMAKE_POLICIES: [BoundaryPolicy; 2] = [BoundaryPolicy::Widen, BoundaryPolicy::Near];
