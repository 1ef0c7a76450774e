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

/// A rotation vector with a random direction and a length log-uniform in [1e-9, 1e-3]: on
/// both sides of [`SMALL_ANGLE_RAD`], where a threshold or a truncated series would show.
fn near_identity() -> impl Strategy<Value = Vec3> {
    (vec3(1.0), -9.0..-3.0f64).prop_filter_map("axis", |(a, e)| {
        let n = a.norm();
        (n > 1e-3).then(|| a * (10f64.powf(e) / n))
    })
}

/// References for θ ≤ 1e-3: the series to the θ⁶ term, whose first dropped term is below
/// 1e-25 relative there: `(sin θ/θ, (1 − cos θ)/θ², (θ − sin θ)/θ³, 1/θ² − cot(θ/2)/(2θ))`.
fn reference_coeffs(theta_sq: f64) -> [f64; 4] {
    let t = theta_sq;
    [
        1.0 - t / 6.0 + t * t / 120.0 - t * t * t / 5040.0,
        0.5 - t / 24.0 + t * t / 720.0 - t * t * t / 40320.0,
        1.0 / 6.0 - t / 120.0 + t * t / 5040.0 - t * t * t / 362880.0,
        1.0 / 12.0 + t / 720.0 + t * t / 30240.0 + t * t * t / 1209600.0,
    ]
}

const EPS: f64 = f64::EPSILON;

mod laws;

proptest! {
    #[test]
    fn the_fused_forms_are_the_plain_ones_bit_for_bit(v in prop_oneof![near_identity(), vec3(10.0)]) {
        let (r, j) = exp_and_right_jacobian(&v);
        let (r2, ji) = exp_and_right_jacobian_inv(&v);
        prop_assert_eq!(r, exp(&v));
        prop_assert_eq!(r2, exp(&v));
        prop_assert_eq!(j, right_jacobian(&v));
        prop_assert_eq!(ji, right_jacobian_inv(&v));
    }
}

#[test]
fn the_inverse_jacobian_saturates_below_two_pi() {
    for t in [2.0 * PI - 1e-7, 2.0 * PI, 7.0, 1e6] {
        let m = right_jacobian_inv(&(Vec3::new(0.6, 0.0, 0.8) * t));
        assert!(m.iter().all(|v| v.is_finite()), "{t}: {m}");
    }
}
