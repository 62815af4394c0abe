//! A necessary condition for a step's set to be feasible at all: the half-spaces that its
//! linear constraints ask the step's *mean* to lie in must meet the box of its range
//! constraints. Used to skip an Optimisation 1 that cannot succeed
//! ([`TaskSpaceSet::surely_infeasible`]).
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (lo, hi) | `lo`, `hi` | the box of the range constraints (±∞ in a dimension without one) |
//! | aᵀμ ≥ b | half-space | a repeller's tangent side (a = n, b = nᵀc + r) or a wall (−n, −b) |
//! | sup aᵀμ | `sup` | its largest value over the box: Σ_k max(a_k lo_k, a_k hi_k) |

use super::{MAX_DIMS, TaskConstraint, TaskMoments, TaskSpaceSet};

/// A half-space counts as missing the box only by more than this share of 1 + |b|, far above
/// the rounding of E = aᵀμ − b in [`TaskSpaceSet`]'s evaluation.
const MARGIN: f64 = 1e-9;

impl TaskSpaceSet {
    /// True when no marginal (μ, σ > 0) can give every constraint j whose α_j − `tol` > ½ a
    /// probability F_j ≥ α_j − `tol`, by a test on the means alone: each such range asks
    /// lo < μ_k < hi (F = Φ(z_hi) − Φ(z_lo) ≤ ½ outside), each such wall nᵀμ < b and each
    /// such repeller with a tangent normal ([`TaskMoments::Tangent`]) nᵀμ > nᵀc + r
    /// (F = Φ(E/√V), ≤ ½ where E ≤ 0, whatever σ). It is true when one of these half-spaces
    /// misses the box of the ranges (by more than rounding), or the box is empty. A step's Optimisation 1 on such a
    /// set cannot end `Converged` or `MaxIters` (both need every F_j ≥ α_j − tol), so it ends
    /// `Infeasible` (or `NumericalFailure`). False says nothing (two half-spaces can miss each
    /// other inside the box; waypoints and the corner estimates of repellers are not tested).
    pub fn surely_infeasible(&self, alpha: &[f64], tol: f64) -> bool {
        let n = self.n_dims;
        let counts = |a: f64| a - tol > 0.5;
        let (mut lo, mut hi) = ([f64::NEG_INFINITY; MAX_DIMS], [f64::INFINITY; MAX_DIMS]);
        for (c, &a) in self.constraints.iter().zip(alpha) {
            if let TaskConstraint::Range { dim, lo: l, hi: h } = *c {
                if counts(a) {
                    lo[dim] = lo[dim].max(l);
                    hi[dim] = hi[dim].min(h);
                }
            }
        }
        if (0..n).any(|k| lo[k] >= hi[k]) {
            return true;
        }
        // sup over the box of sign · aᵀμ (0 · ∞ never formed).
        let sup = |a: &[f64], sign: f64| -> f64 {
            (0..n)
                .map(|k| {
                    let ak = sign * a[k];
                    if ak > 0.0 {
                        ak * hi[k]
                    } else if ak < 0.0 {
                        ak * lo[k]
                    } else {
                        0.0
                    }
                })
                .sum()
        };
        self.constraints
            .iter()
            .zip(alpha)
            .enumerate()
            .filter(|(_, (_, a))| counts(**a))
            .any(|(j, (c, _))| match c {
                TaskConstraint::Repeller { center, radius } => {
                    match (&self.tangents[j], self.mode == TaskMoments::Tangent) {
                        (Some(normal), true) => {
                            let b: f64 =
                                normal.iter().zip(center).map(|(a, c)| a * c).sum::<f64>() + radius;
                            sup(normal, 1.0) < b - MARGIN * (1.0 + b.abs())
                        }
                        _ => false,
                    }
                }
                // nᵀμ < b somewhere in the box ⇔ inf nᵀμ < b ⇔ sup (−n)ᵀμ > −b.
                TaskConstraint::Wall { normal, offset } => {
                    sup(normal, -1.0) < -offset - MARGIN * (1.0 + offset.abs())
                }
                TaskConstraint::Range { .. } | TaskConstraint::Waypoint { .. } => false,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimize::{StepOptions, StepStatus, optimize_step};
    use rand::{Rng, SeedableRng};

    /// Ranges x₀, x₁ ∈ (−1, 1) and one more constraint, with the tangent estimate.
    fn boxed(c: TaskConstraint, tangent: Option<Vec<f64>>) -> TaskSpaceSet {
        let range = |dim| TaskConstraint::Range {
            dim,
            lo: -1.0,
            hi: 1.0,
        };
        TaskSpaceSet::new(
            2,
            vec![range(0), range(1), c],
            vec!["range x0".into(), "range x1".into(), "other".into()],
        )
        .with_moment_set(TaskMoments::Tangent)
        .with_tangents(vec![None, None, tangent])
    }

    #[test]
    fn a_half_space_outside_the_ranges_is_surely_infeasible_and_one_inside_is_not() {
        let alpha = [0.95, 0.95, 0.999];
        let repeller = |side: f64| {
            let c = TaskConstraint::Repeller {
                center: vec![0.0, 0.8],
                radius: 0.5,
            };
            boxed(c, Some(vec![0.0, side]))
        };
        // Above the obstacle needs x₁ > 1.3, outside the range; below it x₁ < 0.3.
        assert!(repeller(1.0).surely_infeasible(&alpha, 1e-4));
        assert!(!repeller(-1.0).surely_infeasible(&alpha, 1e-4));
        let wall = |offset: f64| {
            let c = TaskConstraint::Wall {
                normal: vec![0.0, 1.0],
                offset,
            };
            boxed(c, None)
        };
        // x₁ < −1.2 misses the box; x₁ < −0.5 meets it.
        assert!(wall(-1.2).surely_infeasible(&alpha, 1e-4));
        assert!(!wall(-0.5).surely_infeasible(&alpha, 1e-4));
        // A constraint whose α − tol is not above ½ asks nothing of the mean.
        assert!(!repeller(1.0).surely_infeasible(&[0.95, 0.95, 0.5], 1e-4));
        assert!(!wall(-1.2).surely_infeasible(&[0.5, 0.5, 0.95], 1e-4));
        // Without its ranges the same half-space is reachable.
        let open = TaskSpaceSet::new(
            2,
            vec![TaskConstraint::Repeller {
                center: vec![0.0, 0.8],
                radius: 0.5,
            }],
            vec!["repeller".into()],
        )
        .with_moment_set(TaskMoments::Tangent)
        .with_tangents(vec![Some(vec![0.0, 1.0])]);
        assert!(!open.surely_infeasible(&[0.999], 1e-4));
        // The corner estimate of a repeller is not tested.
        let corners = TaskSpaceSet::new(
            2,
            vec![TaskConstraint::Repeller {
                center: vec![0.0, 0.8],
                radius: 5.0,
            }],
            vec!["repeller".into()],
        );
        assert!(!corners.surely_infeasible(&[0.999], 1e-4));
    }

    /// Seeded random sets (ranges, a tangent repeller, a wall) and starts: every set the test
    /// calls surely infeasible ends its Optimisation 1 without meeting its constraints, and
    /// some of the others meet them (the test tells the two apart).
    #[test]
    fn a_surely_infeasible_set_is_never_solved() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        let tol = StepOptions::default().feasibility_tol;
        let (mut flagged, mut solved_unflagged) = (0, 0);
        for _ in 0..120 {
            let mut u = |a: f64, b: f64| rng.random_range(a..b);
            let (c, r) = ([u(-1.5, 1.5), u(-1.5, 1.5)], u(0.1, 0.6));
            let angle = u(0.0, std::f64::consts::TAU);
            let (wall_angle, wall_offset) = (u(0.0, std::f64::consts::TAU), u(-1.6, 1.2));
            let set = TaskSpaceSet::new(
                2,
                vec![
                    TaskConstraint::Range {
                        dim: 0,
                        lo: -1.0,
                        hi: 1.0,
                    },
                    TaskConstraint::Range {
                        dim: 1,
                        lo: -0.8,
                        hi: 0.9,
                    },
                    TaskConstraint::Repeller {
                        center: c.to_vec(),
                        radius: r,
                    },
                    TaskConstraint::Wall {
                        normal: vec![wall_angle.cos(), wall_angle.sin()],
                        offset: wall_offset,
                    },
                ],
                (0..4).map(|j| format!("c{j}")).collect(),
            )
            .with_moment_set(TaskMoments::Tangent)
            .with_tangents(vec![
                None,
                None,
                Some(vec![angle.cos(), angle.sin()]),
                None,
            ]);
            let alpha = [0.95, 0.95, 0.999, 0.95];
            let (mu0, sigma0) = ([u(-0.5, 0.5), u(-0.5, 0.5)], [u(0.1, 0.5), u(0.1, 0.5)]);
            let sure = set.surely_infeasible(&alpha, tol);
            let r = optimize_step(0, &set, &mu0, &sigma0, &alpha, &StepOptions::default());
            let met = matches!(r.status, StepStatus::Converged | StepStatus::MaxIters);
            if sure {
                flagged += 1;
                assert!(!met, "flagged but solved: {set:?} {r:?}");
            } else if met {
                solved_unflagged += 1;
            }
        }
        assert!(flagged >= 10, "only {flagged} flagged sets");
        assert!(
            solved_unflagged >= 10,
            "only {solved_unflagged} solved sets"
        );
    }
}
