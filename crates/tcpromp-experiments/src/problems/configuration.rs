//! The spec of a Table 4 problem: the scene configuration (seeded displacements of the
//! obstacles, start and end), the mode's template, its via-point step and the feature via-point
//! set, and the generalised tool trajectories through them.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | p_via | [`ProblemSpec::via_points`] | feature via-point set (m) |
//! | t_via | [`ProblemSpec::via_step`] | via-point step: argmax_t \|f_t\| of the template |
//! | Δ_obs, Δ_end | [`VARY_OBSTACLE_M`], [`VARY_ENDPOINT_M`] | half ranges of the seeded displacements (m) |

use super::{BuildOptions, ProblemSpec, SCENARIOS, VARY_ENDPOINT_M, VARY_OBSTACLE_M};
use crate::Result;
use crate::scenarios;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tcpromp::adapt::fine_tune::tool_trajectory;
use tcpromp::demo::{Mode, Trajectory};
use tcpromp::generalize::Template;

fn seeded(seed: u64, scenario: &str, configuration: usize) -> ChaCha8Rng {
    let tag = scenario.bytes().fold(0xcbf2_9ce4_8422_2325_u64, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    ChaCha8Rng::seed_from_u64(seed ^ tag ^ (configuration as u64).wrapping_mul(0x9e37_79b9))
}

fn jitter(rng: &mut ChaCha8Rng, half: f64) -> f64 {
    rng.random_range(-half..=half)
}

fn jitter3(rng: &mut ChaCha8Rng, half: f64) -> Vector3<f64> {
    Vector3::new(jitter(rng, half), jitter(rng, half), jitter(rng, half))
}

/// The mode of configuration `c` of the single-obstacle scenario: the three modes in turn.
pub fn single_mode(configuration: usize) -> Mode {
    Mode::ALL[configuration % Mode::ALL.len()]
}

/// The spec of configuration `configuration` of `scenario` (0 = nominal scene; others displace
/// the obstacles by up to [`VARY_OBSTACLE_M`] in x and y and the start and end by up to
/// [`VARY_ENDPOINT_M`] per axis, seeded by `seed`).
///
/// # Errors
/// [`tcpromp::Error::InvalidInput`] for an unknown scenario; those of the templates.
pub fn spec(
    scenario: &str,
    configuration: usize,
    seed: u64,
    opts: &BuildOptions,
) -> Result<ProblemSpec> {
    let mut rng = seeded(seed, scenario, configuration);
    let vary = configuration > 0;
    let d_obs = |rng: &mut ChaCha8Rng| {
        if vary {
            (jitter(rng, VARY_OBSTACLE_M), jitter(rng, VARY_OBSTACLE_M))
        } else {
            (0.0, 0.0)
        }
    };
    let d_end = |rng: &mut ChaCha8Rng| {
        if vary {
            jitter3(rng, VARY_ENDPOINT_M)
        } else {
            Vector3::zeros()
        }
    };
    if scenario == "single" {
        let mode = single_mode(configuration);
        let mut bottle = scenarios::bottle();
        let (dx, dy) = d_obs(&mut rng);
        bottle.x += dx;
        bottle.y += dy;
        let start = scenarios::single_start() + d_end(&mut rng);
        let end = scenarios::single_end() + d_end(&mut rng);
        let template = scenarios::template(mode, &start, &end)?;
        let via_step = Template::from_trajectory(&template)?
            .position
            .feature_step();
        let via_points = scenarios::single_via_grid_around(
            mode,
            &bottle,
            &template.positions[via_step],
            opts.grid_per_axis,
        );
        return Ok(ProblemSpec {
            scenario: scenario.into(),
            configuration,
            mode,
            obstacles: vec![bottle],
            start,
            end,
            via_step,
            template,
            via_points,
        });
    }
    let index = match scenario {
        "segment_1" => 0,
        "segment_2" => 1,
        "segment_3" => 2,
        other => {
            return Err(tcpromp::Error::invalid(
                "Table 4 scenario",
                format!("{other:?}; use one of {}", SCENARIOS.join(", ")),
            )
            .into());
        }
    };
    let mut obstacles = scenarios::three_obstacles();
    for o in &mut obstacles {
        let (dx, dy) = d_obs(&mut rng);
        o.x += dx;
        o.y += dy;
    }
    let start = scenarios::three_start() + d_end(&mut rng);
    let end = scenarios::three_end() + d_end(&mut rng);
    let seg =
        scenarios::segments_for(&obstacles, &start, &end, opts.segment_heights).swap_remove(index);
    let template = scenarios::template(seg.mode, &seg.start, &seg.end)?;
    let via_step = Template::from_trajectory(&template)?
        .position
        .feature_step();
    let via_points = seg
        .via_z
        .iter()
        .map(|z| Vector3::new(seg.via_xy[0], seg.via_xy[1], *z))
        .collect();
    Ok(ProblemSpec {
        scenario: scenario.into(),
        configuration,
        mode: seg.mode,
        obstacles: obstacles.to_vec(),
        start: seg.start,
        end: seg.end,
        via_step,
        template,
        via_points,
    })
}

/// The generalised tool trajectories of a spec: one per via-point, exact variant, gripper down,
/// fine-tuned to keep the tool out of the obstacles' danger zones
/// ([`tcpromp::adapt::fine_tune::tool_trajectory`]).
///
/// # Errors
/// Those of the generaliser.
pub fn tool_trajectories(spec: &ProblemSpec) -> Result<Vec<Trajectory>> {
    let template = Template::from_trajectory(&spec.template)?;
    let q = scenarios::tool_orientation();
    spec.via_points
        .iter()
        .map(|p| {
            Ok(tool_trajectory(
                spec.mode,
                &spec.obstacles,
                &template,
                &spec.start,
                &spec.end,
                (q, q),
                spec.via_step,
                p,
            )?)
        })
        .collect()
}
