//! Named tolerances of the probabilistic core, in one place (statrs' `prec.rs` style).
//!
//! Each constant says what it bounds and why it has that size. Tests use them; no test tunes its
//! own number.

/// Relative agreement of Φ, φ and the Gamma CDF/pdf with the 20-digit mpmath reference values.
/// The double-precision evaluation is good to a few ulps in the bulk; erfc and the gamma series
/// lose a little in the far tails (statrs' erfc is good to ~5e-11 relative at Φ(−10) ≈ 7.6e-24),
/// hence 1e-10 rather than 1e-15.
pub const CDF_REFERENCE_REL: f64 = 1e-10;

/// Absolute agreement of 1 − F with the reference survival function (1 − F cancels).
pub const CDF_REFERENCE_ABS: f64 = 1e-14;

/// ∂P/∂k against mpmath and the Gauss–Legendre quadrature oracle: absolute part.
pub const GAMMA_SHAPE_DERIVATIVE_ABS: f64 = 1e-15;

/// ∂P/∂k against mpmath and the quadrature oracle: relative part (large shapes lose
/// log10(√k) digits to cancellation in the series, so 1e-9 rather than 1e-13).
pub const GAMMA_SHAPE_DERIVATIVE_REL: f64 = 1e-9;

/// CDF derivatives against central differences of statrs' values with relative step 1e-5
/// (truncation ~1e-10 relative, round-off ~1e-16/1e-5): absolute part.
pub const GAMMA_FD_ABS: f64 = 1e-8;

/// CDF derivatives against central differences: relative part.
pub const GAMMA_FD_REL: f64 = 1e-6;

/// Relative step of the central differences that check every constraint gradient.
pub const CONSTRAINT_FD_STEP: f64 = 1e-6;

/// Agreement of a constraint gradient with central differences: absolute part. The probability
/// is O(1) and the step is 1e-6, so round-off is ~1e-10; 1e-6 leaves room for curvature.
pub const CONSTRAINT_FD_ABS: f64 = 1e-6;

/// Agreement of a constraint gradient with central differences: relative part.
pub const CONSTRAINT_FD_REL: f64 = 1e-4;

/// A fitted ProMP's per-step mean against the generating ProMP's, in standard deviations of the
/// mean estimate's sampling error (σ/√N) — a 5σ bound cannot fail by luck at a fixed seed and is
/// still tight enough to catch a wrong fit.
pub const PROMP_RECOVERY_SIGMAS: f64 = 5.0;

/// Agreement of the step constraints' values-only probabilities with the reference's values-only
/// path. Both compute the same clearances, but the reference moves the capsules into the world
/// with a rotation matrix and the fast path (like every gradient evaluation) with the
/// quaternion, so the clearances differ by rounding (~1e-16 m); F = Φ((E − margin)/√V) with
/// √V ≥ 1e-4 m in the tests amplifies that to ≲ 1e-12.
pub const VALUES_ONLY_ROUNDING: f64 = 1e-12;

/// Agreement of the step constraints' repeller gradients with the reference's point-by-point
/// sums, relative to the largest |entry| of the constraint's gradient row. The fast path sums a
/// periodic pair's P distinct terms once and scales by np / P (exact for a power of two); the
/// reference adds the same terms np / P times over, so the two differ by the rounding of a sum
/// of ≤ 128 terms (~128 ε relative to the terms' size; the terms are of the row's size).
pub const PERIODIC_SUM_ROUNDING: f64 = 1e-12;
