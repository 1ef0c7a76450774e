//! One arm's five Rajagopal coordinates (`arm_flex, arm_add, arm_rot, elbow_flex, pro_sup`)
//! fitted so that the model's humerus and radius together come as close as they can to
//! ubk's upper arm and forearm.
//!
//! # Why a fit
//!
//! The shoulder's three coordinates alone rebuild the humerus exactly, but the model's
//! forearm turns about an elbow axis ≈ 13° from ubk's hinge: with `elbow_flex` alone the
//! radius is off by up to 25° at full flexion. The radioulnar joint (`pro_sup`, a real
//! coordinate of the model) takes off the twist part of that error, and a small turn of the
//! humerus (mostly `arm_rot`) the swing part, at the price of a small humerus error. The
//! fit balances the two.
//!
//! # The problem
//!
//! With `T` the torso, `H` and `F` ubk's humerus and radius (all `ground_from_body`) and
//! `x` the five coordinates, the model's bodies are the chain
//! `h(x) = T · R(a₁, x₁) R(a₂, x₂) R(a₃, x₃)` and `f(x) = h(x) · R(a₄, x₄) R(a₅, x₅)`
//! ([`chain_axes`]), and the fit minimises
//!
//! `w_h · |log(Hᵀ h(x))|² + w_f · |log(Fᵀ f(x))|²`, `x₅` within [`PRO_SUP_RANGE_RAD`],
//!
//! the weighted sum of the two bodies' squared angle errors. The weights
//! ([`HUMERUS_WEIGHT`], [`RADIUS_WEIGHT`]) are equal: each body is measured by one IMU of the
//! same kind, and OpenSense's IMU inverse kinematics weighs every IMU's orientation alike
//! by default (Simbody's `OrientationSensors`, weight 1), so the `.mot` and OpenSense's IK
//! of the same take's `.sto` aim at the same compromise. `pro_sup` is kept within the
//! model's range because the model clamps it (OpenSim's own IK never leaves it). The
//! other coordinates are not bounded (the export writes poses outside the model's ranges
//! as computed).
//!
//! # The solver
//!
//! Levenberg–Marquardt (Gauss–Newton with a damping that only grows when a step fails to
//! lower the cost) from the closed-form values, with the exact Jacobian of the log
//! residuals (`J_r⁻¹(r) ω`, `ω` each coordinate's axis in the body frame) and the bound on
//! `pro_sup` as an active set (a step that would leave the range is re-solved with
//! `pro_sup` at the bound). Only steps that lower the cost are taken, so the fit is never
//! worse than its start; anything non-finite, or a singular system, returns the start
//! flagged ([`ArmFit::fitted`] false). Every frame is fitted from its own closed form, so
//! the result depends on that frame alone and is deterministic.

use super::{ELBOW_OFFSET_XYZ_RAD, RADIOULNAR_OFFSET_XYZ_RAD, body_fixed_xyz, mirrored_for};
use nalgebra::{Matrix4, Matrix5, SMatrix, Vector4, Vector5, Vector6};
use ubk_core::model::Side;
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};

/// The weight of the humerus's squared angle error in the fit (see the module docs).
pub const HUMERUS_WEIGHT: f64 = 1.0;

/// The weight of the radius's squared angle error in the fit (see the module docs).
pub const RADIUS_WEIGHT: f64 = 1.0;

/// The range of `pro_sup_r` and `pro_sup_l` in `Rajagopal_2015.osim`, radians (clamped in
/// the model): 0 … π/2 (the file writes 1.57079633).
pub const PRO_SUP_RANGE_RAD: [f64; 2] = [0.0, core::f64::consts::FRAC_PI_2];

/// The most iterations of the fit; it converges in far fewer (about 5 to 10).
const MAX_ITERATIONS: usize = 40;

/// The fit stops once a step is shorter than this, radians: three orders of magnitude below
/// what the `.mot` writes (degrees to four decimals, 1.7e-6 rad).
const STEP_TOLERANCE_RAD: f64 = 1e-9;

/// The damping's start, and its floor after successful steps (relative to nothing: the
/// normal matrix is of order 1, the axes being unit vectors).
const DAMPING_START: f64 = 1e-6;
const DAMPING_FLOOR: f64 = 1e-12;

/// Past this damping the fit has no step that lowers the cost: it is at its minimum.
const DAMPING_CEILING: f64 = 1e8;

/// One arm's fitted coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmFit {
    /// `arm_flex, arm_add, arm_rot, elbow_flex, pro_sup`, radians.
    pub coordinates_rad: [f64; 5],
    /// False when the fit could not run (non-finite input or a singular system): the
    /// coordinates are then the start, unchanged.
    pub fitted: bool,
    /// The cost (see the module docs) at the start, rad².
    pub start_cost_rad2: f64,
    /// The cost at the result, rad²; never above `start_cost_rad2`.
    pub cost_rad2: f64,
    /// The residual evaluations the fit took (each one chain and two logarithms).
    pub evaluations: usize,
}

/// The five axes of one arm's chain, each in the frame it turns in: the shoulder's Z, X, Y
/// (−X, −Y on the left, as the model defines `acromial_l`), the elbow axis in the humerus
/// and the radioulnar axis in the ulna (Z of each PinJoint's offset frames).
pub fn chain_axes(side: Side) -> [Vec3; 5] {
    let mirror = match side {
        Side::Right => 1.0,
        Side::Left => -1.0,
    };
    [
        Vec3::z(),
        mirror * Vec3::x(),
        mirror * Vec3::y(),
        body_fixed_xyz(mirrored_for(side, ELBOW_OFFSET_XYZ_RAD)) * Vec3::z(),
        body_fixed_xyz(mirrored_for(side, RADIOULNAR_OFFSET_XYZ_RAD)) * Vec3::z(),
    ]
}

/// The model's `(ground_from_humerus, ground_from_radius)` for `coordinates_rad` (`arm_flex,
/// arm_add, arm_rot, elbow_flex, pro_sup`) under `ground_from_torso`.
pub fn arm_bodies(
    side: Side,
    ground_from_torso: &Quat,
    coordinates_rad: &[f64; 5],
) -> (Quat, Quat) {
    let turns = turns(&chain_axes(side), coordinates_rad);
    let humerus = ground_from_torso * turns[0] * turns[1] * turns[2];
    let radius = humerus * turns[3] * turns[4];
    (humerus, radius)
}

/// Each coordinate's rotation about its axis.
fn turns(axes: &[Vec3; 5], coordinates_rad: &[f64; 5]) -> [Quat; 5] {
    core::array::from_fn(|i| so3::exp_quat(&(axes[i] * coordinates_rad[i])))
}

/// The fit's targets: ubk's bodies, `ground_from_body`.
struct Targets {
    torso: Quat,
    humerus_inverse: Quat,
    radius_inverse: Quat,
    /// `[w_h, w_f]`.
    weights: [f64; 2],
}

/// The weighted residuals (humerus then radius, each `√w · log(target⁻¹ · model)`) and
/// their Jacobian with respect to the five coordinates.
fn residuals(
    axes: &[Vec3; 5],
    targets: &Targets,
    x: &[f64; 5],
) -> (Vector6<f64>, SMatrix<f64, 6, 5>) {
    let [w_h, w_f] = targets.weights;
    let t = turns(axes, x);
    let humerus = targets.torso * t[0] * t[1] * t[2];
    let radius = humerus * t[3] * t[4];
    let r_h = so3::log_quat(&(targets.humerus_inverse * humerus));
    let r_f = so3::log_quat(&(targets.radius_inverse * radius));
    // Each coordinate's axis in the humerus frame (the shoulder's) and in the radius frame:
    // turning coordinate i by ε turns a body by ε about that axis seen from the body.
    let in_humerus = [
        (t[1] * t[2]).inverse() * axes[0],
        t[2].inverse() * axes[1],
        axes[2],
    ];
    let humerus_from_radius = t[3] * t[4];
    let in_radius: [Vec3; 5] = [
        humerus_from_radius.inverse() * in_humerus[0],
        humerus_from_radius.inverse() * in_humerus[1],
        humerus_from_radius.inverse() * in_humerus[2],
        t[4].inverse() * axes[3],
        axes[4],
    ];
    let (s_h, s_f) = (w_h.sqrt(), w_f.sqrt());
    let jr_h = so3::right_jacobian_inv(&r_h) * s_h;
    let jr_f = so3::right_jacobian_inv(&r_f) * s_f;
    let mut r = Vector6::zeros();
    r.fixed_rows_mut::<3>(0).copy_from(&(r_h * s_h));
    r.fixed_rows_mut::<3>(3).copy_from(&(r_f * s_f));
    let mut j = SMatrix::<f64, 6, 5>::zeros();
    for (i, w) in in_humerus.iter().enumerate() {
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&(jr_h * w));
    }
    for (i, w) in in_radius.iter().enumerate() {
        j.fixed_view_mut::<3, 1>(3, i).copy_from(&(jr_f * w));
    }
    (r, j)
}

/// The damped Gauss–Newton step from `x`, with `pro_sup` (the fifth) kept in its range:
/// a step that would leave it is solved again with `pro_sup` moved to the bound and the
/// other four fitted to that. `None` if the system is singular.
fn bounded_step(
    normal: &Matrix5<f64>,
    gradient: &Vector5<f64>,
    damping: f64,
    pro_sup_rad: f64,
) -> Option<Vector5<f64>> {
    let a = normal + Matrix5::identity() * damping;
    let step = a.cholesky()?.solve(&(-gradient));
    let [lo, hi] = PRO_SUP_RANGE_RAD;
    let target = pro_sup_rad + step[4];
    if (lo..=hi).contains(&target) {
        return Some(step);
    }
    let fixed = target.clamp(lo, hi) - pro_sup_rad;
    let a11: Matrix4<f64> = a.fixed_view::<4, 4>(0, 0).into_owned();
    let rhs: Vector4<f64> =
        -gradient.fixed_rows::<4>(0).into_owned() - a.fixed_view::<4, 1>(0, 4) * fixed;
    let rest = a11.cholesky()?.solve(&rhs);
    Some(Vector5::new(rest[0], rest[1], rest[2], rest[3], fixed))
}

/// Fits one arm's coordinates from `start` (the closed-form values; its `pro_sup` is moved
/// into the model's range first) to ubk's bodies `ground_from_torso`, `ground_from_humerus`
/// and `ground_from_radius`, with the weights [`HUMERUS_WEIGHT`] and [`RADIUS_WEIGHT`] (see
/// the module docs).
pub fn fit_arm(
    side: Side,
    ground_from_torso: &Quat,
    ground_from_humerus: &Quat,
    ground_from_radius: &Quat,
    start: [f64; 5],
) -> ArmFit {
    fit_arm_weighted(
        side,
        ground_from_torso,
        ground_from_humerus,
        ground_from_radius,
        start,
        [HUMERUS_WEIGHT, RADIUS_WEIGHT],
    )
}

/// [`fit_arm`] with other weights `[w_h, w_f]` (finite, positive), to see the trade-off
/// between the two bodies; non-finite or non-positive weights return the start, flagged.
pub fn fit_arm_weighted(
    side: Side,
    ground_from_torso: &Quat,
    ground_from_humerus: &Quat,
    ground_from_radius: &Quat,
    start: [f64; 5],
    weights: [f64; 2],
) -> ArmFit {
    let unfitted = ArmFit {
        coordinates_rad: start,
        fitted: false,
        start_cost_rad2: f64::NAN,
        cost_rad2: f64::NAN,
        evaluations: 0,
    };
    let finite = |q: &Quat| q.coords.iter().all(|v| v.is_finite());
    if !start.iter().all(|v| v.is_finite())
        || !weights.iter().all(|w| w.is_finite() && *w > 0.0)
        || ![ground_from_torso, ground_from_humerus, ground_from_radius]
            .into_iter()
            .all(finite)
    {
        return unfitted;
    }
    let axes = chain_axes(side);
    let targets = Targets {
        torso: *ground_from_torso,
        humerus_inverse: ground_from_humerus.inverse(),
        radius_inverse: ground_from_radius.inverse(),
        weights,
    };
    let mut x = start;
    x[4] = x[4].clamp(PRO_SUP_RANGE_RAD[0], PRO_SUP_RANGE_RAD[1]);
    let (start_r, _) = residuals(&axes, &targets, &start);
    let start_cost = start_r.norm_squared();
    let (mut r, mut j) = residuals(&axes, &targets, &x);
    let mut cost = r.norm_squared();
    if !start_cost.is_finite() || !cost.is_finite() {
        return unfitted;
    }
    // Moving pro_sup into the range may have raised the cost: the fit starts from the
    // clamped values all the same (the start itself is outside the model's range).
    let mut damping = DAMPING_START;
    let mut evaluations = 2;
    for _ in 0..MAX_ITERATIONS {
        let normal = j.transpose() * j;
        let gradient = j.transpose() * r;
        let Some(step) = bounded_step(&normal, &gradient, damping, x[4]) else {
            return unfitted;
        };
        if !step.iter().all(|v| v.is_finite()) {
            return unfitted;
        }
        let mut trial = x;
        for (v, s) in trial.iter_mut().zip(step.iter()) {
            *v += s;
        }
        // Rounding may leave pro_sup a hair outside its range.
        trial[4] = trial[4].clamp(PRO_SUP_RANGE_RAD[0], PRO_SUP_RANGE_RAD[1]);
        let (trial_r, trial_j) = residuals(&axes, &targets, &trial);
        evaluations += 1;
        let trial_cost = trial_r.norm_squared();
        if trial_cost.is_finite() && trial_cost < cost {
            (x, r, j, cost) = (trial, trial_r, trial_j, trial_cost);
            damping = (damping / 10.0).max(DAMPING_FLOOR);
            if step.norm() < STEP_TOLERANCE_RAD {
                break;
            }
        } else {
            if step.norm() < STEP_TOLERANCE_RAD {
                break;
            }
            damping *= 10.0;
            if damping > DAMPING_CEILING {
                break;
            }
        }
    }
    ArmFit {
        coordinates_rad: x,
        fitted: true,
        start_cost_rad2: start_cost,
        cost_rad2: cost,
        evaluations,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(side: Side) -> (Quat, [f64; 5]) {
        let torso = so3::exp_quat(&Vec3::new(0.1, -0.3, 0.2));
        let x = match side {
            Side::Right => [0.4, -0.5, 0.3, 1.1, 0.6],
            Side::Left => [-0.2, -0.9, -0.4, 0.7, 0.2],
        };
        (torso, x)
    }

    #[test]
    fn the_jacobian_is_the_derivative_of_the_residuals() {
        for side in Side::ALL {
            let (torso, x) = pose(side);
            // Targets away from the chain, so that the residuals are not small.
            let (h, f) = arm_bodies(side, &torso, &x);
            let targets = Targets {
                torso,
                humerus_inverse: (h * so3::exp_quat(&Vec3::new(0.2, 0.1, -0.15))).inverse(),
                radius_inverse: (f * so3::exp_quat(&Vec3::new(-0.1, 0.25, 0.3))).inverse(),
                weights: [1.0, 2.0],
            };
            let axes = chain_axes(side);
            let (_, j) = residuals(&axes, &targets, &x);
            let eps = 1e-6;
            for i in 0..5 {
                let mut up = x;
                let mut down = x;
                up[i] += eps;
                down[i] -= eps;
                let numeric = (residuals(&axes, &targets, &up).0
                    - residuals(&axes, &targets, &down).0)
                    / (2.0 * eps);
                let err = (numeric - j.column(i)).norm();
                assert!(err < 1e-8, "{side:?} column {i}: {err:e}");
            }
        }
    }

    #[test]
    fn a_pose_the_model_can_take_is_found_exactly() {
        for side in Side::ALL {
            let (torso, x) = pose(side);
            let (h, f) = arm_bodies(side, &torso, &x);
            // From a start well off: the shoulder and elbow 0.2 rad away, pro_sup at 0.
            let start = [x[0] + 0.2, x[1] - 0.2, x[2] + 0.2, x[3] - 0.2, 0.0];
            let fit = fit_arm(side, &torso, &h, &f, start);
            assert!(fit.fitted);
            for (got, want) in fit.coordinates_rad.iter().zip(x) {
                assert!((got - want).abs() < 1e-9, "{side:?}: {fit:?} vs {x:?}");
            }
            assert!(
                fit.cost_rad2 < 1e-20 && fit.start_cost_rad2 > 1e-2,
                "{fit:?}"
            );
        }
    }

    #[test]
    fn pro_sup_stays_in_the_models_range() {
        for side in Side::ALL {
            let (torso, mut x) = pose(side);
            // A pose that needs pro_sup −0.5 rad: the fit stops at the bound, 0.
            x[4] = -0.5;
            let (h, f) = arm_bodies(side, &torso, &x);
            let fit = fit_arm(side, &torso, &h, &f, x);
            assert!(fit.fitted);
            assert_eq!(fit.coordinates_rad[4], PRO_SUP_RANGE_RAD[0], "{fit:?}");
            assert!(fit.cost_rad2 > 0.0 && fit.cost_rad2.is_finite(), "{fit:?}");
        }
    }

    #[test]
    fn non_finite_input_returns_the_start_flagged() {
        let (torso, x) = pose(Side::Right);
        let (h, _) = arm_bodies(Side::Right, &torso, &x);
        let nan = Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
        let fit = fit_arm(Side::Right, &torso, &h, &nan, x);
        assert!(!fit.fitted);
        assert_eq!(fit.coordinates_rad, x);
        let mut start = x;
        start[3] = f64::NAN;
        let fit = fit_arm(Side::Right, &torso, &h, &h, start);
        assert!(!fit.fitted && fit.coordinates_rad[0] == x[0]);
    }
}
