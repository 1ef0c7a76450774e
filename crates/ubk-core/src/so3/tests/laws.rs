//! The group laws of SO(3), checked by one macro over every exp/log/Jacobian implementation of
//! `so3` (after manif's `common_tester.h`): exactly at the identity, at fixed points near it and
//! at and around every threshold a closed form switches at, and at random points up to π.
//!
//! The laws, for a tangent vector `v` (θ = |v|) and a rotation `R`:
//! - `exp(v)` is a rotation, of angle θ;
//! - `log(exp(v)) = v` (θ < π) and `exp(log(R)) = R`;
//! - `J_r(v) J_r⁻¹(v) = I`;
//! - to second order, `exp(v + δ) = exp(v) exp(J_r(v) δ)` and
//!   `exp(v + J_r⁻¹(v) δ) = exp(v) exp(δ)`, checked as an error below `|δ|²`;
//! - `J_l(v) = J_r(−v)`: to second order `exp(v + δ) = exp(J_r(−v) δ) exp(v)`, and
//!   `J_r(−v) = exp(v) J_r(v)` (`J_l = Ad_R J_r`, and on SO(3) `Ad_R = R`);
//! - the adjoint, `R exp(v) Rᵀ = exp(R v)`;
//! - below 1e-3, the closed forms' coefficients equal their series to a few ε.

use super::*;
use proptest::test_runner::TestCaseError;

/// The angles (rad) where a law could break: 0, the decades near the identity, every switch
/// point with the floats next to it and points 1e-6 relative on either side — the Taylor
/// threshold [`SMALL_ANGLE_RAD`], the matrix log's (on sin θ) and the quaternion log's (on
/// 2 sin(θ/2)), the matrix log's change of axis formula at cos θ = −0.9 — and near π.
fn fixed_angles() -> Vec<f64> {
    let up = |x: f64| f64::from_bits(x.to_bits() + 1);
    let down = |x: f64| f64::from_bits(x.to_bits() - 1);
    let mut angles = vec![
        0.0,
        1e-12,
        1e-9,
        1e-6,
        1e-3,
        0.1,
        1.0,
        2.0,
        3.0,
        PI - 1e-3,
        PI - 1e-6,
        PI - 1e-9,
        PI,
    ];
    let switches = [
        SMALL_ANGLE_RAD,
        SMALL_ANGLE_RAD.asin(),
        2.0 * (0.5 * SMALL_ANGLE_RAD).asin(),
        (-0.9f64).acos(),
    ];
    for x in switches {
        angles.extend([
            down(down(x)),
            down(x),
            x,
            up(x),
            up(up(x)),
            x * (1.0 - 1e-6),
            x * (1.0 + 1e-6),
        ]);
    }
    angles
}

/// Directions for the fixed points: the axes (where |v| is exact) and two oblique ones.
fn fixed_axes() -> [Vec3; 5] {
    [
        Vec3::x(),
        Vec3::y(),
        Vec3::z(),
        Vec3::new(0.3, -0.5, 0.8).normalize(),
        Vec3::new(-1.0, 1.0, 1.0).normalize(),
    ]
}

/// Rotation vectors with |v| = π − 10^e, e ∈ [−9, −1]: where the log reads the axis from the
/// symmetric part and the coordinates are about to wrap.
fn near_pi() -> impl Strategy<Value = Vec3> {
    (vec3(1.0), -9.0..-1.0f64).prop_filter_map("axis", |(a, e)| {
        let n = a.norm();
        (n > 1e-3).then(|| a * ((PI - 10f64.powf(e)) / n))
    })
}

/// The perturbation sizes of the second-order laws. Their bound is `|δ|² + 16ε`: the error
/// measured is at most 0.4 |δ|² for |v| ≤ π, so a Jacobian wrong by more than about |δ| (1e-5
/// at the smaller step) fails it.
const STEPS: [f64; 2] = [1e-3, 1e-5];

/// Directions of the perturbations `δ`.
fn step_directions(v: &Vec3) -> [Vec3; 4] {
    let along = if v.norm() > 0.0 {
        v.normalize()
    } else {
        Vec3::x()
    };
    [Vec3::x(), Vec3::y(), Vec3::new(0.6, 0.0, -0.8), along]
}

/// One law at `v`: its error `err` within `tol` (a NaN fails).
fn law(name: &str, v: &Vec3, err: f64, tol: f64) -> Result<(), TestCaseError> {
    if err <= tol {
        Ok(())
    } else {
        Err(TestCaseError::fail(format!(
            "{name} at v = {:e}: {err:e} > {tol:e}",
            v.transpose()
        )))
    }
}

/// The laws for one implementation of SO(3): its group type `G`, `exp`, `log`, `compose`,
/// `inverse`, a reading as a matrix `to_mat` (for comparisons and the action), and the right
/// Jacobian and its inverse. `matrix exp = …` is the short form for an exp to [`RotMat`].
macro_rules! so3_laws {
    ($name:ident, G = $g:ty, exp = $exp:expr, log = $log:expr, compose = $compose:expr,
     inverse = $inverse:expr, to_mat = $to_mat:expr, jr = $jr:expr,
     jr_inv = $jr_inv:expr $(,)?) => {
        mod $name {
            use super::*;

            fn exp_(v: &Vec3) -> $g {
                ($exp)(v)
            }
            fn log_(r: &$g) -> Vec3 {
                ($log)(r)
            }
            fn compose_(a: &$g, b: &$g) -> $g {
                ($compose)(a, b)
            }
            fn inverse_(a: &$g) -> $g {
                ($inverse)(a)
            }
            fn mat(a: &$g) -> Mat3 {
                ($to_mat)(a)
            }
            fn jr(v: &Vec3) -> Mat3 {
                ($jr)(v)
            }
            fn jr_inv(v: &Vec3) -> Mat3 {
                ($jr_inv)(v)
            }
            /// `|log(b⁻¹ a)|`: the angle between two rotations.
            fn distance(a: &$g, b: &$g) -> f64 {
                log_(&compose_(&inverse_(b), a)).norm()
            }

            /// Every law at `v`; `w` is the rotation vector of the adjoint law's `R`.
            fn check(v: &Vec3, w: &Vec3) -> Result<(), TestCaseError> {
                let t = v.norm();
                let r = exp_(v);
                let m = mat(&r);
                let orthonormal = max_abs(&(m.transpose() * m - Mat3::identity()));
                law("exp is orthonormal", v, orthonormal, 16.0 * EPS)?;
                law("exp is proper", v, 1.0 - m.determinant(), 16.0 * EPS)?;
                law("angle of exp", v, (angle_mat(&m) - t).abs(), 8.0 * EPS * t)?;

                if t < PI {
                    law("log of exp", v, (log_(&r) - v).norm(), 8.0 * EPS * t)?;
                }
                let again = mat(&exp_(&log_(&r)));
                law("exp of log", v, max_abs(&(again - m)), 16.0 * EPS)?;

                let (j, ji) = (jr(v), jr_inv(v));
                law(
                    "J_r J_r⁻¹ = I",
                    v,
                    max_abs(&(j * ji - Mat3::identity())),
                    8.0 * EPS,
                )?;
                law(
                    "J_r⁻¹ J_r = I",
                    v,
                    max_abs(&(ji * j - Mat3::identity())),
                    8.0 * EPS,
                )?;
                // J_l = J_r(−v) = Ad_R J_r(v) = R J_r(v), so J_l⁻¹ = J_r⁻¹(−v) = J_r⁻¹(v) Rᵀ.
                let jl = jr(&-v);
                law("J_r(−v) = R J_r(v)", v, max_abs(&(jl - m * j)), 16.0 * EPS)?;
                let jl_inv = jr_inv(&-v);
                law(
                    "J_r⁻¹(−v) = J_r⁻¹(v) Rᵀ",
                    v,
                    max_abs(&(jl_inv - ji * m.transpose())),
                    16.0 * EPS,
                )?;

                for u in step_directions(v) {
                    for h in STEPS {
                        let d = u * h;
                        let tol = h * h + 16.0 * EPS;
                        let moved = exp_(&(v + d));
                        let right = distance(&moved, &compose_(&r, &exp_(&(j * d))));
                        law("exp(v + δ) = exp(v) exp(J_r δ)", v, right, tol)?;
                        let left = distance(&moved, &compose_(&exp_(&(jl * d)), &r));
                        law("exp(v + δ) = exp(J_r(−v) δ) exp(v)", v, left, tol)?;
                        let inv = distance(&exp_(&(v + ji * d)), &compose_(&r, &exp_(&d)));
                        law("exp(v + J_r⁻¹ δ) = exp(v) exp(δ)", v, inv, tol)?;
                    }
                }

                let big_r = exp_(w);
                let lhs = compose_(&compose_(&big_r, &r), &inverse_(&big_r));
                let rhs = exp_(&(mat(&big_r) * v));
                law(
                    "R exp(v) Rᵀ = exp(R v)",
                    v,
                    max_abs(&(mat(&lhs) - mat(&rhs))),
                    32.0 * EPS,
                )?;

                if t > 0.0 && t <= 1e-3 {
                    // exp = I + a[v]× + b[v]×², J_r = I − b[v]× + β[v]×²,
                    // J_r⁻¹ = I + ½[v]× + γ[v]×²: the skew parts are relative checks of a and b,
                    // the symmetric parts (of size θ²) absolute checks of β and γ.
                    let [a, b, beta, gamma] = reference_coeffs(t * t);
                    let h2 = hat(v) * hat(v);
                    law("exp's a", v, (vee_skew(&m) - v * a).norm(), 4.0 * EPS * t)?;
                    law("J_r's b", v, (vee_skew(&j) + v * b).norm(), 4.0 * EPS * t)?;
                    let sym = (j + j.transpose()) * 0.5 - Mat3::identity();
                    law("J_r's β", v, max_abs(&(sym - h2 * beta)), 4.0 * EPS)?;
                    law(
                        "J_r⁻¹'s ½",
                        v,
                        (vee_skew(&ji) - v * 0.5).norm(),
                        2.0 * EPS * t,
                    )?;
                    let sym = (ji + ji.transpose()) * 0.5 - Mat3::identity();
                    law("J_r⁻¹'s γ", v, max_abs(&(sym - h2 * gamma)), 4.0 * EPS)?;
                }
                Ok(())
            }

            #[test]
            fn at_the_identity_everything_is_exact() {
                let zero = Vec3::zeros();
                assert_eq!(mat(&exp_(&zero)), Mat3::identity());
                assert_eq!(log_(&exp_(&zero)), zero);
                assert_eq!(jr(&zero), Mat3::identity());
                assert_eq!(jr_inv(&zero), Mat3::identity());
            }

            #[test]
            fn the_laws_hold_at_every_fixed_point() {
                let rotations = [Vec3::zeros(), Vec3::new(0.4, -1.1, 2.5), Vec3::z() * PI];
                for t in fixed_angles() {
                    for axis in fixed_axes() {
                        for w in &rotations {
                            if let Err(e) = check(&(axis * t), w) {
                                panic!("{e}");
                            }
                        }
                    }
                }
            }

            proptest! {
                #[test]
                fn the_laws_hold_near_the_identity(v in near_identity(), w in vec3(3.0)) {
                    check(&v, &w)?;
                }

                #[test]
                fn the_laws_hold_at_random_points(v in rotvec(PI), w in vec3(3.0)) {
                    check(&v, &w)?;
                }

                #[test]
                fn the_laws_hold_near_pi(v in near_pi(), w in vec3(3.0)) {
                    check(&v, &w)?;
                }

                #[test]
                fn exp_of_log_is_the_rotation_beyond_pi(v in vec3(10.0)) {
                    let r = exp_(&v);
                    prop_assert!(max_abs(&(mat(&exp_(&log_(&r))) - mat(&r))) <= 16.0 * EPS);
                    prop_assert!(log_(&r).norm() <= PI);
                }
            }
        }
    };
    // A rotation-matrix implementation of exp: compared through `so3`'s log, compose and inverse.
    ($name:ident, matrix exp = $exp:expr, jr = $jr:expr, jr_inv = $jr_inv:expr $(,)?) => {
        so3_laws!(
            $name,
            G = RotMat,
            exp = $exp,
            log = log,
            compose = compose,
            inverse = inverse,
            to_mat = |r: &RotMat| *r.matrix(),
            jr = $jr,
            jr_inv = $jr_inv,
        );
    };
}

so3_laws!(
    matrix,
    matrix exp = exp,
    jr = right_jacobian,
    jr_inv = right_jacobian_inv,
);

so3_laws!(
    quaternion,
    G = Quat,
    exp = exp_quat,
    log = log_quat,
    compose = |a: &Quat, b: &Quat| a * b,
    inverse = |a: &Quat| a.inverse(),
    to_mat = |q: &Quat| *q.to_rotation_matrix().matrix(),
    jr = right_jacobian,
    jr_inv = right_jacobian_inv,
);

// The fused forms (the IK's exp + J_r⁻¹, and exp + J_r), whose exps are equal bit for bit
// (`the_fused_forms_are_the_plain_ones_bit_for_bit`).
so3_laws!(
    fused,
    matrix exp = |v: &Vec3| exp_and_right_jacobian_inv(v).0,
    jr = |v: &Vec3| exp_and_right_jacobian(v).1,
    jr_inv = |v: &Vec3| exp_and_right_jacobian_inv(v).1,
);

so3_laws!(
    unit_axis,
    // exp(v) as a hinge about v/|v| by |v| (about x at v = 0).
    matrix exp = |v: &Vec3| {
        let t = v.norm();
        let axis = if t > 0.0 { v / t } else { Vec3::x() };
        exp_unit_axis(&axis, t)
    },
    jr = right_jacobian,
    jr_inv = right_jacobian_inv,
);

#[test]
fn the_fused_forms_are_the_plain_ones_bit_for_bit_at_every_fixed_point() {
    for t in fixed_angles() {
        for axis in fixed_axes() {
            let v = axis * t;
            let (r, j) = exp_and_right_jacobian(&v);
            let (r2, ji) = exp_and_right_jacobian_inv(&v);
            assert_eq!(r, exp(&v), "{v}");
            assert_eq!(r2, exp(&v), "{v}");
            assert_eq!(j, right_jacobian(&v), "{v}");
            assert_eq!(ji, right_jacobian_inv(&v), "{v}");
        }
    }
}
