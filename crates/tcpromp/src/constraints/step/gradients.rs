//! Pass 2 of the step evaluation: the gradients of the active Cartesian constraints from the
//! values, witnesses and partials the value passes stored (`passes.rs`).

use super::*;

impl Sizes {
    /// The Cartesian index of repeller pair `i` (after the waypoints and walls).
    fn pair(&self, i: usize) -> usize {
        self.nw + self.nwall + i
    }

    /// Where Cartesian constraint `c`'s gradient row starts (after the `nr` joint-range rows).
    fn row(&self, c: usize) -> usize {
        (self.nr + c) * self.nd
    }

    /// Repeller pair `i`'s Cartesian index, partials and mean E when its gradient can be
    /// non-zero ([`active`]), else `None`.
    fn active_pair(&self, i: usize, sc: &Scratch) -> Option<(usize, MomentProbability, f64)> {
        let c = self.pair(i);
        let pr = sc.partials[c];
        active(&pr).then(|| (c, pr, sc.moments[c].0))
    }
}

/// A point's factor in every gradient term of a constraint, w_s (∂F/∂E + 2 ∂F/∂V (c_s − E)),
/// from its weight `w`, the constraint's partials `pr`, its value `c` there and its mean `e`.
#[inline(always)]
fn chain_factor(w: f64, pr: &MomentProbability, c: f64, e: f64) -> f64 {
    w * (pr.d_mean + 2.0 * pr.d_var * (c - e))
}

/// One constraint's accumulators, ∂F/∂μ then ∂F/∂log σ, `nd` each, zeroed.
fn zeroed_accumulators(acc: &mut [f64], nd: usize) -> (&mut [f64], &mut [f64]) {
    let (gm, gl) = acc.split_at_mut(nd);
    let gl = &mut gl[..nd];
    gm.fill(0.0);
    gl.fill(0.0);
    (gm, gl)
}

impl StepConstraints {
    /// What every gradient pass reads: the sizes, the points' weights and the dofs' σ.
    fn gradient_inputs<'a>(&'a self, sigma: &'a [f64]) -> (Sizes, &'a [f64], &'a [f64]) {
        let z = self.sizes();
        (z, &self.points.weights[..z.np], &sigma[..z.nd])
    }

    /// Gradients of the active waypoints and walls.
    #[inline(never)]
    pub(super) fn point_gradients(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let (z, weights, sigma) = self.gradient_inputs(sigma);
        let (nd, np, nw) = (z.nd, z.np, z.nw);
        let mut jac_frame = usize::MAX;
        for c in 0..nw + z.nwall {
            let pr = sc.partials[c];
            if !active(&pr) {
                continue;
            }
            let frame = if c < nw {
                self.waypoints[c].frame
            } else {
                self.walls[c - nw].frame
            };
            if frame != jac_frame {
                // The frame origin's Jacobian columns at every point, shared by every
                // constraint on that frame.
                sc.point_jac.resize(np * nd, Vector3::zeros());
                for (kin, cols) in sc.kins[..np].iter().zip(sc.point_jac.chunks_exact_mut(nd)) {
                    let p = kin.frames[frame].translation.vector;
                    kin.point_jacobian_into(frame, &p, cols);
                }
                if nd <= LANES {
                    sc.jac_lanes.resize(np, JacobianLanes::default());
                    for (s, (l, cols)) in sc
                        .jac_lanes
                        .iter_mut()
                        .zip(sc.point_jac.chunks_exact(nd))
                        .enumerate()
                    {
                        *l = JacobianLanes::default();
                        for (k, col) in cols.iter().enumerate() {
                            for x in 0..3 {
                                l.col[x][k] = col[x];
                            }
                        }
                        l.u[..nd].copy_from_slice(self.points.offset(s));
                    }
                }
                jac_frame = frame;
            }
            let (e, _) = sc.moments[c];
            let vals = &sc.values[c * np..(c + 1) * np];
            let row = z.row(c);
            let dir_at = |s: usize| {
                if c < nw {
                    let w = &self.waypoints[c];
                    2.0 * (sc.kins[s].frames[w.frame].translation.vector - w.target)
                } else {
                    self.walls[c - nw].wall.normal
                }
            };
            if nd <= LANES {
                // Every dof at once: the same operations per dof, the same point order.
                let mut sigma_lanes = [0.0; LANES];
                sigma_lanes[..nd].copy_from_slice(sigma);
                let (mut gm, mut gl) = ([0.0; LANES], [0.0; LANES]);
                for (s, l) in sc.jac_lanes[..np].iter().enumerate() {
                    let dir = dir_at(s);
                    let a = chain_factor(weights[s], &pr, vals[s], e);
                    let g = directional_lanes(l, &[dir.x, dir.y, dir.z], a);
                    for k in 0..LANES {
                        gm[k] += g[k];
                        gl[k] += g[k] * l.u[k] * sigma_lanes[k];
                    }
                }
                store_row(out, row, &gm[..nd], &gl[..nd]);
                continue;
            }
            let (gm, gl) = zeroed_accumulators(&mut sc.acc, nd);
            for s in 0..np {
                let dir = dir_at(s);
                let a = chain_factor(weights[s], &pr, vals[s], e);
                let u = &self.points.offset(s)[..nd];
                let jac = &sc.point_jac[s * nd..(s + 1) * nd];
                for k in 0..nd {
                    let g = a * dir.dot(&jac[k]);
                    gm[k] += g;
                    gl[k] += g * u[k] * sigma[k];
                }
            }
            store_row(out, row, gm, gl);
        }
    }

    /// Gradients of the active repellers from the stored witnesses.
    #[inline(never)]
    pub(super) fn pairs_by_witness(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let (z, weights, sigma) = self.gradient_inputs(sigma);
        let (nd, np, n_pairs) = (z.nd, z.np, z.n_pairs);
        // ∂c/∂q_k = nᵀ (a_k × (p − o_k)) = a_k · (p × n) + (o_k × a_k) · n for a revolute
        // dof (a_k axis, o_k origin), nᵀ a_k for a prismatic one, 0 for dofs after the
        // witness's frame: one cross product per pair instead of one per dof.
        sc.origin_x_axis.resize(np * nd, Vector3::zeros());
        for (kin, oxa) in sc.kins[..np]
            .iter()
            .zip(sc.origin_x_axis.chunks_exact_mut(nd))
        {
            for ((x, o), a) in oxa.iter_mut().zip(&kin.origins).zip(&kin.axes) {
                *x = o.cross(a);
            }
        }
        // The same by lane, at the points a periodic pair reads.
        let max_period = self.pair_period.iter().copied().max().unwrap_or(0);
        sc.dof_lanes.resize(max_period, DofLanes::default());
        for (s, (d, oxa)) in sc
            .dof_lanes
            .iter_mut()
            .zip(sc.origin_x_axis.chunks_exact(nd))
            .enumerate()
        {
            let axes = &sc.kins[s].axes;
            let u = self.points.offset(s);
            for k in 0..nd {
                for c in 0..3 {
                    d.axis[c][k] = axes[k][c];
                    d.oxa[c][k] = oxa[k][c];
                }
                d.u[k] = u[k];
            }
        }
        let dof_frames = &self.template.dof_frames[..nd];
        let prismatic = &self.template.prismatic[..nd];
        let prefix_revolute =
            !prismatic.contains(&true) && dof_frames.windows(2).all(|f| f[0] <= f[1]);
        for i in 0..n_pairs {
            let Some((c, pr, e)) = z.active_pair(i, sc) else {
                continue;
            };
            let period = self.pair_period.get(i).copied().unwrap_or(0);
            if period > 0 {
                let row = z.row(c);
                let (gm, gl) = periodic_pair_gradient(
                    PairTerms {
                        i,
                        c,
                        n_pairs,
                        period,
                        a_mean: pr.d_mean,
                        a_var: 2.0 * pr.d_var,
                        e,
                        dof_frames,
                        sigma,
                        points: &self.points,
                    },
                    weights,
                    sc,
                );
                store_row(out, row, &gm[..nd], &gl[..nd]);
                continue;
            }
            let (gm, gl) = zeroed_accumulators(&mut sc.acc, nd);
            let vals = &sc.values[c * np..(c + 1) * np];
            sc.terms.resize(np * nd, (0.0, 0.0));
            for s in 0..np {
                let w = sc.witnesses[s * n_pairs + i];
                // Sorted dof frames: the dofs moving the witness's frame are a prefix.
                let prefix = prefix_revolute.then(|| dof_frames.partition_point(|&f| f <= w.frame));
                if let Some(nk) = prefix {
                    let rep = self.pair_reps.get(i * np + s).copied().unwrap_or(s);
                    if rep != s && weights[rep].to_bits() == weights[s].to_bits() {
                        // Same witness, value, weight, and (on these dofs) axes, origins and
                        // offsets as at `rep`: the same terms, added again in point order.
                        for k in 0..nk {
                            let (tm, tl) = sc.terms[rep * nd + k];
                            gm[k] += tm;
                            gl[k] += tl;
                        }
                        continue;
                    }
                }
                let pxn = w.point.cross(&w.normal);
                let a = chain_factor(weights[s], &pr, vals[s], e);
                let u = &self.points.offset(s)[..nd];
                let axes = &sc.kins[s].axes[..nd];
                let oxa = &sc.origin_x_axis[s * nd..(s + 1) * nd];
                if let Some(nk) = prefix {
                    let terms = &mut sc.terms[s * nd..(s + 1) * nd];
                    for k in 0..nk {
                        let g = a * (axes[k].dot(&pxn) + oxa[k].dot(&w.normal));
                        let l = g * u[k] * sigma[k];
                        terms[k] = (g, l);
                        gm[k] += g;
                        gl[k] += l;
                    }
                    continue;
                }
                for k in 0..nd {
                    if dof_frames[k] > w.frame {
                        continue;
                    }
                    let dc = if prismatic[k] {
                        w.normal.dot(&axes[k])
                    } else {
                        axes[k].dot(&pxn) + oxa[k].dot(&w.normal)
                    };
                    let g = a * dc;
                    gm[k] += g;
                    gl[k] += g * u[k] * sigma[k];
                }
            }
            store_row(out, z.row(c), gm, gl);
        }
    }

    /// Gradients of the active repellers from the clearance model's own gradients.
    #[inline(never)]
    pub(super) fn pairs_by_model(&self, sigma: &[f64], out: &mut Evaluation, sc: &mut Scratch) {
        let (z, weights, sigma) = self.gradient_inputs(sigma);
        let (nd, np, n_pairs) = (z.nd, z.np, z.n_pairs);
        let r = self
            .repellers
            .as_ref()
            .expect("pairs exist only with repellers");
        sc.clearance_grad.resize(n_pairs * nd, 0.0);
        for (s, (kin, w_s)) in sc.kins[..np].iter().zip(weights).enumerate() {
            let u = self.points.offset(s);
            r.clearances(kin, &mut sc.clearance, Some(&mut sc.clearance_grad));
            for i in 0..n_pairs {
                let Some((c, pr, e)) = z.active_pair(i, sc) else {
                    continue;
                };
                let a = chain_factor(*w_s, &pr, sc.values[c * np + s], e);
                let row = z.row(c);
                for k in 0..nd {
                    let g = a * sc.clearance_grad[i * nd + k];
                    out.grad_mu[row + k] += g;
                    out.grad_log_sigma[row + k] += g * u[k] * sigma[k];
                }
            }
        }
    }
}
