//! The evaluation as first written: the oracle the fast [`StepConstraints`] evaluation is
//! compared against bit for bit (tests only). The log form was added to both the same way: the
//! joint ranges, the choice of each constraint's gradient partials and the completion of its
//! rows (`reset_and_joint_ranges`, `with_gradient_partials`, `finish_log_form`) are shared
//! scalar code; so is the repellers' mean guard (`guard.rs`: one point, the choice of each
//! pair's estimate, the centre's gradient terms); the passes over the points, which the fast
//! path restructures, are not.

use super::super::Evaluation;
use super::super::kinds::{gamma_at_most, normal_at_most};
use super::{
    Scratch, StepConstraints, Witness, WitnessQuery, finish_log_form, with_gradient_partials,
};
use nalgebra::Vector3;

impl StepConstraints {
    /// The evaluation as first written (forward kinematics of every point separately, gradient
    /// assembly point by point): the oracle the fast [`StepConstraints::evaluate_with`] is
    /// compared against bit for bit. Kept verbatim, hence the index loops.
    #[allow(clippy::needless_range_loop)]
    pub(super) fn evaluate_reference(
        &self,
        mu: &[f64],
        sigma: &[f64],
        with_gradient: bool,
        out: &mut Evaluation,
    ) {
        let sc = &mut Scratch::default();
        let nd = self.chain.n_dofs();
        let nr = self.joint_ranges.len();
        if !self.reset_and_joint_ranges(mu, sigma, with_gradient, out) {
            return;
        }
        let nc = self.n_cartesian();
        if nc == 0 {
            return;
        }
        let np = self.points.n_points();
        let n_pairs = self.n_pairs();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        // Buffers: rebuild the FK buffers when they were made for another chain.
        let stale = sc.kins.len() < np
            || sc.kins.first().is_some_and(|k| {
                k.frames.len() != self.template.frames.len()
                    || k.dof_frames != self.template.dof_frames
                    || k.prismatic != self.template.prismatic
                    || k.tool_frame != self.template.tool_frame
            });
        if stale {
            sc.kins = vec![self.template.clone(); np];
        }
        sc.q.resize(nd, 0.0);
        sc.values.resize(nc * np, 0.0);
        sc.clearance.resize(n_pairs, 0.0);
        let witness_model = self
            .repellers
            .as_ref()
            .and_then(|r| r.witness_model())
            .filter(|_| with_gradient);
        if witness_model.is_some() {
            sc.witnesses.resize(np * n_pairs, Witness::default());
        }
        // Pass 1: forward kinematics and values at every point.
        for s in 0..np {
            self.points.point_into(s, mu, sigma, &mut sc.q);
            self.chain.fk_into(&sc.q, &mut sc.kins[s]);
        }
        for s in 0..np {
            let kin = &sc.kins[s];
            for (i, w) in self.waypoints.iter().enumerate() {
                let p = kin.frames[w.frame].translation.vector;
                sc.values[i * np + s] = (p - w.target).norm_squared();
            }
            for (i, w) in self.walls.iter().enumerate() {
                let p = kin.frames[w.frame].translation.vector;
                sc.values[(nw + i) * np + s] = w.wall.normal.dot(&p) - w.wall.offset;
            }
            if let Some(r) = &self.repellers {
                match witness_model {
                    Some(m) => m.clearances_with_witnesses(
                        kin,
                        WitnessQuery::all(
                            &mut sc.clearance,
                            &mut sc.witnesses[s * n_pairs..(s + 1) * n_pairs],
                        ),
                    ),
                    None => r.clearances(kin, &mut sc.clearance, None),
                }
                for (i, c) in sc.clearance.iter().enumerate() {
                    sc.values[(nw + nwall + i) * np + s] = *c;
                }
            }
        }
        // The mean guard's clearances at μ (shared scalar code, one point).
        if self.guarded() {
            self.center_pass(mu, witness_model, with_gradient, sc);
        }
        // Moments and probabilities.
        sc.partials.clear();
        sc.moments.clear();
        sc.center_partials.clear();
        for c in 0..nc {
            let vals = &sc.values[c * np..(c + 1) * np];
            let (e, v) = super::super::moment::moments(vals, &self.points.weights);
            let (q, log) = if c < nw {
                let d = self.waypoints[c].tolerance_m;
                with_gradient_partials(gamma_at_most(e, v, d * d))
            } else if c < nw + nwall {
                with_gradient_partials(normal_at_most(e, v, 0.0))
            } else {
                let (q, d_center, log) = self.pair_probability(c - nw - nwall, e, v, sc);
                sc.center_partials.push(d_center);
                (q, log)
            };
            out.probabilities[nr + c] = q.value;
            out.log_probabilities[nr + c] = q.log_value;
            sc.partials.push(q);
            sc.log_rows.push(log);
            sc.moments.push((e, v));
        }
        if !with_gradient {
            return;
        }
        let active = |c: usize, sc: &Scratch| {
            let p = sc.partials[c];
            p.d_mean != 0.0 || p.d_var != 0.0
        };
        let any_point_active = (0..nw + nwall).any(|c| active(c, sc));
        let any_pair_active = (nw + nwall..nc).any(|c| active(c, sc));
        if !any_point_active && !any_pair_active {
            self.center_gradients(out, sc);
            finish_log_form(out, &sc.log_rows, nr, nd);
            return;
        }
        let mut jac = vec![Vector3::zeros(); nd];
        if any_pair_active && witness_model.is_none() {
            sc.clearance_grad.resize(n_pairs * nd, 0.0);
        }
        // Pass 2: gradients.
        for s in 0..np {
            let w_s = self.points.weights[s];
            let u = self.points.offset(s);
            let kin = &sc.kins[s];
            let mut jac_frame = usize::MAX;
            for c in 0..nw + nwall {
                if !active(c, sc) {
                    continue;
                }
                let (frame, dir) = if c < nw {
                    let w = &self.waypoints[c];
                    let p = kin.frames[w.frame].translation.vector;
                    (w.frame, 2.0 * (p - w.target))
                } else {
                    let w = &self.walls[c - nw];
                    (w.frame, w.wall.normal)
                };
                if frame != jac_frame {
                    let p = kin.frames[frame].translation.vector;
                    kin.point_jacobian_into(frame, &p, &mut jac);
                    jac_frame = frame;
                }
                let (e, _) = sc.moments[c];
                let pr = sc.partials[c];
                let a = w_s * (pr.d_mean + 2.0 * pr.d_var * (sc.values[c * np + s] - e));
                let row = (nr + c) * nd;
                for k in 0..nd {
                    let g = a * dir.dot(&jac[k]);
                    out.grad_mu[row + k] += g;
                    out.grad_log_sigma[row + k] += g * u[k] * sigma[k];
                }
            }
            if any_pair_active && witness_model.is_some() {
                // ∂c/∂q_k = nᵀ (a_k × (p − o_k)) = a_k · (p × n) + (o_k × a_k) · n for a revolute
                // dof (a_k axis, o_k origin), nᵀ a_k for a prismatic one, 0 for dofs after the
                // witness's frame: one cross product per pair instead of one per dof.
                for k in 0..nd {
                    jac[k] = kin.origins[k].cross(&kin.axes[k]);
                }
                for i in 0..n_pairs {
                    let c = nw + nwall + i;
                    if !active(c, sc) {
                        continue;
                    }
                    let w = sc.witnesses[s * n_pairs + i];
                    let pxn = w.point.cross(&w.normal);
                    let (e, _) = sc.moments[c];
                    let pr = sc.partials[c];
                    let a = w_s * (pr.d_mean + 2.0 * pr.d_var * (sc.values[c * np + s] - e));
                    let row = (nr + c) * nd;
                    for k in 0..nd {
                        if kin.dof_frames[k] > w.frame {
                            continue;
                        }
                        let dc = if kin.prismatic[k] {
                            w.normal.dot(&kin.axes[k])
                        } else {
                            kin.axes[k].dot(&pxn) + jac[k].dot(&w.normal)
                        };
                        let g = a * dc;
                        out.grad_mu[row + k] += g;
                        out.grad_log_sigma[row + k] += g * u[k] * sigma[k];
                    }
                }
            } else if any_pair_active {
                let r = self
                    .repellers
                    .as_ref()
                    .expect("pairs exist only with repellers");
                r.clearances(kin, &mut sc.clearance, Some(&mut sc.clearance_grad));
                for i in 0..n_pairs {
                    let c = nw + nwall + i;
                    if !active(c, sc) {
                        continue;
                    }
                    let (e, _) = sc.moments[c];
                    let pr = sc.partials[c];
                    let a = w_s * (pr.d_mean + 2.0 * pr.d_var * (sc.values[c * np + s] - e));
                    let row = (nr + c) * nd;
                    for k in 0..nd {
                        let g = a * sc.clearance_grad[i * nd + k];
                        out.grad_mu[row + k] += g;
                        out.grad_log_sigma[row + k] += g * u[k] * sigma[k];
                    }
                }
            }
        }
        self.center_gradients(out, sc);
        finish_log_form(out, &sc.log_rows, nr, nd);
    }
}
