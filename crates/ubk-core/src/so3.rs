//! SO(3): the rotation group, with the verbs of manif (`exp`, `log`, `inverse`, `compose`,
//! `act`, `plus`, `minus`, `between`) as free functions on [`RotMat`], the rotation [`angle`],
//! the Jacobians and the fused `exp`-with-Jacobian forms the IK needs, the paper's `lin`
//! (eq. 10), and validation of untrusted matrices and quaternions.
//!
//! Tangent vectors `ω` are rotation vectors in radians (axis × angle). Perturbations are
//! *right* (local): `plus(R, δ) = R · exp(δ)`, `minus(A, B) = log(B⁻¹ A)` so that
//! `plus(B, minus(A, B)) = A`. The right Jacobian `J_r(ω)` maps a tangent increment of `ω` to
//! the body increment of `exp(ω)`: `exp(ω + δ) ≈ exp(ω) · exp(J_r(ω) δ)` (Solà et al., "A micro
//! Lie theory", eqs. (143)–(145)).
//!
//! Every function is total: finite input gives finite output (no NaN), including at the
//! removable singularities `|ω| → 0` (Taylor series) and `|ω| → π` (the log reads the axis from
//! the symmetric part of `R`).

use crate::math;
use crate::types::{Mat3, Quat, RotMat, Vec3};
use core::fmt;
use nalgebra::Quaternion;

/// Below this rotation angle θ (rad) every closed form in this module (exp, log, the
/// Jacobians, on matrices and quaternions, and the angle) switches to its Taylor series, kept to
/// the θ² term.
///
/// Why 1e-4: the first dropped term, relative to the leading one, is θ⁴/120 for sin θ/θ,
/// θ⁴/360 for (1 − cos θ)/θ², θ⁴/840 for (θ − sin θ)/θ³, θ⁴/2520 for J_r⁻¹'s coefficient,
/// θ⁴/384 and θ⁴/1920 for the quaternion's cos(θ/2) and sin(θ/2)/θ, 3θ⁴/40 for the log's
/// θ/sin θ and the angle's asin (in powers of sin θ) and θ⁴/80 for the quaternion log's atan(x)/x (x ≈ θ/2). The
/// largest, 3θ⁴/40, is 7.5e-18 at 1e-4, below f64's ε = 2.2e-16 by a factor 30: the series is
/// exact to rounding there (at 1.5e-4 the quaternion log's term would already reach ε/2). A
/// threshold no smaller keeps the closed forms' cancellation small: above it, (θ − sin θ)/θ³
/// and J_r⁻¹'s `1/θ² − cot(θ/2)/(2θ)` lose about 6ε/θ² and 12ε/θ² relative, but they multiply
/// `[ω]×²` (of size θ²), so the Jacobians' elements stay within a few ε.
pub const SMALL_ANGLE_RAD: f64 = 1e-4;

/// [`right_jacobian_inv`] saturates its angle here (rad): `cot(θ/2)` has a pole at 2π.
const JR_INV_MAX_THETA_RAD: f64 = 2.0 * core::f64::consts::PI - 1e-6;

/// Default tolerance of [`validate`] on `|RᵀR − I|` (max element).
pub const ORTHONORMAL_TOL: f64 = 1e-6;

/// Why an input is not a rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum So3Error {
    /// An element is NaN or infinite.
    NotFinite,
    /// `RᵀR` differs from the identity by more than the tolerance (or a quaternion's norm
    /// differs from 1 by more than it).
    NotOrthonormal,
    /// The determinant is negative: a reflection, not a rotation.
    Reflection,
}

impl fmt::Display for So3Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::NotFinite => "rotation has a NaN or infinite element",
            Self::NotOrthonormal => "matrix is not orthonormal within tolerance",
            Self::Reflection => "matrix has a negative determinant (a reflection)",
        })
    }
}

impl core::error::Error for So3Error {}

/// `[ω]×`, the skew-symmetric matrix with `[ω]× v = ω × v`.
#[inline]
pub fn hat(omega: &Vec3) -> Mat3 {
    Mat3::new(
        0.0, -omega.z, omega.y, //
        omega.z, 0.0, -omega.x, //
        -omega.y, omega.x, 0.0,
    )
}

/// The inverse of [`hat`]: reads `ω` from a skew-symmetric matrix (elements (2,1), (0,2),
/// (1,0)). For a matrix that is not skew, use [`vee_skew`].
#[inline]
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// `vee((M − Mᵀ)/2)`: the axial vector of the skew part of any 3×3 matrix. For a rotation
/// `exp(ω)` it is `sin|ω| · ω/|ω|`.
#[inline]
pub fn vee_skew(m: &Mat3) -> Vec3 {
    Vec3::new(
        0.5 * (m[(2, 1)] - m[(1, 2)]),
        0.5 * (m[(0, 2)] - m[(2, 0)]),
        0.5 * (m[(1, 0)] - m[(0, 1)]),
    )
}

/// The paper's linearisation `lin(R − I)`, eq. (10):
/// `[(r13 − r31)/2, (r12 − r21)/2, (r23 − r32)/2]ᵀ` (1-based indices as in the paper).
///
/// Pass `R` itself: `lin` reads only off-diagonal elements, which `R` and `R − I` share.
///
/// Relation to [`vee_skew`]: `lin(R − I) = P · vee_skew(R)` with the fixed signed permutation
/// [`LIN_FROM_VEE`] `P` (`lin = [ω_y, −ω_z, −ω_x]`). `P` is orthogonal, so a least-squares
/// step `argmin |J δ − r|` is the same whether residual *and* Jacobian rows are both in lin
/// order (`P r`, `P J`) or both in vee order: `(JᵀPᵀPJ)⁻¹JᵀPᵀP r = (JᵀJ)⁻¹Jᵀr`. The IK works
/// in vee order. For `R = exp(ω)`, `lin(R − I) = P ω + O(|ω|³)` because
/// `vee_skew(exp ω) = (sin|ω|/|ω|) ω`.
#[inline]
pub fn lin(r: &Mat3) -> Vec3 {
    Vec3::new(
        0.5 * (r[(0, 2)] - r[(2, 0)]),
        0.5 * (r[(0, 1)] - r[(1, 0)]),
        0.5 * (r[(1, 2)] - r[(2, 1)]),
    )
}

/// The signed permutation with `lin(R − I) = LIN_FROM_VEE · vee_skew(R)` (see [`lin`]). It is a
/// rotation (orthogonal, determinant +1).
pub const LIN_FROM_VEE: Mat3 = Mat3::new(
    0.0, 1.0, 0.0, //
    0.0, 0.0, -1.0, //
    -1.0, 0.0, 0.0,
);

/// The scalar coefficients of SO(3)'s closed forms at one angle θ, all from one
/// `sin_cos(θ/2)` (or from their Taylor series below [`SMALL_ANGLE_RAD`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Coeffs {
    /// `sin θ / θ`.
    sin_by_theta: f64,
    /// `(1 − cos θ) / θ²`.
    one_minus_cos_by_theta_sq: f64,
    /// `(θ − sin θ) / θ³`.
    theta_minus_sin_by_theta_cubed: f64,
    /// `1/θ² − cot(θ/2)/(2θ)` (θ saturated at [`JR_INV_MAX_THETA_RAD`]).
    jr_inv: f64,
}

/// [`Coeffs`] for `θ² = theta_sq`. Inlined, so a caller that uses only some of them pays for
/// those only.
#[inline(always)]
fn coeffs(theta_sq: f64) -> Coeffs {
    if theta_sq < SMALL_ANGLE_RAD * SMALL_ANGLE_RAD {
        return Coeffs {
            sin_by_theta: 1.0 - theta_sq / 6.0,
            one_minus_cos_by_theta_sq: 0.5 - theta_sq / 24.0,
            theta_minus_sin_by_theta_cubed: 1.0 / 6.0 - theta_sq / 120.0,
            jr_inv: 1.0 / 12.0 + theta_sq / 720.0,
        };
    }
    let theta = math::sqrt(theta_sq);
    let (s, c) = math::sin_cos(0.5 * theta);
    // Half angles: sin θ = 2 s c and 1 − cos θ = 2 s², with no cancellation for small θ.
    let sin_theta = 2.0 * s * c;
    let jr_inv = if theta < JR_INV_MAX_THETA_RAD {
        1.0 / theta_sq - c / (2.0 * theta * s)
    } else {
        jr_inv_saturated()
    };
    Coeffs {
        sin_by_theta: sin_theta / theta,
        one_minus_cos_by_theta_sq: 2.0 * s * s / theta_sq,
        theta_minus_sin_by_theta_cubed: (theta - sin_theta) / (theta_sq * theta),
        jr_inv,
    }
}

/// J_r⁻¹'s coefficient at [`JR_INV_MAX_THETA_RAD`] (out of line: the IK never gets there).
#[cold]
fn jr_inv_saturated() -> f64 {
    let theta = JR_INV_MAX_THETA_RAD;
    let (s, c) = math::sin_cos(0.5 * theta);
    1.0 / (theta * theta) - c / (2.0 * theta * s)
}

/// `I + c1 [ω]× + c2 [ω]×²`, written out with `[ω]×² = ωωᵀ − |ω|² I`: the common form of
/// Rodrigues' formula and of both right Jacobians.
#[inline(always)]
fn identity_plus_hat_poly(omega: &Vec3, c1: f64, c2: f64) -> Mat3 {
    let (x, y, z) = (omega.x, omega.y, omega.z);
    let (bxy, bxz, byz) = (c2 * x * y, c2 * x * z, c2 * y * z);
    Mat3::new(
        1.0 - c2 * (y * y + z * z),
        bxy - c1 * z,
        bxz + c1 * y,
        bxy + c1 * z,
        1.0 - c2 * (x * x + z * z),
        byz - c1 * x,
        bxz - c1 * y,
        byz + c1 * x,
        1.0 - c2 * (x * x + y * y),
    )
}

/// The exponential map `exp([ω]×)` (Rodrigues' formula), exact to
/// rounding for every finite `ω` and stable near 0 (Taylor series below [`SMALL_ANGLE_RAD`]).
#[inline]
pub fn exp(omega: &Vec3) -> RotMat {
    let k = coeffs(omega.norm_squared());
    RotMat::from_matrix_unchecked(identity_plus_hat_poly(
        omega,
        k.sin_by_theta,
        k.one_minus_cos_by_theta_sq,
    ))
}

/// `exp(θ a)` for a **unit** axis `a` and an angle θ (rad): a hinge joint (the elbow). No
/// square root and no small-angle branch, since θ is given. With a non-unit axis the result
/// is not a rotation.
#[inline]
pub fn exp_unit_axis(axis: &Vec3, angle_rad: f64) -> RotMat {
    let (s, c) = math::sin_cos(0.5 * angle_rad);
    // sin θ = 2 s c and 1 − cos θ = 2 s², as in `coeffs`.
    RotMat::from_matrix_unchecked(identity_plus_hat_poly(axis, 2.0 * s * c, 2.0 * s * s))
}

/// `exp(ω)` and the right Jacobian `J_r(ω)` together, from one `sin_cos` (the fused form of
/// Sophus's `expAndTheta`): equal to [`exp`] and [`right_jacobian`] bit for bit.
#[inline]
pub fn exp_and_right_jacobian(omega: &Vec3) -> (RotMat, Mat3) {
    let k = coeffs(omega.norm_squared());
    (
        RotMat::from_matrix_unchecked(identity_plus_hat_poly(
            omega,
            k.sin_by_theta,
            k.one_minus_cos_by_theta_sq,
        )),
        identity_plus_hat_poly(
            omega,
            -k.one_minus_cos_by_theta_sq,
            k.theta_minus_sin_by_theta_cubed,
        ),
    )
}

/// `exp(ω)` and the inverse right Jacobian `J_r⁻¹(ω)` together, from one `sin_cos`: what a
/// Newton step on `exp(ω)` needs (the IK, eq. (11)). Equal to [`exp`] and
/// [`right_jacobian_inv`] bit for bit.
#[inline]
pub fn exp_and_right_jacobian_inv(omega: &Vec3) -> (RotMat, Mat3) {
    let k = coeffs(omega.norm_squared());
    (
        RotMat::from_matrix_unchecked(identity_plus_hat_poly(
            omega,
            k.sin_by_theta,
            k.one_minus_cos_by_theta_sq,
        )),
        identity_plus_hat_poly(omega, 0.5, k.jr_inv),
    )
}

/// The exponential map as a unit quaternion: `(cos(θ/2), sin(θ/2) ω/θ)`.
#[inline]
pub fn exp_quat(omega: &Vec3) -> Quat {
    exp_quat_and_right_jacobian_inv(omega).0
}

/// `exp(ω)` as a unit quaternion and the inverse right Jacobian `J_r⁻¹(ω)` as an operator,
/// from one `sin_cos`: the quaternion form of [`exp_and_right_jacobian_inv`], for a Newton
/// step on `exp(ω)` (the IK, eq. (11)). The quaternion is [`exp_quat`]'s bit for bit; the
/// operator applies [`right_jacobian_inv`]'s matrix to rounding.
#[inline(always)]
pub fn exp_quat_and_right_jacobian_inv(omega: &Vec3) -> (Quat, RightJacobianInv) {
    exp_quat_and_right_jacobian_inv_with(omega, math::sin_cos)
}

/// [`exp_quat_and_right_jacobian_inv`] for an `ω` whose angle is near the one of the last
/// call with the same `memo` (a Newton iteration's next iterate): the half angle's sine and
/// cosine from [`SinCosMemo::sin_cos`]. Equal to it to a few ε.
#[inline(always)]
pub fn exp_quat_and_right_jacobian_inv_near(
    omega: &Vec3,
    memo: &mut SinCosMemo,
) -> (Quat, RightJacobianInv) {
    exp_quat_and_right_jacobian_inv_with(omega, |x| memo.sin_cos(x))
}

/// The two above, with `sin_cos` for the half angle.
#[inline(always)]
fn exp_quat_and_right_jacobian_inv_with(
    omega: &Vec3,
    mut sin_cos: impl FnMut(f64) -> (f64, f64),
) -> (Quat, RightJacobianInv) {
    let theta_sq = omega.norm_squared();
    // The quaternion's (cos(θ/2), sin(θ/2)/θ) and J_r⁻¹'s coefficient, as in `coeffs` (whose
    // comment says why the same threshold holds for all three).
    let (w, k, jr_inv) = if theta_sq < SMALL_ANGLE_RAD * SMALL_ANGLE_RAD {
        (
            1.0 - theta_sq / 8.0,
            0.5 - theta_sq / 48.0,
            1.0 / 12.0 + theta_sq / 720.0,
        )
    } else {
        let theta = math::sqrt(theta_sq);
        let (s, c) = sin_cos(0.5 * theta);
        let jr_inv = if theta < JR_INV_MAX_THETA_RAD {
            1.0 / theta_sq - c / (2.0 * theta * s)
        } else {
            jr_inv_saturated()
        };
        (c, s / theta, jr_inv)
    };
    (
        Quat::new_unchecked(Quaternion::new(w, k * omega.x, k * omega.y, k * omega.z)),
        RightJacobianInv {
            omega: *omega,
            theta_sq,
            coeff: jr_inv,
        },
    )
}

/// The sine and cosine of the last angle [`SinCosMemo::sin_cos`] was asked for, to give those
/// of a nearby angle for a fraction of a `sin_cos` call: an iteration whose angles move by
/// small steps (the IK's Newton iterates) pays one `sin_cos` per solve instead of one per
/// iterate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SinCosMemo {
    /// The last angle (rad); NaN: none yet.
    x: f64,
    sin: f64,
    cos: f64,
}

impl Default for SinCosMemo {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl SinCosMemo {
    /// No angle yet: the next [`SinCosMemo::sin_cos`] calls `sin_cos`.
    pub const EMPTY: Self = Self {
        x: f64::NAN,
        sin: 0.0,
        cos: 1.0,
    };

    /// Steps up to this (rad) from the last angle take the series (see
    /// [`SinCosMemo::sin_cos`]).
    pub const NEAR_RAD: f64 = 1.0 / 16.0;

    /// `(sin x, cos x)`, and remembers `x`. Within [`SinCosMemo::NEAR_RAD`] of the last angle
    /// `x₀`: the angle-addition formulas with `h = x − x₀`, whose `sin h` and `cos h − 1` come
    /// from their Taylor series to the h⁹ and h⁸ terms (the first dropped ones, h¹¹/11! and
    /// h¹⁰/10!, are below 2e-20 relative at |h| = 1/16), or to the h³ and h⁴ terms for
    /// |h| ≤ 1/2048. Each such step adds a few ε of
    /// rounding, so a chain of them stays within (steps · a few ε) of `sin_cos(x)`. Farther
    /// (or the first time, or for a non-finite `x`): `sin_cos(x)`.
    #[inline(always)]
    pub fn sin_cos(&mut self, x: f64) -> (f64, f64) {
        let h = x - self.x;
        let abs_h = math::abs(h);
        let (sin, cos) = if abs_h <= Self::NEAR_RAD {
            let h2 = h * h;
            // sin h and cos h − 1 (kept apart from the 1, so that short steps lose nothing to
            // rounding), in Horner's form with reciprocals folded at compile time.
            let (sin_h, cos_h_m1) = if abs_h <= 1.0 / 2048.0 {
                // A Newton iteration's last steps: the first dropped terms, h⁵/120 and
                // h⁶/720, are below 2.5e-19 here.
                (
                    h * (1.0 - h2 * (1.0 / 6.0)),
                    -h2 * 0.5 * (1.0 - h2 * (1.0 / 12.0)),
                )
            } else {
                (
                    h * (1.0
                        - h2 * (1.0 / 6.0)
                            * (1.0
                                - h2 * (1.0 / 20.0)
                                    * (1.0 - h2 * (1.0 / 42.0) * (1.0 - h2 * (1.0 / 72.0))))),
                    -h2 * 0.5
                        * (1.0
                            - h2 * (1.0 / 12.0)
                                * (1.0 - h2 * (1.0 / 30.0) * (1.0 - h2 * (1.0 / 56.0)))),
                )
            };
            (
                self.sin + (self.sin * cos_h_m1 + self.cos * sin_h),
                self.cos + (self.cos * cos_h_m1 - self.sin * sin_h),
            )
        } else {
            math::sin_cos(x)
        };
        *self = Self { x, sin, cos };
        (sin, cos)
    }
}

/// The inverse right Jacobian `J_r⁻¹(ω) = I + ½[ω]× + c [ω]×²` of one `ω`, kept as `ω` and
/// its coefficient `c` (from [`exp_quat_and_right_jacobian_inv`]), to apply it to a vector
/// without forming the matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RightJacobianInv {
    omega: Vec3,
    theta_sq: f64,
    coeff: f64,
}

impl RightJacobianInv {
    /// `J_r⁻¹(ω) v = v + ½ ω × v + c (ω (ω·v) − |ω|² v)`, using `[ω]×² = ωωᵀ − |ω|² I`.
    #[inline(always)]
    pub fn apply(&self, v: &Vec3) -> Vec3 {
        let w = &self.omega;
        v + w.cross(v) * 0.5 + (w * w.dot(v) - v * self.theta_sq) * self.coeff
    }
}

/// The logarithm map of a rotation matrix: the rotation vector `ω` with `|ω| ≤ π` and
/// `exp(ω) = R`. Stable near 0 (Taylor) and near π (axis from the symmetric part of `R`,
/// sign from the skew part). At exactly π the sign of the axis is arbitrary.
pub fn log(r: &RotMat) -> Vec3 {
    log_mat(r.matrix())
}

/// [`log`] of a matrix known (or assumed) to be a rotation.
pub(crate) fn log_mat(m: &Mat3) -> Vec3 {
    let s = vee_skew(m);
    let cos_theta = math::clamp(0.5 * (m[(0, 0)] + m[(1, 1)] + m[(2, 2)] - 1.0), -1.0, 1.0);
    let sin_theta = s.norm();
    if cos_theta > -0.9 {
        // Away from π: θ from atan2 (accurate everywhere), axis from the skew part.
        if sin_theta < SMALL_ANGLE_RAD {
            // θ/sin θ = 1 + sin²θ/6 + 3 sin⁴θ/40 + … (θ ≈ sin θ here).
            return s * (1.0 + sin_theta * sin_theta / 6.0);
        }
        let theta = math::atan2(sin_theta, cos_theta);
        return s * (theta / sin_theta);
    }
    // Near π the skew part vanishes; (R + Rᵀ)/2 − cos θ I = (1 − cos θ) a aᵀ gives the axis.
    let theta = math::atan2(sin_theta, cos_theta);
    let one_minus_cos = 1.0 - cos_theta;
    let sym = |i: usize, j: usize| {
        let v = 0.5 * (m[(i, j)] + m[(j, i)]);
        if i == j { v - cos_theta } else { v }
    };
    let diag = [sym(0, 0), sym(1, 1), sym(2, 2)];
    let mut k = 0;
    if diag[1] > diag[k] {
        k = 1;
    }
    if diag[2] > diag[k] {
        k = 2;
    }
    let mut axis = Vec3::new(sym(0, k), sym(1, k), sym(2, k)) / one_minus_cos;
    let n = axis.norm();
    if n > 0.0 && n.is_finite() {
        axis /= n;
    } else {
        axis = Vec3::x();
    }
    if axis.dot(&s) < 0.0 {
        axis = -axis;
    }
    axis * theta
}

/// The logarithm map of a unit quaternion, on the shortest arc (`|ω| ≤ π`). Stable near 0
/// and near π (atan2 of the vector and scalar parts).
pub fn log_quat(q: &Quat) -> Vec3 {
    let (mut w, mut v) = (q.w, q.imag());
    if w < 0.0 {
        w = -w;
        v = -v;
    }
    let n = v.norm();
    // n = sin(θ/2) ≈ θ/2: compare the angle, as everywhere else.
    if 2.0 * n < SMALL_ANGLE_RAD {
        // θ = 2 atan2(n, w) ≈ 2n/w (1 − n²/(3w²)).
        return v * (2.0 / w) * (1.0 - n * n / (3.0 * w * w));
    }
    v * (2.0 * math::atan2(n, w) / n)
}

/// The rotation angle `θ = |log R|` ∈ [0, π] of a rotation matrix, without its axis: cheaper
/// than [`log`] (one `atan2`, none for small angles) and as accurate.
#[inline]
pub fn angle(r: &RotMat) -> f64 {
    angle_mat(r.matrix())
}

/// [`angle`] of a matrix known (or assumed) to be a rotation, e.g. a residual `f⁻¹ A`.
#[inline]
pub(crate) fn angle_mat(m: &Mat3) -> f64 {
    angle_from_sin_cos(
        vee_skew(m).norm(),
        0.5 * (m[(0, 0)] + m[(1, 1)] + m[(2, 2)] - 1.0),
    )
}

/// The angle θ ∈ [0, π] from `sin_theta = sin θ ≥ 0` and `cos_theta = cos θ`. Below
/// [`SMALL_ANGLE_RAD`] (with `cos θ > 0`) it is `asin(sin θ) = s + s³/6`, whose first dropped
/// term, `3s⁵/40`, is 7.5e-18 relative there (the threshold's own argument), so no `atan2` runs
/// for the small residuals of a converged solve; above it, `atan2`, accurate up to π.
#[inline]
pub fn angle_from_sin_cos(sin_theta: f64, cos_theta: f64) -> f64 {
    let s = sin_theta;
    if s < SMALL_ANGLE_RAD && cos_theta > 0.0 {
        s + s * s * s / 6.0
    } else {
        math::atan2(s, cos_theta)
    }
}

/// The rotation angle θ ∈ [0, π] of a unit quaternion `q = (w, v)` (either sign), from the
/// sine and cosine of θ as [`angle`] reads them from a matrix: `sin θ = 2|w||v|`,
/// `cos θ = w² − |v|²` (no `atan2` for small angles, see [`angle_from_sin_cos`]).
#[inline]
pub fn angle_quat(q: &Quat) -> f64 {
    let (w, v) = (q.w, q.imag());
    let v_sq = v.norm_squared();
    angle_from_sin_cos(2.0 * math::abs(w) * math::sqrt(v_sq), w * w - v_sq)
}

/// The angle θ ∈ [0, π/2] from `sin_theta = sin θ` (clamped to [0, 1]): `asin`. Up to 1/16
/// from its Taylor series to the s¹³ term, whose first dropped term, `143 s¹⁵/10240`, is
/// below 2e-19 relative there (no `atan2` for the residuals of a converged solve with
/// noisy sensors, a few degrees); above, [`angle_from_sin_cos`] with `cos θ = √(1 − s²)`.
#[inline]
pub fn angle_from_sin(sin_theta: f64) -> f64 {
    let s = math::clamp(sin_theta, 0.0, 1.0);
    if s > 1.0 / 16.0 {
        return angle_from_sin_cos(s, math::sqrt(1.0 - s * s));
    }
    let s2 = s * s;
    // asin s = Σ (2k)! / (4ᵏ (k!)² (2k + 1)) s²ᵏ⁺¹, in Horner's form.
    let p = 231.0 / 13312.0;
    let p = p * s2 + 63.0 / 2816.0;
    let p = p * s2 + 35.0 / 1152.0;
    let p = p * s2 + 5.0 / 112.0;
    let p = p * s2 + 3.0 / 40.0;
    let p = p * s2 + 1.0 / 6.0;
    s + s * s2 * p
}

/// The right Jacobian of SO(3), `J_r(ω) = I − (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²`
/// (Solà et al. eq. (143)): `exp(ω + δ) ≈ exp(ω) · exp(J_r(ω) δ)`. This is the body Jacobian
/// of a spherical joint in exponential coordinates, the paper's `f⁻¹ ∂f/∂q` of eq. (9).
#[inline]
pub fn right_jacobian(omega: &Vec3) -> Mat3 {
    let k = coeffs(omega.norm_squared());
    identity_plus_hat_poly(
        omega,
        -k.one_minus_cos_by_theta_sq,
        k.theta_minus_sin_by_theta_cubed,
    )
}

/// The inverse right Jacobian, `J_r⁻¹(ω) = I + ½[ω]× + (1/θ² − cot(θ/2)/(2θ)) [ω]×²`
/// (Solà et al. eq. (144)). Finite for `|ω| < 2π` (the IK keeps `|ω| ≤ π` + one step); it
/// saturates at `|ω| ≥ 2π − 1e-6` instead of returning infinities.
#[inline]
pub fn right_jacobian_inv(omega: &Vec3) -> Mat3 {
    identity_plus_hat_poly(omega, 0.5, coeffs(omega.norm_squared()).jr_inv)
}

/// The inverse rotation `R⁻¹ = Rᵀ`.
#[inline]
pub fn inverse(r: &RotMat) -> RotMat {
    r.transpose()
}

/// The composition `A · B` (`a_from_c = a_from_b · b_from_c`).
#[inline]
pub fn compose(a: &RotMat, b: &RotMat) -> RotMat {
    a * b
}

/// The action on a vector: `v_in_a = a_from_b · v_in_b`.
#[inline]
pub fn act(a_from_b: &RotMat, v_in_b: &Vec3) -> Vec3 {
    a_from_b * v_in_b
}

/// Right plus, `R ⊕ δ = R · exp(δ)`.
#[inline]
pub fn plus(r: &RotMat, delta: &Vec3) -> RotMat {
    r * exp(delta)
}

/// Right minus, `A ⊖ B = log(B⁻¹ · A)`, so that `B ⊕ (A ⊖ B) = A`.
#[inline]
pub fn minus(a: &RotMat, b: &RotMat) -> Vec3 {
    log(&(b.transpose() * a))
}

/// `between(A, B) = A⁻¹ · B`, the rotation that takes `A` to `B` on the right.
#[inline]
pub fn between(a: &RotMat, b: &RotMat) -> RotMat {
    a.transpose() * b
}

/// The adjoint of SO(3), `Ad_R = R`: `R · exp(δ) = exp(R δ) · R`.
#[inline]
pub fn adjoint(r: &RotMat) -> Mat3 {
    *r.matrix()
}

/// Checks that `m` is a rotation: finite, `|mᵀm − I| ≤ tol` element-wise, determinant > 0.
/// Returns it as a [`RotMat`] (not re-orthonormalised; see [`orthonormalize`]).
pub fn validate(m: &Mat3, tol: f64) -> Result<RotMat, So3Error> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(So3Error::NotFinite);
    }
    let e = m.transpose() * m - Mat3::identity();
    if !e.iter().all(|v| math::abs(*v) <= tol) {
        return Err(So3Error::NotOrthonormal);
    }
    if m.determinant() <= 0.0 {
        return Err(So3Error::Reflection);
    }
    Ok(RotMat::from_matrix_unchecked(*m))
}

/// Checks that a quaternion is finite with `| |q| − 1 | ≤ tol`, and returns it normalised.
/// Use it on every quaternion that comes from outside (a file, the wire, a user).
pub fn validate_quat(q: &Quaternion<f64>, tol: f64) -> Result<Quat, So3Error> {
    if !(q.w.is_finite() && q.i.is_finite() && q.j.is_finite() && q.k.is_finite()) {
        return Err(So3Error::NotFinite);
    }
    let n = q.norm();
    if math::abs(n - 1.0) > tol {
        return Err(So3Error::NotOrthonormal);
    }
    Ok(Quat::new_unchecked(q / n))
}

/// The rotation closest to a near-rotation `m` (drift after many products, a rounded file):
/// the classic symmetric DCM re-orthogonalisation — split the x/y column error equally, z from
/// their cross product, then normalise each column — repeated until it is orthonormal to
/// 1e-15. Errors if `m` is not finite, is a reflection, or is too far from a rotation to
/// repair (`|mᵀm − I| > 0.5`).
pub fn orthonormalize(m: &Mat3) -> Result<RotMat, So3Error> {
    if !m.iter().all(|v| v.is_finite()) {
        return Err(So3Error::NotFinite);
    }
    let e = m.transpose() * m - Mat3::identity();
    if !e.iter().all(|v| math::abs(*v) <= 0.5) {
        return Err(So3Error::NotOrthonormal);
    }
    if m.determinant() <= 0.0 {
        return Err(So3Error::Reflection);
    }
    let mut x: Vec3 = m.column(0).into();
    let mut y: Vec3 = m.column(1).into();
    let mut z: Vec3 = m.column(2).into();
    for _ in 0..8 {
        let err = x.dot(&y);
        let (nx, ny) = (x - y * (0.5 * err), y - x * (0.5 * err));
        // Keep z on the side the input had it (right-handed: det > 0 checked above).
        let nz = nx.cross(&ny);
        let nz = if nz.dot(&z) < 0.0 { -nz } else { nz };
        x = nx / nx.norm();
        y = ny / ny.norm();
        z = nz / nz.norm();
        let done = math::abs(x.dot(&y)) < 1e-15
            && math::abs(x.dot(&z)) < 1e-15
            && math::abs(y.dot(&z)) < 1e-15;
        if done {
            break;
        }
    }
    let r = Mat3::from_columns(&[x, y, z]);
    validate(&r, 1e-12)
}

/// The rotation matrix of a unit quaternion.
#[inline]
pub fn quat_to_mat(q: &Quat) -> RotMat {
    q.to_rotation_matrix()
}

/// The unit quaternion of a rotation matrix.
#[inline]
pub fn mat_to_quat(r: &RotMat) -> Quat {
    Quat::from_rotation_matrix(r)
}

#[cfg(test)]
mod tests;

/// The quaternion forms the IK uses ([`exp_quat_and_right_jacobian_inv`], [`angle_quat`]),
/// against the matrix forms they replace.
#[cfg(test)]
mod quat_form_tests {
    use super::*;
    use core::f64::consts::PI;
    use proptest::prelude::*;

    /// A rotation vector with a random direction and a length log-uniform in
    /// `[10^lo, 10^hi]`.
    fn rotvec(lo: f64, hi: f64) -> impl Strategy<Value = Vec3> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64, lo..hi).prop_filter_map(
            "axis",
            |(x, y, z, e)| {
                let a = Vec3::new(x, y, z);
                let n = a.norm();
                (n > 1e-3).then(|| a * (10f64.powf(e) / n))
            },
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn the_fused_quaternion_form_is_exp_and_the_inverse_jacobian(
            // Both sides of SMALL_ANGLE_RAD, and up to 2π (the pole of J_r⁻¹ is beyond).
            w in prop_oneof![rotvec(-9.0, -3.0), rotvec(-3.0, 0.79)],
            v in (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64),
        ) {
            let v = Vec3::new(v.0, v.1, v.2);
            let (q, jr_inv) = exp_quat_and_right_jacobian_inv(&w);
            prop_assert_eq!(q, exp_quat(&w));
            let m = exp(&w);
            let diff = q.to_rotation_matrix().matrix() - m.matrix();
            prop_assert!(diff.iter().all(|d| d.abs() < 4.0 * f64::EPSILON), "{}", diff);
            let expected = right_jacobian_inv(&w) * v;
            // |J_r⁻¹| grows to ~θ near 2π: allow rounding relative to it.
            let tol = 16.0 * f64::EPSILON * (1.0 + w.norm_squared()) * (1.0 + v.norm());
            prop_assert!((jr_inv.apply(&v) - expected).norm() < tol,
                "{} vs {}", jr_inv.apply(&v), expected);
        }

        #[test]
        fn the_quaternion_angle_is_the_matrix_angle(
            w in prop_oneof![rotvec(-9.0, -3.0), rotvec(-3.0, 0.497)],
        ) {
            // 10^0.497 < π: |w| is then the angle itself.
            let q = exp_quat(&w);
            let minus_q = Quat::new_unchecked(-q.into_inner());
            let theta = w.norm();
            for a in [angle_quat(&q), angle_quat(&minus_q)] {
                let tol = 8.0 * f64::EPSILON * (1.0 + theta);
                prop_assert!((a - angle(&exp(&w))).abs() < tol, "{a} vs {}", angle(&exp(&w)));
                prop_assert!((a - theta).abs() < tol, "{a} vs {theta}");
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(512))]

        #[test]
        fn the_memo_gives_sin_cos_along_a_chain_of_steps(
            x0 in -7.0..7.0f64,
            steps in proptest::collection::vec(
                prop_oneof![-0.07..0.07f64, -1e-6..1e-6f64, -2.0..2.0f64], 1..40),
        ) {
            // Near steps take the series, far ones sin_cos: the error stays at rounding.
            let mut memo = SinCosMemo::EMPTY;
            let mut x = x0;
            prop_assert_eq!(memo.sin_cos(x), math::sin_cos(x));
            for (k, h) in steps.iter().enumerate() {
                x += h;
                let (s, c) = memo.sin_cos(x);
                let (s0, c0) = math::sin_cos(x);
                let tol = 4.0 * f64::EPSILON * (k + 2) as f64;
                prop_assert!((s - s0).abs() < tol && (c - c0).abs() < tol,
                    "step {k}: ({s}, {c}) vs ({s0}, {c0})");
            }
        }

        #[test]
        fn the_near_form_is_the_fresh_one_to_rounding(
            w in rotvec(-3.0, 0.79),
            d in (-0.05..0.05f64, -0.05..0.05f64, -0.05..0.05f64),
        ) {
            let mut memo = SinCosMemo::EMPTY;
            let first = exp_quat_and_right_jacobian_inv_near(&w, &mut memo);
            prop_assert_eq!(first, exp_quat_and_right_jacobian_inv(&w));
            let w2 = w + Vec3::new(d.0, d.1, d.2);
            let (q, jr) = exp_quat_and_right_jacobian_inv_near(&w2, &mut memo);
            let (q0, jr0) = exp_quat_and_right_jacobian_inv(&w2);
            prop_assert!((q.coords - q0.coords).amax() < 8.0 * f64::EPSILON, "{q} vs {q0}");
            let v = Vec3::new(0.3, -0.7, 0.2);
            let tol = 64.0 * f64::EPSILON * (1.0 + w2.norm_squared());
            prop_assert!((jr.apply(&v) - jr0.apply(&v)).norm() < tol);
        }
    }

    proptest! {
        #[test]
        fn the_angle_from_its_sine_is_asin(
            t in prop_oneof![0.0..1e-3f64, 0.0..0.07f64, 0.0..core::f64::consts::FRAC_PI_2],
        ) {
            let s = math::sin_cos(t).0;
            let got = angle_from_sin(s);
            if s <= 1.0 / 16.0 {
                // The series: asin to rounding.
                let expected = s.asin();
                prop_assert!((got - expected).abs() <= 2.0 * f64::EPSILON * expected,
                    "{t}: {got} vs {expected}");
            } else {
                // Above it, the atan2 form as it was (ill-conditioned towards π/2, as asin is).
                prop_assert_eq!(got, angle_from_sin_cos(s, math::sqrt(1.0 - s * s)));
            }
        }
    }

    #[test]
    fn the_angle_from_its_sine_is_total() {
        assert_eq!(angle_from_sin(0.0), 0.0);
        assert_eq!(angle_from_sin(-1e-9), 0.0);
        assert_eq!(angle_from_sin(1.5), core::f64::consts::FRAC_PI_2);
        assert_eq!(angle_from_sin(1.0), core::f64::consts::FRAC_PI_2);
    }

    #[test]
    fn the_memo_recomputes_far_and_non_finite_angles() {
        let mut memo = SinCosMemo::EMPTY;
        assert_eq!(memo.sin_cos(1.0), math::sin_cos(1.0));
        assert_eq!(memo.sin_cos(1.5), math::sin_cos(1.5));
        let (s, c) = memo.sin_cos(f64::NAN);
        assert!(s.is_nan() && c.is_nan());
        // After a NaN the next angle is computed afresh, not from the NaN.
        assert_eq!(memo.sin_cos(1.51), math::sin_cos(1.51));
    }

    #[test]
    fn the_quaternion_forms_are_finite_at_and_beyond_two_pi() {
        let v = Vec3::new(0.3, -0.4, 0.5);
        for t in [PI, 2.0 * PI - 1e-7, 2.0 * PI, 7.0, 1e6] {
            let w = Vec3::new(0.6, 0.0, 0.8) * t;
            let (q, jr_inv) = exp_quat_and_right_jacobian_inv(&w);
            assert!(jr_inv.apply(&v).iter().all(|x| x.is_finite()), "{t}");
            assert!(angle_quat(&q).is_finite() && angle_quat(&q) <= PI, "{t}");
        }
        assert_eq!(angle_quat(&Quat::identity()), 0.0);
    }
}
