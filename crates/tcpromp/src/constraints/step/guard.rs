//! The repellers' mean guard ([`Repellers::mean_guard`]): the clearances at the mean
//! configuration μ, each pair's choice F = min(F_S, F_μ), and the centre's gradient terms.
//!
//! F_μ = Φ((c(μ) − margin)/√(V/m₂)) depends on c(μ) and on the set's V, so its gradient is
//! the point sums of pass 2 with ∂F/∂E = 0 and ∂F/∂V = ∂F_μ/∂V (the partials stored for the
//! pair), plus ∂F_μ/∂c(μ) · ∂c/∂q(μ) on ∂F/∂μ (the centre does not move with σ). Shared by the
//! fast path and the reference (one point: nothing to restructure).

use super::*;

impl StepConstraints {
    /// Whether the repellers' mean guard applies.
    pub(super) fn guarded(&self) -> bool {
        self.repellers.as_ref().is_some_and(|r| r.mean_guard)
    }

    /// Whether `kin` was made for this set's chain (the buffers' staleness test).
    pub(super) fn fits(&self, kin: &Kinematics) -> bool {
        kin.frames.len() == self.template.frames.len()
            && kin.dof_frames == self.template.dof_frames
            && kin.prismatic == self.template.prismatic
            && kin.tool_frame == self.template.tool_frame
    }

    /// c_i(μ) of every pair into `sc.center_values`, and with `with_gradient` ∂c_i/∂q at μ into
    /// `sc.center_grad` (row-major `n_pairs × n_dofs`): from the witnesses when `witness_model`
    /// is given (as pass 2 does), else from the model's own gradient output.
    #[inline(never)]
    pub(super) fn center_pass(
        &self,
        mu: &[f64],
        witness_model: Option<&(dyn WitnessClearance + Send + Sync)>,
        with_gradient: bool,
        sc: &mut Scratch,
    ) {
        let Some(r) = &self.repellers else {
            return;
        };
        let (nd, n_pairs) = (self.chain.n_dofs(), self.n_pairs());
        if !sc.center_kin.as_ref().is_some_and(|k| self.fits(k)) {
            sc.center_kin = Some(self.template.clone());
        }
        let kin = sc.center_kin.as_mut().expect("set above");
        self.chain.fk_into(mu, kin);
        let kin = &*kin;
        sc.center_values.resize(n_pairs, 0.0);
        sc.center_grad.clear();
        if with_gradient {
            sc.center_grad.resize(n_pairs * nd, 0.0);
        }
        let Some(m) = witness_model else {
            let grads = with_gradient.then_some(&mut sc.center_grad[..]);
            r.clearances(kin, &mut sc.center_values, grads);
            return;
        };
        sc.center_witnesses.resize(n_pairs, Witness::default());
        m.clearances_with_witnesses(
            kin,
            WitnessQuery::all(&mut sc.center_values, &mut sc.center_witnesses),
        );
        if !with_gradient {
            return;
        }
        for (w, row) in sc
            .center_witnesses
            .iter()
            .zip(sc.center_grad.chunks_exact_mut(nd))
        {
            // ∂c/∂q_k = a_k · (p × n) + (o_k × a_k) · n (revolute), nᵀ a_k (prismatic), 0 for
            // dofs after the witness's frame.
            let pxn = w.point.cross(&w.normal);
            for (k, g) in row.iter_mut().enumerate() {
                if kin.dof_frames[k] > w.frame {
                    continue;
                }
                *g = if kin.prismatic[k] {
                    w.normal.dot(&kin.axes[k])
                } else {
                    kin.axes[k].dot(&pxn) + kin.origins[k].cross(&kin.axes[k]).dot(&w.normal)
                };
            }
        }
    }

    /// Repeller pair `i`'s probability from the set's E and V: F_S, or with the mean guard the
    /// smaller (by ln F) of F_S and F_μ (`sc.center_values[i]` is c(μ)). Returns it with the
    /// partials pass 2 assembles its gradient from in `d_mean`, `d_var` (those of
    /// [`with_gradient_partials`]), the partial on c(μ) (0 for F_S) and whether they are the
    /// log form's.
    pub(super) fn pair_probability(
        &self,
        i: usize,
        e: f64,
        v: f64,
        sc: &Scratch,
    ) -> (MomentProbability, f64, bool) {
        let r = self
            .repellers
            .as_ref()
            .expect("pairs exist only with repellers");
        let p = normal_at_least(e, v, r.margin);
        if r.mean_guard {
            let scale = self.linear_variance_scale;
            let q = normal_at_least(sc.center_values[i], v * scale, r.margin);
            if q.log_value < p.log_value {
                let (d_center, d_var) = q.gradient_partials();
                let partials = MomentProbability {
                    d_mean: 0.0,
                    d_var: d_var * scale,
                    ..q
                };
                return (partials, d_center, q.uses_log_form());
            }
        }
        let (partials, log) = with_gradient_partials(p);
        (partials, 0.0, log)
    }

    /// Adds every guarded pair's centre term ∂F/∂c(μ) · ∂c/∂q(μ) to its ∂F/∂μ row (∂ln F where
    /// the row is in log form, as its partials).
    pub(super) fn center_gradients(&self, out: &mut Evaluation, sc: &Scratch) {
        let z = self.sizes();
        for (i, &d) in sc.center_partials.iter().enumerate() {
            if d == 0.0 {
                continue;
            }
            let row = (z.nr + z.nw + z.nwall + i) * z.nd;
            let grad = &sc.center_grad[i * z.nd..(i + 1) * z.nd];
            for (g, dc) in out.grad_mu[row..row + z.nd].iter_mut().zip(grad) {
                *g += d * dc;
            }
        }
    }
}

#[cfg(test)]
#[path = "guard_tests.rs"]
mod tests;
