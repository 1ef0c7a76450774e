//! SO(3): the rotation group, with the verbs of manif (`exp`, `log`, `inverse`, `compose`,
//! `act`, `plus`, `minus`, `between`) as free functions on [`RotMat`], the Jacobians the IK
//! needs, the paper's `lin` (eq. 10), and validation of untrusted matrices and quaternions.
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

/// Below this angle (rad) exp and log use their Taylor series.
const SMALL_ANGLE_RAD: f64 = 1e-5;
/// Below this angle (rad) the Jacobian coefficients use their Taylor series.
const SMALL_ANGLE_JAC_RAD: f64 = 1e-3;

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

/// `(sin θ / θ, (1 − cos θ) / θ²)` for `θ² = theta_sq`, stable at 0.
#[inline]
fn rodrigues_coeffs(theta_sq: f64) -> (f64, f64) {
    if theta_sq < SMALL_ANGLE_RAD * SMALL_ANGLE_RAD {
        (1.0 - theta_sq / 6.0, 0.5 - theta_sq / 24.0)
    } else {
        let theta = math::sqrt(theta_sq);
        let (s_half, c_half) = math::sin_cos(0.5 * theta);
        // sin θ = 2 s c and 1 − cos θ = 2 s²: no cancellation for small θ.
        (
            2.0 * s_half * c_half / theta,
            2.0 * s_half * s_half / theta_sq,
        )
    }
}

/// The exponential map `exp([ω]×)` (Rodrigues' formula), exact to rounding for every finite
/// `ω` and stable near 0 (Taylor series below 1e-5 rad).
#[inline]
pub fn exp(omega: &Vec3) -> RotMat {
    let (x, y, z) = (omega.x, omega.y, omega.z);
    let (a, b) = rodrigues_coeffs(x * x + y * y + z * z);
    let (bxy, bxz, byz) = (b * x * y, b * x * z, b * y * z);
    RotMat::from_matrix_unchecked(Mat3::new(
        1.0 - b * (y * y + z * z),
        bxy - a * z,
        bxz + a * y,
        bxy + a * z,
        1.0 - b * (x * x + z * z),
        byz - a * x,
        bxz - a * y,
        byz + a * x,
        1.0 - b * (x * x + y * y),
    ))
}

/// The exponential map as a unit quaternion: `(cos(θ/2), sin(θ/2) ω/θ)`.
#[inline]
pub fn exp_quat(omega: &Vec3) -> Quat {
    let theta_sq = omega.norm_squared();
    let (w, k) = if theta_sq < SMALL_ANGLE_RAD * SMALL_ANGLE_RAD {
        (1.0 - theta_sq / 8.0, 0.5 - theta_sq / 48.0)
    } else {
        let theta = math::sqrt(theta_sq);
        let (s, c) = math::sin_cos(0.5 * theta);
        (c, s / theta)
    };
    Quat::new_unchecked(Quaternion::new(w, k * omega.x, k * omega.y, k * omega.z))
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
            // θ/sin θ = 1 + θ²/6 + …, and θ ≈ sin θ here.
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
    if n < SMALL_ANGLE_RAD {
        // θ = 2 atan2(n, w) ≈ 2n/w (1 − n²/(3w²)).
        return v * (2.0 / w) * (1.0 - n * n / (3.0 * w * w));
    }
    v * (2.0 * math::atan2(n, w) / n)
}

/// Coefficients of the right Jacobian `J_r = I − α[ω]× + β[ω]×²`:
/// `α = (1 − cos θ)/θ²`, `β = (θ − sin θ)/θ³`.
#[inline]
fn right_jacobian_coeffs(theta_sq: f64) -> (f64, f64) {
    if theta_sq < SMALL_ANGLE_JAC_RAD * SMALL_ANGLE_JAC_RAD {
        (0.5 - theta_sq / 24.0, 1.0 / 6.0 - theta_sq / 120.0)
    } else {
        let theta = math::sqrt(theta_sq);
        // Half angles: 1 − cos θ = 2 sin²(θ/2) has no cancellation for small θ.
        let (s, c) = math::sin_cos(0.5 * theta);
        (
            2.0 * s * s / theta_sq,
            (theta - 2.0 * s * c) / (theta_sq * theta),
        )
    }
}

/// The right Jacobian of SO(3), `J_r(ω) = I − (1 − cos θ)/θ² [ω]× + (θ − sin θ)/θ³ [ω]×²`
/// (Solà et al. eq. (143)): `exp(ω + δ) ≈ exp(ω) · exp(J_r(ω) δ)`. This is the body Jacobian
/// of a spherical joint in exponential coordinates, the paper's `f⁻¹ ∂f/∂q` of eq. (9).
pub fn right_jacobian(omega: &Vec3) -> Mat3 {
    let (alpha, beta) = right_jacobian_coeffs(omega.norm_squared());
    let w = hat(omega);
    Mat3::identity() - w * alpha + w * w * beta
}

/// The inverse right Jacobian, `J_r⁻¹(ω) = I + ½[ω]× + (1/θ² − cot(θ/2)/(2θ)) [ω]×²`
/// (Solà et al. eq. (144)). Finite for `|ω| < 2π` (the IK keeps `|ω| ≤ π` + one step); it
/// saturates at `|ω| ≥ 2π − 1e-6` instead of returning infinities.
pub fn right_jacobian_inv(omega: &Vec3) -> Mat3 {
    let gamma = right_jacobian_inv_coeff(omega.norm_squared());
    let w = hat(omega);
    Mat3::identity() + w * 0.5 + w * w * gamma
}

/// `1/θ² − cot(θ/2)/(2θ)`, stable at 0, saturated just below 2π.
#[inline]
pub(crate) fn right_jacobian_inv_coeff(theta_sq: f64) -> f64 {
    if theta_sq < SMALL_ANGLE_JAC_RAD * SMALL_ANGLE_JAC_RAD {
        1.0 / 12.0 + theta_sq / 720.0
    } else {
        let max_theta = 2.0 * core::f64::consts::PI - 1e-6;
        let theta = math::sqrt(theta_sq);
        let theta = if theta > max_theta { max_theta } else { theta };
        let (s, c) = math::sin_cos(0.5 * theta);
        1.0 / (theta * theta) - c / (2.0 * theta * s)
    }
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
mod tests {
    use super::*;
    use core::f64::consts::PI;
    use proptest::prelude::*;

    fn vec3(max: f64) -> impl Strategy<Value = Vec3> {
        (-max..max, -max..max, -max..max).prop_map(|(x, y, z)| Vec3::new(x, y, z))
    }

    /// A rotation vector with |ω| < max_angle.
    fn rotvec(max_angle: f64) -> impl Strategy<Value = Vec3> {
        (vec3(1.0), 0.0..max_angle).prop_filter_map("axis", |(a, t)| {
            let n = a.norm();
            (n > 1e-3).then(|| a * (t / n))
        })
    }

    fn max_abs(m: &Mat3) -> f64 {
        m.iter().fold(0.0, |a, v| a.max(v.abs()))
    }

    #[test]
    fn hat_vee_round_trip_and_cross_product() {
        let w = Vec3::new(0.3, -1.2, 2.0);
        let v = Vec3::new(-0.7, 0.1, 0.5);
        assert_eq!(vee(&hat(&w)), w);
        assert!((hat(&w) * v - w.cross(&v)).norm() < 1e-15);
    }

    #[test]
    fn exp_matches_nalgebra() {
        let w = Vec3::new(0.3, -1.2, 2.0);
        let ours = exp(&w);
        let theirs = RotMat::from_scaled_axis(w);
        assert!(max_abs(&(ours.matrix() - theirs.matrix())) < 1e-15);
        let q = exp_quat(&w);
        assert!(max_abs(&(q.to_rotation_matrix().matrix() - ours.matrix())) < 1e-15);
    }

    #[test]
    fn log_of_identity_and_of_half_turns() {
        assert_eq!(log(&RotMat::identity()), Vec3::zeros());
        for axis in [
            Vec3::x(),
            Vec3::y(),
            Vec3::z(),
            Vec3::new(1.0, 1.0, 1.0).normalize(),
        ] {
            let w = log(&exp(&(axis * PI)));
            assert!((w.norm() - PI).abs() < 1e-12);
            // ±axis·π are the same rotation.
            assert!(w.cross(&axis).norm() < 1e-7, "{w}");
        }
    }

    #[test]
    fn lin_is_the_permuted_vee_and_p_is_a_rotation() {
        let r = exp(&Vec3::new(0.2, -0.1, 0.3));
        assert!((lin(r.matrix()) - LIN_FROM_VEE * vee_skew(r.matrix())).norm() < 1e-16);
        assert!(validate(&LIN_FROM_VEE, 1e-15).is_ok());
    }

    #[test]
    fn garbage_matrices_are_errors() {
        let mut m = Mat3::identity();
        m[(1, 2)] = f64::NAN;
        assert_eq!(validate(&m, 1e-6), Err(So3Error::NotFinite));
        assert_eq!(orthonormalize(&m), Err(So3Error::NotFinite));
        let m = Mat3::identity() * 1.1;
        assert_eq!(validate(&m, 1e-6), Err(So3Error::NotOrthonormal));
        let m = Mat3::from_diagonal(&Vec3::new(1.0, 1.0, -1.0));
        assert_eq!(validate(&m, 1e-6), Err(So3Error::Reflection));
        assert_eq!(orthonormalize(&m), Err(So3Error::Reflection));
        assert_eq!(
            orthonormalize(&Mat3::zeros()),
            Err(So3Error::NotOrthonormal)
        );
        let q = Quaternion::new(f64::INFINITY, 0.0, 0.0, 0.0);
        assert_eq!(validate_quat(&q, 1e-6), Err(So3Error::NotFinite));
        let q = Quaternion::new(2.0, 0.0, 0.0, 0.0);
        assert_eq!(validate_quat(&q, 1e-6), Err(So3Error::NotOrthonormal));
    }

    proptest! {
        #[test]
        fn exp_log_round_trip(w in rotvec(PI - 1e-9)) {
            let back = log(&exp(&w));
            prop_assert!((back - w).norm() < 1e-9 * (1.0 + 1.0 / (PI - w.norm()).max(1e-3)), "{w} -> {back}");
            let back_q = log_quat(&exp_quat(&w));
            prop_assert!((back_q - w).norm() < 1e-12);
        }

        #[test]
        fn exp_log_round_trip_near_zero(w in rotvec(1e-4)) {
            prop_assert!((log(&exp(&w)) - w).norm() < 1e-18 + 1e-12 * w.norm());
            prop_assert!((log_quat(&exp_quat(&w)) - w).norm() < 1e-18 + 1e-12 * w.norm());
        }

        #[test]
        fn log_exp_is_identity_near_pi(w in rotvec(1.0), eps in 0.0..1e-3f64) {
            // A rotation within 1e-3 rad of a half turn: log must reproduce it.
            let w = w.normalize() * (PI - eps);
            let r = exp(&w);
            let back = exp(&log(&r));
            prop_assert!(max_abs(&(back.matrix() - r.matrix())) < 1e-12);
            prop_assert!(log(&r).norm() <= PI + 1e-12);
        }

        #[test]
        fn exp_is_a_rotation_and_inverse_cancels(w in vec3(10.0)) {
            let r = exp(&w);
            prop_assert!(validate(r.matrix(), 1e-13).is_ok());
            prop_assert!(max_abs(&(compose(&r, &inverse(&r)).matrix() - Mat3::identity())) < 1e-14);
        }

        #[test]
        fn act_agrees_with_the_matrix_and_the_quaternion(w in vec3(3.0), v in vec3(2.0)) {
            let r = exp(&w);
            let by_quat = exp_quat(&w) * v;
            prop_assert!((act(&r, &v) - r.matrix() * v).norm() < 1e-15);
            prop_assert!((act(&r, &v) - by_quat).norm() < 1e-13);
        }

        #[test]
        fn lin_agrees_with_log_to_third_order(w in rotvec(0.3)) {
            // lin(exp(ω) − I) = P ω + O(|ω|³), the O term being ≤ |ω|³/6.
            let l = lin(exp(&w).matrix());
            let err = (l - LIN_FROM_VEE * w).norm();
            let t = w.norm();
            prop_assert!(err <= t * t * t / 6.0 + 1e-15, "err {err} at |w| {t}");
        }

        #[test]
        fn plus_minus_between(a in vec3(3.0), d in rotvec(PI - 1e-6)) {
            let ra = exp(&a);
            let rb = plus(&ra, &d);
            prop_assert!((minus(&rb, &ra) - d).norm() < 1e-8);
            prop_assert!(max_abs(&(compose(&ra, &between(&ra, &rb)).matrix() - rb.matrix())) < 1e-14);
            // Ad: R exp(δ) = exp(Rδ) R.
            let lhs = ra * exp(&d);
            let rhs = exp(&(adjoint(&ra) * d)) * ra;
            prop_assert!(max_abs(&(lhs.matrix() - rhs.matrix())) < 1e-13);
        }

        #[test]
        fn right_jacobian_agrees_with_finite_differences(w in rotvec(3.0)) {
            // exp(ω + h e_i) ≈ exp(ω) exp(h J_r e_i): compare column i with a central difference.
            let jr = right_jacobian(&w);
            let h = 1e-6;
            for i in 0..3 {
                let mut e = Vec3::zeros();
                e[i] = h;
                let fwd = log(&(exp(&w).transpose() * exp(&(w + e))));
                let bwd = log(&(exp(&w).transpose() * exp(&(w - e))));
                let col = (fwd - bwd) / (2.0 * h);
                prop_assert!((col - jr.column(i)).norm() < 1e-7, "col {i}: {col} vs {}", jr.column(i));
            }
            let prod = jr * right_jacobian_inv(&w);
            prop_assert!(max_abs(&(prod - Mat3::identity())) < 1e-10);
        }

        #[test]
        fn inverse_right_jacobian_agrees_with_finite_differences(w in rotvec(3.0)) {
            // log(exp(ω) exp(h e_i)) ≈ ω + h J_r⁻¹(ω) e_i.
            let jinv = right_jacobian_inv(&w);
            let h = 1e-6;
            for i in 0..3 {
                let mut e = Vec3::zeros();
                e[i] = h;
                let col = (log(&(exp(&w) * exp(&e))) - log(&(exp(&w) * exp(&-e)))) / (2.0 * h);
                prop_assert!((col - jinv.column(i)).norm() < 1e-6, "col {i}: {col} vs {}", jinv.column(i));
            }
        }

        #[test]
        fn right_jacobian_near_zero(w in rotvec(2e-3)) {
            let prod = right_jacobian(&w) * right_jacobian_inv(&w);
            prop_assert!(max_abs(&(prod - Mat3::identity())) < 1e-14);
        }

        #[test]
        fn orthonormalize_repairs_near_rotations(w in vec3(3.0), noise in vec3(1e-3)) {
            let r = exp(&w);
            let mut m = *r.matrix();
            m[(0, 1)] += noise.x;
            m[(1, 2)] += noise.y;
            m[(2, 0)] += noise.z;
            let fixed = orthonormalize(&m);
            prop_assert!(fixed.is_ok());
            if let Ok(f) = fixed {
                prop_assert!(validate(f.matrix(), 1e-14).is_ok());
                prop_assert!(minus(&f, &r).norm() < 3e-3);
            }
        }

        #[test]
        fn garbage_never_gives_nan(m in proptest::array::uniform9(prop_oneof![
            -2.0..2.0f64, Just(f64::NAN), Just(f64::INFINITY), Just(0.0)])) {
            let m = Mat3::from_row_slice(&m);
            if let Ok(r) = validate(&m, 1e-6) {
                prop_assert!(log(&r).iter().all(|v| v.is_finite()));
            }
            if let Ok(r) = orthonormalize(&m) {
                prop_assert!(r.matrix().iter().all(|v| v.is_finite()));
                prop_assert!(log(&r).iter().all(|v| v.is_finite()));
            }
            // log of anything finite stays finite, even off the manifold.
            if m.iter().all(|v| v.is_finite()) {
                prop_assert!(log_mat(&m).iter().all(|v| v.is_finite()));
            }
        }
    }
}
