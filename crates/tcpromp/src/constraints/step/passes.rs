//! The value passes of the step evaluation: the joint ranges, forward kinematics at every
//! moment-matching point (the 2^D corners sharing prefixes), the constraint values and their
//! moment-matched probabilities; then pass 2 (`gradients.rs`).

use super::*;

impl StepConstraints {
    pub(super) fn evaluate_with(
        &self,
        mu: &[f64],
        sigma: &[f64],
        with_gradient: bool,
        out: &mut Evaluation,
        sc: &mut Scratch,
    ) {
        let nd = self.chain.n_dofs();
        if !self.reset_and_joint_ranges(mu, sigma, with_gradient, out) {
            return;
        }
        let nc = self.n_cartesian();
        if nc == 0 {
            return;
        }
        let np = self.points.n_points();
        let n_pairs = self.n_pairs();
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
        // The witness model also for values only: it reuses every pair's value across the points
        // where its frame's pose repeats (the witnesses are a by-product).
        let witness_model = self.repellers.as_ref().and_then(|r| r.witness_model());
        if witness_model.is_some() {
            sc.witnesses.resize(np * n_pairs, Witness::default());
        }
        // Pass 1: forward kinematics and values at every point.
        if self.corners {
            self.corner_fk(mu, sigma, sc);
        } else {
            for s in 0..np {
                self.points.point_into(s, mu, sigma, &mut sc.q);
                self.chain.fk_into(&sc.q, &mut sc.kins[s]);
            }
        }
        self.values_pass(witness_model, sc);
        if self.guarded() {
            self.center_pass(mu, witness_model, with_gradient, sc);
        }
        self.probabilities_pass(out, sc);
        if !with_gradient {
            return;
        }
        self.gradient_passes(sigma, out, sc);
        self.center_gradients(out, sc);
        finish_log_form(out, &sc.log_rows, self.joint_ranges.len(), nd);
    }

    /// Pass 2 of [`StepConstraints::evaluate_with`]: the gradients of the active Cartesian
    /// constraints (in log form where `sc.log_rows` says so; [`finish_log_form`] completes them).
    pub(super) fn gradient_passes(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let nd = self.chain.n_dofs();
        let nc = self.n_cartesian();
        let (nw, nwall) = (self.waypoints.len(), self.walls.len());
        let witness_model = self.repellers.as_ref().and_then(|r| r.witness_model());
        let any_point_active = sc.partials[..nw + nwall].iter().any(active);
        let any_pair_active = sc.partials[nw + nwall..nc].iter().any(active);
        // Pass 2: gradients, one constraint at a time, its sums over the points in local
        // accumulators: the same point terms in point order starting from 0 as a point-by-point
        // assembly (`evaluate_reference` in the tests), except a periodic repeller's, summed
        // over its period and scaled.
        sc.acc.clear();
        sc.acc.resize(2 * nd, 0.0);
        if any_point_active {
            self.point_gradients(sigma, out, sc);
        }
        if any_pair_active {
            match witness_model {
                Some(_) => self.pairs_by_witness(sigma, out, sc),
                None => self.pairs_by_model(sigma, out, sc),
            }
        }
    }

    /// Resizes `out` (with the log-form buffers) and writes the joint ranges, directly and in
    /// log form ([`joint_range_log_probability`]). Returns false when μ or σ is not finite (then
    /// every probability stays 0 with zero gradients: never NaN). Shared by the fast path and
    /// the reference.
    pub(super) fn reset_and_joint_ranges(
        &self,
        mu: &[f64],
        sigma: &[f64],
        with_gradient: bool,
        out: &mut Evaluation,
    ) -> bool {
        let nd = self.chain.n_dofs();
        out.reset(self.n_constraints(), nd, with_gradient);
        out.enable_log_form();
        if mu.iter().chain(sigma).any(|v| !v.is_finite()) {
            out.log_probabilities.fill(f64::NEG_INFINITY);
            return false;
        }
        for (j, r) in self.joint_ranges.iter().enumerate() {
            let (m, s) = (mu[r.dof], sigma[r.dof]);
            let (f, d_mu, d_ls) = joint_range_probability(m, s, r.lower, r.upper);
            out.probabilities[j] = f;
            let (lf, dl_mu, dl_ls) = if f < LOG_FORM_BELOW {
                joint_range_log_probability(m, s, r.lower, r.upper)
            } else {
                (f.ln(), d_mu / f, d_ls / f)
            };
            out.log_probabilities[j] = lf;
            if with_gradient {
                out.grad_mu[j * nd + r.dof] = d_mu;
                out.grad_log_sigma[j * nd + r.dof] = d_ls;
                out.log_grad_mu[j * nd + r.dof] = dl_mu;
                out.log_grad_log_sigma[j * nd + r.dof] = dl_ls;
            }
        }
        true
    }

    /// c_j of every Cartesian constraint at every point (`sc.values`), with the repellers'
    /// witnesses when `witness_model` is given.
    #[inline(never)]
    pub(super) fn values_pass(
        &self,
        witness_model: Option<&(dyn WitnessClearance + Send + Sync)>,
        sc: &mut Scratch,
    ) {
        let Sizes {
            np,
            nw,
            nwall,
            n_pairs,
            ..
        } = self.sizes();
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
                    Some(m) if !self.pair_reps.is_empty() => {
                        // Pairs whose frame has the pose of an earlier point's are copied from
                        // it; a periodic pair's values are copied after the loop, its witnesses
                        // are read at the first P points only.
                        let needed = &self.pair_needed[s * n_pairs..(s + 1) * n_pairs];
                        m.clearances_with_witnesses(
                            kin,
                            WitnessQuery {
                                needed: Some(needed),
                                values: &mut sc.clearance,
                                witnesses: &mut sc.witnesses[s * n_pairs..(s + 1) * n_pairs],
                            },
                        );
                        for (i, &computed) in needed.iter().enumerate() {
                            let row = (nw + nwall + i) * np;
                            if computed {
                                sc.values[row + s] = sc.clearance[i];
                            } else if self.pair_period[i] == 0 {
                                let rep = self.pair_reps[i * np + s];
                                sc.values[row + s] = sc.values[row + rep];
                                sc.witnesses[s * n_pairs + i] = sc.witnesses[rep * n_pairs + i];
                            }
                        }
                        continue;
                    }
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
        if witness_model.is_some() && !self.pair_reps.is_empty() {
            for (i, &period) in self.pair_period.iter().enumerate() {
                let row = &mut sc.values[(nw + nwall + i) * np..(nw + nwall + i + 1) * np];
                if period > 0 {
                    for start in (period..np).step_by(period) {
                        let len = period.min(np - start);
                        row.copy_within(0..len, start);
                    }
                }
            }
        }
    }

    /// E, V, F and ∂F/∂E, ∂F/∂V of every Cartesian constraint (`sc.moments`, `sc.partials`;
    /// a repeller's by [`StepConstraints::pair_probability`], its partial on c(μ) in
    /// `sc.center_partials`).
    #[inline(never)]
    pub(super) fn probabilities_pass(&self, out: &mut Evaluation, sc: &mut Scratch) {
        let Sizes {
            np, nr, nw, nwall, ..
        } = self.sizes();
        sc.partials.clear();
        sc.log_rows.clear();
        sc.moments.clear();
        sc.center_partials.clear();
        for c in 0..self.n_cartesian() {
            let vals = &sc.values[c * np..(c + 1) * np];
            let (e, v) = crate::constraints::moment::moments(vals, &self.points.weights);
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
    }

    /// Forward kinematics of all 2^D corners, sharing prefixes: corners are visited in the
    /// order of a depth-first walk over the dofs (dof 0 outermost), so consecutive corners share
    /// every joint before the first dof whose sign changes, and only the joints from there on are
    /// recomputed (254 instead of 896 revolute steps for D = 7). The two rotations per dof are
    /// computed once. Every frame gets exactly the floating-point operations of
    /// [`Chain::fk_into`] in the same order, so the results are identical to it.
    #[inline(never)]
    pub(super) fn corner_fk(&self, mu: &[f64], sigma: &[f64], sc: &mut Scratch) {
        let joints = self.chain.joints();
        let nd = self.chain.n_dofs();
        sc.corner_rot.clear();
        sc.corner_shift.clear();
        for (d, &ji) in self.dof_joint.iter().enumerate() {
            let v = [mu[d] - 2.0 * sigma[d], mu[d] + 2.0 * sigma[d]];
            let axis = &joints[ji].axis;
            sc.corner_rot.push([
                UnitQuaternion::from_axis_angle(axis, v[0]),
                UnitQuaternion::from_axis_angle(axis, v[1]),
            ]);
            sc.corner_shift.push(v);
        }
        let np = 1usize << nd;
        let mut prev: Option<usize> = None;
        for r in 0..np {
            // Corner index s: bit d is the sign of dof d; in the walk, dof 0 is r's top bit.
            let s = r.reverse_bits() >> (usize::BITS as usize - nd);
            let k0 = if r == 0 {
                0
            } else {
                nd - 1 - r.trailing_zeros() as usize
            };
            let j0 = if k0 == 0 { 0 } else { self.dof_joint[k0] };
            if let Some(p) = prev {
                let (src, dst) = if p < s {
                    let (a, b) = sc.kins.split_at_mut(s);
                    (&a[p], &mut b[0])
                } else {
                    let (a, b) = sc.kins.split_at_mut(p);
                    (&b[0], &mut a[s])
                };
                dst.frames[..=j0].copy_from_slice(&src.frames[..=j0]);
                dst.origins[..k0].copy_from_slice(&src.origins[..k0]);
                dst.axes[..k0].copy_from_slice(&src.axes[..k0]);
            }
            let kin = &mut sc.kins[s];
            if r == 0 {
                kin.frames[0] = nalgebra::Isometry3::identity();
            }
            let mut pose = kin.frames[j0];
            let mut d = k0;
            for (i, joint) in joints.iter().enumerate().skip(j0) {
                pose *= joint.origin;
                match joint.kind {
                    JointKind::Fixed => {}
                    JointKind::Revolute => {
                        let bit = (s >> d) & 1;
                        kin.origins[d] = pose.translation.vector;
                        kin.axes[d] = pose.rotation * joint.axis.into_inner();
                        pose.rotation *= sc.corner_rot[d][bit];
                        d += 1;
                    }
                    JointKind::Prismatic => {
                        let bit = (s >> d) & 1;
                        kin.origins[d] = pose.translation.vector;
                        let axis_world = pose.rotation * joint.axis.into_inner();
                        kin.axes[d] = axis_world;
                        pose.translation = Translation3::from(
                            pose.translation.vector + axis_world * sc.corner_shift[d][bit],
                        );
                        d += 1;
                    }
                }
                kin.frames[i + 1] = pose;
            }
            prev = Some(s);
        }
    }
}
