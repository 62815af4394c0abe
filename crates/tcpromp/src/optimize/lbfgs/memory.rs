//! The L-BFGS state kept between calls ([`LbfgsMemory`]: the curvature pairs and the diagonal
//! initial inverse Hessian) and the scratch of one minimisation ([`LbfgsWorkspace`]), both reusable
//! without heap allocation once they have reached their working size.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | (s, y, 1/sᵀy) | `pairs` | the curvature pairs, oldest first |
//! | D | `inv_diag` | the diagonal initial inverse Hessian |
//! | — | `spare` | vectors of dropped pairs, reused by the next pairs (not part of the model) |

use super::two_loop;
use std::collections::VecDeque;

/// Pairs up to this many use a stack buffer in [`LbfgsMemory::apply_inverse`].
const STACK_PAIRS: usize = 32;

/// The curvature pairs (s, y, 1/sᵀy) of L-BFGS, kept between calls so that a sequence of
/// closely related problems (Algorithm 1's rounds, whose multipliers change by a few per cent)
/// starts with a good inverse-Hessian model instead of a steepest-descent step.
///
/// The memory may also hold a diagonal initial inverse Hessian D ([`LbfgsMemory::preconditioned`]):
/// the two-loop recursion then starts from H⁰ = γ·D (γ = sᵀy / yᵀDy of the newest pair, 1 without
/// pairs) instead of γ·I, a steepest-descent restart goes along −D∇f, and the gradient test of
/// [`super::LbfgsOptions::grad_tol`] measures ‖D^½ ∇f‖∞, the gradient in the coordinates where
/// H⁰ = I.
///
/// A dropped pair's vectors are kept and reused by the next pair pushed ([`LbfgsMemory::reset`],
/// [`LbfgsMemory::copy_from`] reuse them too), so a memory in steady use does not allocate.
#[derive(Debug, Default)]
pub struct LbfgsMemory {
    pub(super) pairs: VecDeque<(Vec<f64>, Vec<f64>, f64)>,
    pub(super) inv_diag: Option<Vec<f64>>,
    spare: Vec<(Vec<f64>, Vec<f64>)>,
}

impl Clone for LbfgsMemory {
    /// The pairs and D (the spare vectors are not part of the model and are not cloned).
    fn clone(&self) -> Self {
        Self {
            pairs: self.pairs.clone(),
            inv_diag: self.inv_diag.clone(),
            spare: Vec::new(),
        }
    }
}

impl LbfgsMemory {
    /// An empty memory whose initial inverse Hessian is `diag(inv_diag)` (entries > 0), e.g. the
    /// inverse of the known part of the Hessian.
    pub fn preconditioned(inv_diag: Vec<f64>) -> Self {
        Self {
            pairs: VecDeque::new(),
            inv_diag: Some(inv_diag),
            spare: Vec::new(),
        }
    }

    /// Number of curvature pairs held.
    pub fn len(&self) -> usize {
        self.pairs.len()
    }

    /// True when no curvature pair is held.
    pub fn is_empty(&self) -> bool {
        self.pairs.is_empty()
    }

    /// The diagonal initial inverse Hessian, when set.
    pub fn inverse_diagonal(&self) -> Option<&[f64]> {
        self.inv_diag.as_deref()
    }

    /// Empties the memory and sets its initial inverse Hessian to `diag(inv_diag)` (`None`: the
    /// identity), reusing the buffers it holds: the same model as
    /// [`LbfgsMemory::preconditioned`] / [`LbfgsMemory::default`] without allocating.
    pub fn reset(&mut self, inv_diag: Option<&[f64]>) {
        self.clear_pairs();
        match (inv_diag, &mut self.inv_diag) {
            (Some(h), Some(own)) => {
                own.clear();
                own.extend_from_slice(h);
            }
            (Some(h), own) => *own = Some(h.to_vec()),
            (None, own) => *own = None,
        }
    }

    /// Makes this memory the same model as `other` (its pairs and D), reusing its own buffers.
    pub fn copy_from(&mut self, other: &LbfgsMemory) {
        self.reset(other.inv_diag.as_deref());
        for (s, y, rho) in &other.pairs {
            let (mut s2, mut y2) = self.spare.pop().unwrap_or_default();
            s2.clear();
            s2.extend_from_slice(s);
            y2.clear();
            y2.extend_from_slice(y);
            self.pairs.push_back((s2, y2, *rho));
        }
    }

    /// Drops every pair (their vectors are kept for reuse).
    pub(super) fn clear_pairs(&mut self) {
        while let Some((s, y, _)) = self.pairs.pop_front() {
            self.spare.push((s, y));
        }
    }

    /// Appends the pair (s, y, ρ) after dropping the oldest pairs so that at most `max` remain
    /// (`max` ≥ 1).
    pub(super) fn push_pair(&mut self, s: &[f64], y: &[f64], rho: f64, max: usize) {
        while self.pairs.len() >= max {
            if let Some((s, y, _)) = self.pairs.pop_front() {
                self.spare.push((s, y));
            }
        }
        let (mut s2, mut y2) = self.spare.pop().unwrap_or_default();
        s2.clear();
        s2.extend_from_slice(s);
        y2.clear();
        y2.extend_from_slice(y);
        self.pairs.push_back((s2, y2, rho));
    }

    /// out = H v, with H the current inverse-Hessian model (two-loop recursion over the pairs,
    /// from H⁰ = γ·D). Without pairs and without D, H = I.
    ///
    /// # Panics
    /// When `v` and `out` differ in length from the stored pairs or D.
    pub fn apply_inverse(&self, v: &[f64], out: &mut [f64]) {
        out.copy_from_slice(v);
        let k = self.pairs.len().max(1);
        if k <= STACK_PAIRS {
            let mut scratch = [0.0; STACK_PAIRS];
            two_loop(
                &self.pairs,
                self.inv_diag.as_deref(),
                out,
                &mut scratch[..k],
                1.0,
            );
        } else {
            let mut scratch = vec![0.0; k];
            two_loop(
                &self.pairs,
                self.inv_diag.as_deref(),
                out,
                &mut scratch,
                1.0,
            );
        }
    }
}

/// The scratch vectors of one minimisation ([`super::minimize_warm_in`]): kept by the caller
/// and reused, so that a sequence of minimisations (Algorithm 1's rounds and steps) does not
/// allocate. The point found is [`LbfgsWorkspace::x`].
#[derive(Debug, Clone, Default)]
pub struct LbfgsWorkspace {
    pub(super) x: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) d: Vec<f64>,
    pub(super) alpha_buf: Vec<f64>,
    pub(super) x_new: Vec<f64>,
    pub(super) g_new: Vec<f64>,
    pub(super) s: Vec<f64>,
    pub(super) y: Vec<f64>,
}

impl LbfgsWorkspace {
    /// The point the last [`super::minimize_warm_in`] ended at.
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// A workspace whose point is `x` (the other buffers empty).
    pub(crate) fn with_x(x: Vec<f64>) -> Self {
        Self {
            x,
            ..Self::default()
        }
    }

    /// Sizes every vector for dimension `n` and `pairs` curvature pairs (contents unspecified).
    pub(super) fn prepare(&mut self, n: usize, pairs: usize) {
        for v in [
            &mut self.x,
            &mut self.g,
            &mut self.d,
            &mut self.x_new,
            &mut self.g_new,
            &mut self.s,
            &mut self.y,
        ] {
            v.clear();
            v.resize(n, 0.0);
        }
        self.alpha_buf.clear();
        self.alpha_buf.resize(pairs, 0.0);
    }
}
