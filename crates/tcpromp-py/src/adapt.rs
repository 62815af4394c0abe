//! `adapt`: Algorithm 2 from a scene to a verified joint trajectory (`tcpromp adapt`, paper §3):
//! the offline plan (or a reused plan file), then seeded executions, each checked by the
//! ground-truth check.

use crate::NoSolution;
use crate::convert::{json_to_py, run};
use crate::scene::{PyJointTrajectory, PyScene};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use std::path::PathBuf;
use tcpromp::adapt::result::{no_solution_json, result_json};
use tcpromp::adapt::{AdaptOptions, AdaptScene, Demonstrations, Executor, NoObserver, Plan, plan};
use tcpromp::demo::{DEFAULT_N_STEPS, Mode};

fn demonstrations(dir: Option<&PathBuf>) -> tcpromp::Result<Demonstrations> {
    let Some(dir) = dir else {
        return Demonstrations::synthetic(7, DEFAULT_N_STEPS);
    };
    let one = |m: Mode| -> tcpromp::Result<_> {
        let raw = tcpromp::demo::load_csv(&dir.join(format!("{}.csv", m.name())))?;
        tcpromp::demo::prepare(&raw, DEFAULT_N_STEPS)
    };
    Ok(Demonstrations {
        above: one(Mode::Above)?,
        left: one(Mode::Left)?,
        right: one(Mode::Right)?,
    })
}

enum Outcome {
    Done(
        Option<tcpromp::trajectory::JointTrajectory>,
        serde_json::Value,
        bool,
    ),
    NoPlan(serde_json::Value, String),
}

/// Algorithm 2 on `scene` (`tcpromp adapt`): the offline plan (or `plan`, a plan.json of an
/// earlier run on the same scene), then `executions` executions with the seeds seed, seed+1, …
/// Returns (JointTrajectory of the first execution, result dict = `result.json`). Raises
/// NoSolution (with `.result`) when the first execution finds no safe movement. `demos`: a
/// folder with above.csv, left.csv, right.csv (default: the built-in synthetic demonstrations of
/// seed 7). `plan_out`: write the plan here (atomically).
#[pyfunction]
#[pyo3(signature = (scene, seed = 0, *, executions = 1, grid = 4, max_resamples = 100,
    demos = None, plan = None, plan_out = None))]
#[allow(clippy::too_many_arguments)]
fn adapt<'py>(
    py: Python<'py>,
    scene: &PyScene,
    seed: u64,
    executions: usize,
    grid: usize,
    max_resamples: usize,
    demos: Option<PathBuf>,
    plan: Option<PathBuf>,
    plan_out: Option<PathBuf>,
) -> PyResult<(PyJointTrajectory, Bound<'py, PyAny>)> {
    if executions == 0 {
        return Err(PyValueError::new_err("executions must be at least 1"));
    }
    if grid < 2 {
        return Err(PyValueError::new_err("grid must be at least 2"));
    }
    let source = scene.source.clone();
    let s = &scene.inner;
    let outcome = run(py, || {
        let scene = AdaptScene::from_scene(s)?;
        let (mut the_plan, reused) = match &plan {
            Some(path) => {
                let text = tcpromp::io::read_text(path)?;
                let name = path.display().to_string();
                let p = Plan::from_json_str(&text, &name)?;
                p.check_scene(&scene, &name)?;
                (p, true)
            }
            None => {
                let demos = demonstrations(demos.as_ref())?;
                let opts = AdaptOptions {
                    grid_per_axis: grid,
                    max_resamples,
                    ..AdaptOptions::default()
                };
                match self::plan_fn(&scene, &demos, &opts) {
                    Ok(p) => (p, false),
                    Err(tcpromp::Error::NoSolution(reason)) => {
                        return Ok(Outcome::NoPlan(no_solution_json(&source, &reason), reason));
                    }
                    Err(e) => return Err(e),
                }
            }
        };
        if !reused {
            the_plan.max_resamples = max_resamples;
        }
        if let Some(p) = &plan_out {
            tcpromp::io::write_atomic(p, the_plan.to_json()?.as_bytes())?;
        }
        let mut executor = Executor::new(&scene, &the_plan)?;
        executor.max_resamples = max_resamples;
        let all = (0..executions)
            .map(|i| executor.execute(seed + i as u64))
            .collect::<tcpromp::Result<Vec<_>>>()?;
        let first = &all[0];
        let result = result_json(&source, seed, &the_plan, reused, first, &all);
        Ok(Outcome::Done(
            first.trajectory.clone(),
            result,
            first.success,
        ))
    })?;
    match outcome {
        Outcome::Done(Some(trajectory), result, true) => Ok((
            PyJointTrajectory { inner: trajectory },
            json_to_py(py, &result)?,
        )),
        Outcome::Done(_, result, _) => {
            let reason = result
                .get("reason")
                .and_then(|r| r.as_str())
                .unwrap_or("(no reason recorded)")
                .to_string();
            Err(no_solution(
                py,
                format!("no safe movement: {reason}"),
                &result,
            ))
        }
        Outcome::NoPlan(result, reason) => Err(no_solution(
            py,
            format!("no safe movement: {reason}"),
            &result,
        )),
    }
}

fn plan_fn(
    scene: &AdaptScene,
    demos: &Demonstrations,
    opts: &AdaptOptions,
) -> tcpromp::Result<Plan> {
    plan(scene, demos, opts, &NoObserver)
}

fn no_solution(py: Python<'_>, message: String, result: &serde_json::Value) -> PyErr {
    let err = NoSolution::new_err(message);
    if let Ok(r) = json_to_py(py, result) {
        let _ = err.value(py).setattr("result", r);
    }
    err
}

pub fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(adapt, m)?)?;
    Ok(())
}
