//! RRT-Connect (Kuffner and LaValle, ICRA 2000) in the robot's joint space, with the ground-truth
//! check's collision model, shortcut smoothing and a rest-to-rest time parametrisation
//! (`../shared/notes/baselines.md`).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | T_a, T_b | `Tree` | the two trees, rooted at q_start and q_goal, swapped every iteration |
//! | q_rand | `target` | uniform sample within the joint limits |
//! | ε | `RrtConnectConfig::range_rad` | EXTEND step: largest Euclidean joint-space distance of a new edge |
//! | δ | `RrtConnectConfig::resolution_rad` | edge check resolution: largest change of any joint between checked configurations |
//! | n_out | | output steps of an edge: ⌈max_k |Δq_k| / output step⌉ |
//!
//! One iteration: EXTEND T_a toward q_rand (one step of at most ε from the nearest node, added
//! when its edge is valid), then CONNECT T_b toward the new node (EXTEND repeatedly until it is
//! reached or an edge is invalid); a reached connection joins the trees. Edges are checked by
//! [`ValidityChecker::motion_violation_intervals`] in bisection order with early exit, at
//! n_out · n_sub · m equal intervals (n_sub the check's sub-steps, m the smallest integer that
//! makes the spacing ≤ δ): the output samples every final segment at the same n_out steps, so
//! every configuration the ground-truth check will test on the trajectory has been tested by the
//! planner (a partial shortcut splits segments, so the smoothed path's segments are re-tested
//! with their own counts at the end; if one fails, the vertex-reduced path is returned instead).
//! With [`RrtConnectConfig::try_direct_first`] (the default) the straight motion from start to
//! goal is tested before the trees grow.
//! The path is smoothed by greedy vertex reduction, random partial shortcuts (two random points
//! on the path joined when the straight motion between them is valid) and a final vertex
//! reduction; then [`time_parametrize`] samples it at steps of at most
//! [`RrtConnectConfig::output_step_rad`] per joint (defaults: δ = 0.01 rad, output steps of
//! 0.1 rad, 10 sub-steps, so m = 1).

use crate::planner::{
    MotionPlanner, PlanClock, PlanReport, PlanStatus, PlanningProblem, time_parametrize,
};
use crate::{Error, Result};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tcpromp::check::validity::ValidityChecker;

/// RRT-Connect settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RrtConnectConfig {
    /// EXTEND step ε: largest Euclidean joint-space length of a new edge (rad).
    pub range_rad: f64,
    /// Edge check resolution δ: largest change of any joint between checked configurations (rad).
    pub resolution_rad: f64,
    /// Iteration budget of the search (one EXTEND + CONNECT per iteration).
    pub max_iterations: usize,
    /// Time budget of the whole plan, search and smoothing (s).
    pub time_budget_s: f64,
    /// Random partial shortcut attempts.
    pub shortcut_attempts: usize,
    /// Largest change of any joint between two output steps (rad).
    pub output_step_rad: f64,
    /// Fraction of each joint's velocity limit used by the time parametrisation.
    pub velocity_scale: f64,
    /// Joint acceleration limit of the time parametrisation (rad/s²).
    pub max_acceleration_rad_s2: f64,
    /// Test the straight motion from start to goal before growing the trees (as VAMP's
    /// RRT-Connect does); the classic algorithm does not.
    pub try_direct_first: bool,
}

impl Default for RrtConnectConfig {
    fn default() -> Self {
        RrtConnectConfig {
            range_rad: 0.5,
            resolution_rad: 0.01,
            max_iterations: 20_000,
            time_budget_s: 5.0,
            shortcut_attempts: 40,
            output_step_rad: 0.1,
            velocity_scale: 0.5,
            max_acceleration_rad_s2: 5.0,
            try_direct_first: true,
        }
    }
}

impl RrtConnectConfig {
    fn validate(&self) -> Result<()> {
        let pos = |v: f64| v > 0.0 && v.is_finite();
        let ok = pos(self.range_rad)
            && pos(self.resolution_rad)
            && pos(self.output_step_rad)
            && pos(self.velocity_scale)
            && pos(self.max_acceleration_rad_s2)
            && self.time_budget_s >= 0.0
            && !self.time_budget_s.is_nan();
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidInput {
                what: "RRT-Connect settings".into(),
                reason: "range, resolution, output step, velocity scale and acceleration must be \
                         positive and finite; the time budget ≥ 0"
                    .into(),
            })
        }
    }
}

/// RRT-Connect behind [`MotionPlanner`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RrtConnect {
    /// Settings.
    pub config: RrtConnectConfig,
}

/// A tree of configurations stored row-major (`n_dofs` values per node).
struct Tree {
    n_dofs: usize,
    q: Vec<f64>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: &[f64]) -> Self {
        Tree {
            n_dofs: root.len(),
            q: root.to_vec(),
            parent: vec![usize::MAX],
        }
    }

    fn len(&self) -> usize {
        self.parent.len()
    }

    fn node(&self, i: usize) -> &[f64] {
        &self.q[i * self.n_dofs..(i + 1) * self.n_dofs]
    }

    fn nearest(&self, target: &[f64]) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, node) in self.q.chunks_exact(self.n_dofs).enumerate() {
            let d: f64 = node
                .iter()
                .zip(target)
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    fn push(&mut self, q: &[f64], parent: usize) -> usize {
        self.q.extend_from_slice(q);
        self.parent.push(parent);
        self.len() - 1
    }

    /// Nodes from the root to `i`.
    fn path_to(&self, mut i: usize) -> Vec<Vec<f64>> {
        let mut out = vec![self.node(i).to_vec()];
        while self.parent[i] != usize::MAX {
            i = self.parent[i];
            out.push(self.node(i).to_vec());
        }
        out.reverse();
        out
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Extend {
    Reached(usize),
    Advanced(usize),
    Trapped,
}

struct Search<'a> {
    config: &'a RrtConnectConfig,
    checker: ValidityChecker,
    scratch: Vec<f64>,
    /// Tested intervals per output step: n_sub · m.
    per_output_step: usize,
    /// Motions tested valid at their own counts since smoothing began (endpoints, row-major).
    trusted: Vec<Vec<f64>>,
    /// Whether to record valid motions in `trusted`.
    record: bool,
}

impl Search<'_> {
    /// Tested intervals of the motion a → b: n_out · n_sub · m (see the module doc).
    fn intervals(&self, a: &[f64], b: &[f64]) -> usize {
        ValidityChecker::n_intervals(a, b, self.config.output_step_rad) * self.per_output_step
    }

    fn valid_between(&mut self, a: &[f64], b: &[f64]) -> bool {
        let n = self.intervals(a, b);
        let ok = self.checker.motion_violation_intervals(a, b, n).is_none();
        if ok && self.record {
            self.trusted.push([a, b].concat());
        }
        ok
    }

    /// Whether the motion a → b was tested valid as a whole (not as part of a longer one).
    fn is_trusted(&self, a: &[f64], b: &[f64]) -> bool {
        let n = a.len();
        self.trusted.iter().any(|t| t[..n] == *a && t[n..] == *b)
    }

    /// EXTEND(T, q): one step of at most ε from the nearest node toward `target`.
    fn extend(&mut self, tree: &mut Tree, target: &[f64]) -> Extend {
        let near = tree.nearest(target);
        let q_near = tree.node(near);
        let dist = q_near
            .iter()
            .zip(target)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt();
        let reached = dist <= self.config.range_rad;
        let f = if reached {
            1.0
        } else {
            self.config.range_rad / dist
        };
        for ((s, a), b) in self.scratch.iter_mut().zip(q_near).zip(target) {
            *s = a + f * (b - a);
        }
        if reached {
            self.scratch.copy_from_slice(target);
        }
        let q_near = q_near.to_vec();
        let q_new = self.scratch.clone();
        if !self.valid_between(&q_near, &q_new) {
            return Extend::Trapped;
        }
        let new = tree.push(&self.scratch, near);
        if reached {
            Extend::Reached(new)
        } else {
            Extend::Advanced(new)
        }
    }

    /// CONNECT(T, q): EXTEND until `target` is reached or an edge is invalid.
    fn connect(&mut self, tree: &mut Tree, target: &[f64]) -> Extend {
        loop {
            match self.extend(tree, target) {
                Extend::Advanced(_) => continue,
                other => return other,
            }
        }
    }

    /// Greedy vertex reduction: from each kept vertex, jump to the farthest later vertex that it
    /// sees.
    fn reduce_vertices(&mut self, path: &[Vec<f64>], deadline: &dyn Fn() -> bool) -> Vec<Vec<f64>> {
        let mut out = vec![path[0].clone()];
        let mut i = 0;
        let last = path.len() - 1;
        while i < last {
            let mut j = last;
            while j > i + 1 && (deadline() || !self.valid_between(&path[i], &path[j])) {
                j -= 1;
            }
            out.push(path[j].clone());
            i = j;
        }
        out
    }

    /// Random partial shortcuts between two points on different segments.
    fn shortcut(
        &mut self,
        mut path: Vec<Vec<f64>>,
        rng: &mut ChaCha8Rng,
        deadline: &dyn Fn() -> bool,
    ) -> Vec<Vec<f64>> {
        let dist = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y) * (x - y))
                .sum::<f64>()
                .sqrt()
        };
        for _ in 0..self.config.shortcut_attempts {
            if path.len() < 3 || deadline() {
                break;
            }
            let mut cumulative = vec![0.0];
            for w in path.windows(2) {
                cumulative.push(cumulative[cumulative.len() - 1] + dist(&w[0], &w[1]));
            }
            let total = cumulative[cumulative.len() - 1];
            let (mut u, mut v) = (rng.random_range(0.0..total), rng.random_range(0.0..total));
            if u > v {
                std::mem::swap(&mut u, &mut v);
            }
            let segment = |s: f64| {
                cumulative
                    .windows(2)
                    .position(|w| s < w[1])
                    .unwrap_or(cumulative.len() - 2)
            };
            let (ia, ib) = (segment(u), segment(v));
            if ia == ib {
                continue;
            }
            let point = |i: usize, s: f64| -> Vec<f64> {
                let len = cumulative[i + 1] - cumulative[i];
                let f = if len > 0.0 {
                    (s - cumulative[i]) / len
                } else {
                    0.0
                };
                path[i]
                    .iter()
                    .zip(&path[i + 1])
                    .map(|(a, b)| a + f * (b - a))
                    .collect()
            };
            let (pa, pb) = (point(ia, u), point(ib, v));
            // The split segments are sampled afresh by the output: `plan` re-tests the final
            // segments with their own counts.
            if !self.checker.is_valid(&pa) || !self.valid_between(&pa, &pb) {
                continue;
            }
            let mut next = path[..=ia].to_vec();
            next.push(pa);
            next.push(pb);
            next.extend_from_slice(&path[ib + 1..]);
            path = next;
        }
        path
    }
}

impl MotionPlanner for RrtConnect {
    fn name(&self) -> &str {
        "rrt_connect"
    }

    /// # Errors
    /// [`Error::InvalidInput`] for invalid settings; [`Error::Core`] for a problem whose
    /// configurations do not fit its chain.
    fn plan(&self, problem: &PlanningProblem, seed: u64) -> Result<PlanReport> {
        let clock = PlanClock::start("rrt_connect");
        let config = &self.config;
        config.validate()?;
        let n_sub = problem.settings.sub_steps.max(1);
        let m = ((config.output_step_rad / n_sub as f64) / config.resolution_rad).ceil();
        let mut search = Search {
            config,
            checker: problem.checked_validity_checker()?,
            scratch: vec![0.0; problem.chain.n_dofs()],
            per_output_step: n_sub * (m as usize).max(1),
            trusted: Vec::new(),
            record: false,
        };
        if let Some((status, message)) = problem.invalid_end(&mut search.checker) {
            return Ok(clock.report(status, None, 0, search.checker.n_checks(), message));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let limits = problem.chain.limits().to_vec();
        let mut a = Tree::new(&problem.q_start);
        let mut b = Tree::new(&problem.q_goal);
        // Whether `a` is the start tree.
        let mut a_is_start = true;
        let mut target = vec![0.0; limits.len()];
        let out_of_time = || clock.elapsed_s() > config.time_budget_s;
        let mut joined = None;
        let mut iterations = 0;
        if config.try_direct_first && search.valid_between(&problem.q_start, &problem.q_goal) {
            let j = b.push(&problem.q_start, 0);
            joined = Some((0, j));
        }
        while joined.is_none() && iterations < config.max_iterations {
            if out_of_time() {
                let n = search.checker.n_checks();
                let msg = format!(
                    "time budget {} s ran out after {iterations} iterations ({} + {} nodes)",
                    config.time_budget_s,
                    a.len(),
                    b.len()
                );
                return Ok(clock.report(PlanStatus::Timeout, None, iterations, n, msg));
            }
            iterations += 1;
            for (t, &(lo, hi)) in target.iter_mut().zip(&limits) {
                *t = rng.random_range(lo..=hi);
            }
            if let Extend::Reached(i) | Extend::Advanced(i) = search.extend(&mut a, &target) {
                let q_new = a.node(i).to_vec();
                if let Extend::Reached(j) = search.connect(&mut b, &q_new) {
                    joined = Some((i, j));
                    break;
                }
            }
            std::mem::swap(&mut a, &mut b);
            a_is_start = !a_is_start;
        }
        let Some((i, j)) = joined else {
            let n = search.checker.n_checks();
            let msg = format!(
                "iteration budget {} ran out ({} + {} nodes)",
                config.max_iterations,
                a.len(),
                b.len()
            );
            return Ok(clock.report(PlanStatus::Failed, None, iterations, n, msg));
        };
        let (start_tree, start_node, goal_tree, goal_node) = if a_is_start {
            (&a, i, &b, j)
        } else {
            (&b, j, &a, i)
        };
        let mut path = start_tree.path_to(start_node);
        let mut rest = goal_tree.path_to(goal_node);
        rest.reverse();
        // The connection node appears in both trees: keep it once.
        path.pop();
        path.extend(rest);
        let raw_vertices = path.len();
        // Tree edges were tested at their own counts.
        search.record = true;
        for w in path.windows(2) {
            search
                .trusted
                .push([w[0].as_slice(), w[1].as_slice()].concat());
        }
        let reduced = search.reduce_vertices(&path, &out_of_time);
        let smoothed = search.shortcut(reduced.clone(), &mut rng, &out_of_time);
        let smoothed = search.reduce_vertices(&smoothed, &out_of_time);
        // A partial shortcut splits tested segments, which the output samples afresh: test the
        // final segments at their own counts, and fall back to the vertex-reduced path (whose
        // segments were tested so) when one fails.
        search.record = false;
        let path = if smoothed
            .windows(2)
            .all(|w| search.is_trusted(&w[0], &w[1]) || search.valid_between(&w[0], &w[1]))
        {
            smoothed
        } else {
            reduced
        };
        let velocity: Vec<f64> = problem
            .chain
            .dof_joints()
            .map(|j| {
                let v = if j.max_velocity.is_finite() && j.max_velocity > 0.0 {
                    j.max_velocity
                } else {
                    1.0
                };
                v * config.velocity_scale
            })
            .collect();
        let acceleration = vec![config.max_acceleration_rad_s2; velocity.len()];
        let trajectory = time_parametrize(&path, &velocity, &acceleration, config.output_step_rad)?;
        let n = search.checker.n_checks();
        let msg = format!(
            "{} + {} nodes, {raw_vertices} path vertices, {} after smoothing",
            start_tree.len(),
            goal_tree.len(),
            path.len()
        );
        Ok(clock.report(PlanStatus::Solved, Some(trajectory), iterations, n, msg))
    }
}
