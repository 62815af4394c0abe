//! A 2-D task-space constraint set with one constraint of each kind, for the tests of the
//! task-space estimates (`src/optimize/task_space/constraints/tests.rs`) and of Optimisation 1
//! (`tests/optimize_algorithm1.rs`); both include this file (`#[path]`) with `TaskSpaceSet` and
//! `TaskConstraint` in scope.

use super::*;

/// A repeller (`center`, `radius`), a wall (`normal` · x ≤ `offset`), a waypoint (`point`,
/// `tolerance`) and, when given, a range (`dim`, `lo`, `hi`), labelled by their kinds.
pub fn one_of_each(
    repeller: ([f64; 2], f64),
    wall: ([f64; 2], f64),
    waypoint: ([f64; 2], f64),
    range: Option<(usize, f64, f64)>,
) -> TaskSpaceSet {
    let mut constraints = vec![
        TaskConstraint::Repeller {
            center: repeller.0.to_vec(),
            radius: repeller.1,
        },
        TaskConstraint::Wall {
            normal: wall.0.to_vec(),
            offset: wall.1,
        },
        TaskConstraint::Waypoint {
            point: waypoint.0.to_vec(),
            tolerance: waypoint.1,
        },
    ];
    let mut labels: Vec<String> = vec!["repeller".into(), "wall".into(), "waypoint".into()];
    if let Some((dim, lo, hi)) = range {
        constraints.push(TaskConstraint::Range { dim, lo, hi });
        labels.push("range".into());
    }
    TaskSpaceSet::new(2, constraints, labels)
}
