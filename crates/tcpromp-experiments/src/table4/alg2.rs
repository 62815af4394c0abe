//! Table 4's Algorithm-2 column: the paper's own success measure for ours — executions through
//! Algorithm 2 ([`tcpromp::adapt`]), each through the ground-truth check, [`EXECUTIONS`] per
//! configuration ([`QUICK_EXECUTIONS`] with `--quick`), the modes sampled uniformly as the paper
//! does ([`ModeChoice::Uniform`]).
//!
//! - **single**: configuration c is the Table 4 problem's own scene — the single-obstacle scene
//!   with the configuration's bottle, start and end ([`problems::spec`]).
//! - **segment_1..3**: configuration c is the three-obstacle scene varied by
//!   [`varied_scene`]`(Hazardous, c, seed)` (the same ranges as the Table 4 problems: obstacles
//!   ±1 cm in x and y, start and end ±1 cm per axis; configuration 0 is the shipped scene). The
//!   Table 4 segment problems draw their variations per segment, so one whole scene per
//!   configuration is the nearest Algorithm-2 counterpart; it is not the same draw. Segment k
//!   succeeds in an execution when its accepted trajectory passed the ground-truth check of the
//!   segment; executions that stopped at an earlier segment did not reach k and are counted as
//!   `not_reached` (the rate is over the executions that reached it).
//!
//! A configuration whose offline stage finds no safe movement (no plan) counts per segment as
//! its executions would: the segment its reason names fails every execution
//! ([`no_solution_segment`]: a start or boundary configuration that collides or is out of reach
//! belongs to the segment that has to end or start there), the segments before and after it
//! are counted as not reached (they have no plan either, so nothing of theirs was executed);
//! only a reason that names no segment fails every segment row. Writes nothing itself: the runner puts the records in
//! `table4_alg2.json` and the rates in `table4.json` (`alg2_success_rate`).

use crate::Result;
use crate::adapt::{adapt_options, execute_many, plan_cached};
use crate::problems::{self, BuildOptions};
use crate::scenarios::{VariedScenario, varied_scene};
use serde_json::{Value, json};
use tcpromp::adapt::segments::{no_solution_segment, segments};
use tcpromp::adapt::{AdaptScene, ModeChoice};
use tcpromp::scene::Scene;

/// Executions per configuration of the full run (the paper's 100).
pub const EXECUTIONS: usize = 100;
/// Executions per configuration of `--quick`.
pub const QUICK_EXECUTIONS: usize = 10;

/// Algorithm 2's success on one Table 4 scenario, pooled over its configurations.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct Alg2Rate {
    /// Executions that succeeded (the segment's trajectory passed the ground-truth check).
    pub successes: usize,
    /// Executions that reached the segment (all, for `single`).
    pub reached: usize,
    /// Executions that did not reach the segment: stopped at an earlier one, or no plan because
    /// of another segment.
    pub not_reached: usize,
    /// Configurations.
    pub configurations: usize,
    /// Configurations without a plan that this row counts as failed: the ones whose reason
    /// names this segment, and those whose reason names none.
    pub no_plan: usize,
}

impl Alg2Rate {
    /// successes / reached (`None` when nothing reached the segment).
    pub fn rate(&self) -> Option<f64> {
        (self.reached > 0).then(|| self.successes as f64 / self.reached as f64)
    }
}

/// The scene of Table 4's `single` configuration `c`: `scenes/single_obstacle.toml` with the
/// problem's bottle, start and end (configuration 0 is the shipped scene unchanged).
///
/// # Errors
/// Those of the spec and the scene parser.
pub fn single_scene(c: usize, seed: u64, build: &BuildOptions) -> Result<Scene> {
    let text = include_str!("../../../../scenes/single_obstacle.toml");
    let mut scene = Scene::from_toml_str(text, "single_obstacle", std::path::Path::new("."))?;
    if c == 0 {
        return Ok(scene);
    }
    let spec = problems::spec("single", c, seed, build)?;
    scene.obstacles = spec.obstacles();
    for (pose, p) in [(&mut scene.start, spec.start), (&mut scene.end, spec.end)] {
        if let Some(pose) = pose {
            pose.position = p;
        }
    }
    scene.name = format!("{}_{c}", scene.name);
    Ok(scene)
}

/// How a configuration went: per segment (successes, reached), or no plan with the segment its
/// reason names (`None`: it names none).
enum Outcome {
    Planned(Vec<(usize, usize)>),
    NoPlan(Option<usize>),
}

/// Plans `scene` and runs `n` executions: the outcome, and the record.
fn run_one(scene: &Scene, n: usize, seed: u64, quick: bool) -> Result<(Outcome, Value)> {
    let s = AdaptScene::from_scene(scene)?;
    match plan_cached(&s, &adapt_options(quick))?.0 {
        Err(reason) => {
            let n_segments = segments(
                &s.footprints(),
                &s.start.position,
                &s.end.position,
                &s.walls,
            )
            .map_or(0, |b| b.len());
            let at = no_solution_segment(&reason, n_segments);
            Ok((
                Outcome::NoPlan(at),
                json!({"scene": scene.name, "no_plan": reason, "no_plan_segment": at}),
            ))
        }
        Ok(p) => {
            let (r, _) = execute_many(&s, &p, n, seed, ModeChoice::Uniform)?;
            let accepted: Vec<usize> = serde_json::from_value(r["accepted_per_segment"].clone())
                .map_err(|e| tcpromp::Error::invalid("table4 Algorithm 2 record", e.to_string()))?;
            // Segment k is reached by every execution that accepted segment k − 1.
            let per_segment = accepted
                .iter()
                .enumerate()
                .map(|(k, &a)| (a, if k == 0 { n } else { accepted[k - 1] }))
                .collect();
            Ok((
                Outcome::Planned(per_segment),
                json!({"scene": scene.name, "offline_s": p.offline_s, "executions": r}),
            ))
        }
    }
}

/// Runs the column for `n_configs` configurations with `n` executions each: the rates of
/// `single`, `segment_1`, `segment_2`, `segment_3` (in [`problems::SCENARIOS`] order) and the
/// per-configuration records.
///
/// # Errors
/// Bad data in a scene or plan (not "no safe movement", which is a counted failure).
pub fn run(
    n_configs: usize,
    n: usize,
    seed: u64,
    quick: bool,
    build: &BuildOptions,
) -> Result<(Vec<Alg2Rate>, Vec<Value>)> {
    let mut rates = vec![Alg2Rate::default(); problems::SCENARIOS.len()];
    let mut records = Vec::new();
    for c in 0..n_configs {
        let (single, mut rec) = run_one(&single_scene(c, seed, build)?, n, seed, quick)?;
        rec["configuration"] = json!(c);
        rec["scenario"] = json!("single");
        records.push(rec);
        let (three, mut rec) = run_one(
            &varied_scene(VariedScenario::Hazardous, c, seed)?,
            n,
            seed,
            quick,
        )?;
        rec["configuration"] = json!(c);
        rec["scenario"] = json!("three_obstacles (segment_1..3)");
        records.push(rec);
        for (row, per_segment, k) in [
            (0, &single, 0),
            (1, &three, 0),
            (2, &three, 1),
            (3, &three, 2),
        ] {
            let r = &mut rates[row];
            r.configurations += 1;
            match per_segment {
                Outcome::Planned(per_segment) => {
                    let (ok, reached) = per_segment.get(k).copied().unwrap_or((0, 0));
                    r.successes += ok;
                    r.reached += reached;
                    r.not_reached += n - reached;
                }
                // No plan because of another segment: nothing of this one was executed.
                Outcome::NoPlan(Some(at)) if *at != k => r.not_reached += n,
                // No plan because of this segment, or of none named: every execution fails.
                Outcome::NoPlan(_) => {
                    r.no_plan += 1;
                    r.reached += n;
                }
            }
        }
    }
    Ok((rates, records))
}
