//! The ProMP itself: fitting by ridge regression, per-step marginals, sampling, conditioning.
//! The fit lives in `model/fit.rs`, the constructors' checks in `model/validate.rs`.
//!
//! | symbol | code | meaning |
//! |---|---|---|
//! | Φ | `Basis::matrix` | n_steps × K basis matrix, row t = ψ(z_t)ᵀ |
//! | λ | `FitOptions::ridge` | ridge coefficient of the per-trajectory regression |
//! | ε | `FitOptions::cov_regularization` | added to the diagonal of Σ_w (rad²) |
//! | μ_w, Σ_w | `w_mean`, `w_cov` | Gaussian over the dof-major weights, length D·K |
//! | Σ_n | `noise_var` | observation noise, diagonal (rad²) |
//! | μ_t, Σ_t, σ_t | [`StepMarginal`] `mu`, `cov`, `sigma` | per-step Gaussian of q |

use super::basis::{Basis, phase};
use crate::{Error, Result};
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use rand_distr::StandardNormal;

mod fit;
mod validate;

pub use fit::{DEFAULT_COV_REGULARIZATION, DEFAULT_NOISE_FLOOR, DEFAULT_RIDGE, FitOptions};
pub use validate::MAX_N_WEIGHTS;
use validate::{ensure_n_weights_bounded, validate_factor, validate_parts};

/// The Gaussian of one step: μ_t = Ψ_tᵀ μ_w, Σ_t = Ψ_tᵀ Σ_w Ψ_t + Σ_n, σ_t = √diag Σ_t.
#[derive(Debug, Clone, PartialEq)]
pub struct StepMarginal {
    /// Phase z of the step.
    pub phase: f64,
    /// μ_t (rad), length n_dofs.
    pub mu: Vec<f64>,
    /// Σ_t (rad²), n_dofs × n_dofs.
    pub cov: DMatrix<f64>,
    /// σ_t (rad), length n_dofs.
    pub sigma: Vec<f64>,
}

/// The per-step marginals of a ProMP at T steps with their phases and full covariances Σ_t;
/// rows are steps. (Algorithm 1 works on [`crate::optimize::Marginals`], the μ/σ matrices
/// without Σ_t, built by [`crate::optimize::promp::initial_marginals`].)
#[derive(Debug, Clone, PartialEq)]
pub struct FullMarginals {
    /// Phase zₜ of every step.
    pub phase: Vec<f64>,
    /// μ_t per step (rad), `n_steps × n_dofs`.
    pub mu: Vec<Vec<f64>>,
    /// σ_t per step (rad), `n_steps × n_dofs`.
    pub sigma: Vec<Vec<f64>>,
    /// Σ_t per step (rad²).
    pub cov: Vec<DMatrix<f64>>,
}

impl FullMarginals {
    /// Number of steps.
    pub fn n_steps(&self) -> usize {
        self.phase.len()
    }
}

/// A joint-space ProMP (paper §2.1.2, Eq. (1); method.md §4): q(z) = Ψ(z)ᵀ w + ε_n with
/// w ~ N(μ_w, Σ_w), weights dof-major (w = [w_dof0 (K), w_dof1 (K), …]).
#[derive(Debug, Clone, PartialEq)]
pub struct ProMp {
    basis: Basis,
    dof_names: Vec<String>,
    n_steps: usize,
    w_mean: DVector<f64>,
    w_cov: DMatrix<f64>,
    /// Lower-triangular L with L Lᵀ = Σ_w (positive diagonal); sampling and every later
    /// factorisation use it, so Σ_w is never factorised twice.
    w_cov_factor: DMatrix<f64>,
    noise_var: Vec<f64>,
    n_demos: usize,
}

impl ProMp {
    /// A ProMP from its parts and its weight covariance Σ_w, validated.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`] for inconsistent sizes, [`Error::NotFinite`] for NaN/∞,
    /// [`Error::InvalidInput`] for an asymmetric covariance or a negative noise variance,
    /// [`Error::NotPositiveDefinite`] when Σ_w has no Cholesky factor.
    pub fn new(parts: ProMpParts, w_cov: DMatrix<f64>) -> Result<Self> {
        parts.validate(&w_cov)?;
        let w_cov = symmetrised(w_cov)?;
        let Some(chol) = w_cov.clone().cholesky() else {
            return Err(Error::NotPositiveDefinite {
                what: "w_cov".into(),
                reason: "it has no Cholesky factor; fit with a larger cov_regularization".into(),
            });
        };
        Ok(parts.assemble(w_cov, chol.unpack()))
    }

    /// A ProMP from its parts and a Cholesky factor L of its weight covariance (Σ_w = L Lᵀ),
    /// validated without factorising Σ_w: positive definite by construction, however badly
    /// conditioned (the refit of Algorithm 1 and ref. \[22\] produce their covariances this way).
    ///
    /// # Errors
    /// As [`ProMp::new`] for the parts; [`Error::InvalidInput`] when L is not lower-triangular,
    /// [`Error::NotPositiveDefinite`] when a diagonal entry of L is not > 0.
    pub fn from_factor(parts: ProMpParts, w_cov_factor: DMatrix<f64>) -> Result<Self> {
        parts.validate(&w_cov_factor)?;
        validate_factor(&w_cov_factor)?;
        let w_cov = &w_cov_factor * w_cov_factor.transpose();
        let w_cov = (&w_cov + w_cov.transpose()) * 0.5;
        Ok(parts.assemble(w_cov, w_cov_factor))
    }

    /// This ProMP's parts (everything but Σ_w), e.g. to build the same ProMP with other weights:
    /// `ProMp::from_factor(ProMpParts { w_mean, ..promp.parts() }, factor)`.
    pub fn parts(&self) -> ProMpParts {
        ProMpParts {
            basis: self.basis.clone(),
            dof_names: self.dof_names.clone(),
            n_steps: self.n_steps,
            w_mean: self.w_mean.clone(),
            noise_var: self.noise_var.clone(),
            n_demos: self.n_demos,
        }
    }

    /// This ProMP (built [`ProMp::from_factor`]) with Σ_w as stored in a file next to its factor,
    /// kept as given (so save → load is exact) after checking that it is symmetric and equals
    /// L Lᵀ to 10⁻⁹ of its largest entry.
    pub(crate) fn with_stored_cov(self, w_cov: DMatrix<f64>) -> Result<Self> {
        let (basis, names, noise) = (&self.basis, &self.dof_names, &self.noise_var);
        validate_parts(basis, names, self.n_steps, &self.w_mean, &w_cov, noise)?;
        let w_cov = symmetrised(w_cov)?;
        let scale = w_cov.amax().max(f64::MIN_POSITIVE);
        let diff = (&self.w_cov - &w_cov).amax();
        if diff > 1e-9 * scale {
            return Err(Error::invalid(
                "w_cov",
                format!("differs from the factor's L Lᵀ by {diff:e}; remove one of them"),
            ));
        }
        Ok(ProMp { w_cov, ..self })
    }

    /// The basis.
    pub fn basis(&self) -> &Basis {
        &self.basis
    }
    /// Number of joints D.
    pub fn n_dofs(&self) -> usize {
        self.dof_names.len()
    }
    /// Number of basis functions K per joint.
    pub fn n_basis(&self) -> usize {
        self.basis.n_basis
    }
    /// Default number of steps T of the marginals.
    pub fn n_steps(&self) -> usize {
        self.n_steps
    }
    /// Joint names.
    pub fn dof_names(&self) -> &[String] {
        &self.dof_names
    }
    /// μ_w (dof-major, length D·K).
    pub fn w_mean(&self) -> &DVector<f64> {
        &self.w_mean
    }
    /// Σ_w ((D·K) × (D·K)).
    pub fn w_cov(&self) -> &DMatrix<f64> {
        &self.w_cov
    }
    /// The lower-triangular Cholesky factor L of Σ_w (L Lᵀ = Σ_w, positive diagonal).
    pub fn w_cov_factor(&self) -> &DMatrix<f64> {
        &self.w_cov_factor
    }
    /// Diagonal of Σ_n (rad²), length D.
    pub fn noise_var(&self) -> &[f64] {
        &self.noise_var
    }
    /// Number of demonstrations it was fitted to (0 when unknown).
    pub fn n_demos(&self) -> usize {
        self.n_demos
    }

    /// Ψ(z): the (D·K) × D block-diagonal basis matrix, column d holding ψ(z) in rows d·K….
    pub fn psi(&self, z: f64) -> DMatrix<f64> {
        let k = self.n_basis();
        let psi = self.basis.values(z);
        let mut m = DMatrix::zeros(self.n_dofs() * k, self.n_dofs());
        for d in 0..self.n_dofs() {
            for (j, v) in psi.iter().enumerate() {
                m[(d * k + j, d)] = *v;
            }
        }
        m
    }

    /// The Gaussian of the step at phase `z` (paper Eq. (1)).
    pub fn marginal(&self, z: f64) -> StepMarginal {
        let k = self.n_basis();
        let nd = self.n_dofs();
        let psi = DVector::from_vec(self.basis.values(z));
        let mu: Vec<f64> = (0..nd)
            .map(|d| psi.dot(&self.w_mean.rows(d * k, k)))
            .collect();
        let mut cov = DMatrix::zeros(nd, nd);
        for i in 0..nd {
            let block_row = self.w_cov.rows(i * k, k);
            // r = ψᵀ Σ_w[i-block, :] (length D·K), then Σ_t[i][j] = r[j-block] · ψ.
            let r = block_row.tr_mul(&psi); // (D·K) × 1
            for j in i..nd {
                let v = r.rows(j * k, k).dot(&psi);
                cov[(i, j)] = v;
                cov[(j, i)] = v;
            }
            cov[(i, i)] += self.noise_var[i];
        }
        let sigma = (0..nd).map(|d| cov[(d, d)].max(0.0).sqrt()).collect();
        StepMarginal {
            phase: z,
            mu,
            cov,
            sigma,
        }
    }

    /// Marginals at the ProMP's own T steps.
    pub fn marginals(&self) -> FullMarginals {
        self.marginals_at(self.n_steps)
    }

    /// Marginals at `n_steps` equally spaced phases zₜ = t/(n_steps−1).
    pub fn marginals_at(&self, n_steps: usize) -> FullMarginals {
        let mut m = FullMarginals {
            phase: Vec::with_capacity(n_steps),
            mu: Vec::with_capacity(n_steps),
            sigma: Vec::with_capacity(n_steps),
            cov: Vec::with_capacity(n_steps),
        };
        for t in 0..n_steps {
            let s = self.marginal(phase(t, n_steps));
            m.phase.push(s.phase);
            m.mu.push(s.mu);
            m.sigma.push(s.sigma);
            m.cov.push(s.cov);
        }
        m
    }

    /// The trajectory of given weights at `n_steps` steps (`n_steps × n_dofs`), without noise.
    ///
    /// # Panics
    /// When `w.len() != n_dofs · n_basis` (a programming error).
    pub fn trajectory(&self, w: &DVector<f64>, n_steps: usize) -> DMatrix<f64> {
        let k = self.n_basis();
        assert_eq!(
            w.len(),
            self.n_dofs() * k,
            "weight vector has the wrong length"
        );
        let phi = self.basis.matrix(n_steps);
        let mut q = DMatrix::zeros(n_steps, self.n_dofs());
        for d in 0..self.n_dofs() {
            q.column_mut(d).copy_from(&(&phi * w.rows(d * k, k)));
        }
        q
    }

    /// `n` weight vectors drawn from N(μ_w, Σ_w) with a seeded generator.
    pub fn sample_weights<R: Rng + ?Sized>(&self, n: usize, rng: &mut R) -> Vec<DVector<f64>> {
        let root = &self.w_cov_factor;
        let n_w = self.w_mean.len();
        (0..n)
            .map(|_| {
                let z = DVector::from_iterator(n_w, (0..n_w).map(|_| rng.sample(StandardNormal)));
                &self.w_mean + root * z
            })
            .collect()
    }

    /// `n` trajectories (`n_steps × n_dofs`, no observation noise) from sampled weights.
    pub fn sample_trajectories<R: Rng + ?Sized>(
        &self,
        n: usize,
        n_steps: usize,
        rng: &mut R,
    ) -> Vec<DMatrix<f64>> {
        self.sample_weights(n, rng)
            .iter()
            .map(|w| self.trajectory(w, n_steps))
            .collect()
    }

    /// Conditions on a joint via-point q* observed at phase `z` with per-joint standard deviation
    /// `q_std` (Gaussian conditioning, Paraschos et al. 2013):
    /// S = Σ_y + Ψᵀ Σ_w Ψ, G = Σ_w Ψ S⁻¹, μ_w' = μ_w + G (q* − Ψᵀ μ_w), Σ_w' = Σ_w − G Ψᵀ Σ_w.
    ///
    /// `q_std = 0` (an exact via-point) leaves Σ_w' singular in D directions; then the smallest
    /// jitter δ I (δ = 1e-12 · mean diagonal, grown ×10 until the Cholesky factor exists) is
    /// added, so the result is a valid ProMP whose variance at `z` is at most ≈ δ.
    ///
    /// # Errors
    /// [`Error::DimensionMismatch`], [`Error::NotFinite`], or [`Error::InvalidInput`] for a
    /// negative `q_std`.
    pub fn condition(&self, z: f64, q: &[f64], q_std: &[f64]) -> Result<ProMp> {
        let nd = self.n_dofs();
        for (what, v) in [("via-point q", q), ("via-point q_std", q_std)] {
            if v.len() != nd {
                return Err(Error::DimensionMismatch {
                    what: what.into(),
                    expected: nd,
                    found: v.len(),
                });
            }
            crate::error::ensure_finite(what, v)?;
        }
        if !z.is_finite() {
            return Err(Error::NotFinite {
                what: "via-point phase".into(),
                location: "z".into(),
            });
        }
        if let Some(i) = q_std.iter().position(|s| *s < 0.0) {
            return Err(Error::invalid(
                "via-point q_std",
                format!("entry {i} is negative"),
            ));
        }
        let psi = self.psi(z);
        let l = &self.w_cov * &psi; // Σ_w Ψ, (D·K) × D
        let mut s = psi.tr_mul(&l);
        for d in 0..nd {
            s[(d, d)] += q_std[d] * q_std[d];
        }
        let s = (&s + s.transpose()) * 0.5;
        let chol = s.cholesky().ok_or_else(|| Error::NotPositiveDefinite {
            what: "via-point innovation covariance".into(),
            reason: "Ψᵀ Σ_w Ψ + Σ_y is singular; give q_std > 0".into(),
        })?;
        let innovation = DVector::from_column_slice(q) - psi.tr_mul(&self.w_mean);
        let gain_t = chol.solve(&l.transpose()); // S⁻¹ (Σ_w Ψ)ᵀ = Gᵀ, D × (D·K)
        let w_mean = &self.w_mean + gain_t.tr_mul(&innovation);
        let mut w_cov = &self.w_cov - l * gain_t;
        w_cov = (&w_cov + w_cov.transpose()) * 0.5;
        let n_w = w_cov.nrows();
        let mut jitter = 1e-12 * w_cov.trace().abs().max(f64::MIN_POSITIVE) / n_w as f64;
        for _ in 0..30 {
            if w_cov.clone().cholesky().is_some() {
                break;
            }
            for j in 0..n_w {
                w_cov[(j, j)] += jitter;
            }
            jitter *= 10.0;
        }
        ProMp::new(
            ProMpParts {
                w_mean,
                ..self.parts()
            },
            w_cov,
        )
    }
}

/// Everything of a ProMP but its weight covariance Σ_w (and Σ_w's factor): what
/// [`ProMp::new`] and [`ProMp::from_factor`] take beside Σ_w or L.
#[derive(Debug, Clone, PartialEq)]
pub struct ProMpParts {
    /// The basis functions.
    pub basis: Basis,
    /// Joint names, length D.
    pub dof_names: Vec<String>,
    /// The number of steps T its marginals are taken at by default (the resampled
    /// demonstrations' length).
    pub n_steps: usize,
    /// μ_w (dof-major, length D·K).
    pub w_mean: DVector<f64>,
    /// Diagonal of Σ_n (rad²), length D.
    pub noise_var: Vec<f64>,
    /// Number of demonstrations it was fitted to (informational, 0 when unknown).
    pub n_demos: usize,
}

impl ProMpParts {
    /// Validates the parts against `cov` (Σ_w or its factor: the sizes, finite values).
    fn validate(&self, cov: &DMatrix<f64>) -> Result<()> {
        let (basis, names, noise) = (&self.basis, &self.dof_names, &self.noise_var);
        validate_parts(basis, names, self.n_steps, &self.w_mean, cov, noise)
    }

    fn assemble(self, w_cov: DMatrix<f64>, w_cov_factor: DMatrix<f64>) -> ProMp {
        ProMp {
            basis: self.basis,
            dof_names: self.dof_names,
            n_steps: self.n_steps,
            w_mean: self.w_mean,
            w_cov,
            w_cov_factor,
            noise_var: self.noise_var,
            n_demos: self.n_demos,
        }
    }
}

/// `w_cov` made exactly symmetric, after checking it is so to 10⁻⁹ of its largest entry.
fn symmetrised(w_cov: DMatrix<f64>) -> Result<DMatrix<f64>> {
    let scale = w_cov.amax().max(f64::MIN_POSITIVE);
    let asym = (&w_cov - w_cov.transpose()).amax();
    if asym > 1e-9 * scale {
        return Err(Error::invalid(
            "w_cov",
            format!("not symmetric (largest |Σ_ij − Σ_ji| = {asym:e})"),
        ));
    }
    Ok((&w_cov + w_cov.transpose()) * 0.5)
}
