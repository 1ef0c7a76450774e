//! Clinical joint angles from the solver's joint variables (a documented conversion; the
//! solver's state stays in exponential coordinates).
//!
//! # Shoulder: flexion → abduction → internal rotation (intrinsic Y-X′-Z″)
//!
//! `torso_from_upper_arm = R_y(−flexion) · R_x(±abduction) · R_z(±internal rotation)`, axes of
//! the torso frame (x anterior, y left, z superior), signs per side so that every angle means
//! the same motion on both arms:
//!
//! - **flexion** (+) swings the arm forward, extension is negative;
//! - **abduction** (+) swings the arm away from the body's midline (right: `R_x(−θ)`, left:
//!   `R_x(+θ)`), adduction is negative;
//! - **internal rotation** (+) turns the humerus about its long axis so that a flexed forearm
//!   moves toward the belly (right: `R_z(+θ)`, left: `R_z(−θ)`), external is negative.
//!
//! Why not the ISB recommendation (Wu et al., J. Biomech. 38 (2005) 981–992: Y-X-Y, plane of
//! elevation, elevation, axial rotation)? Its gimbal lock sits at zero elevation — the arm
//! hanging, our neutral pose and the most common posture — where plane of elevation and axial
//! rotation cannot be separated. This sequence moves the lock to ±90° of abduction in the
//! flexed plane; near it (|abduction| > 80°) [`ShoulderAngles::near_gimbal_lock`] is set, and
//! at it the internal rotation is reported as 0 and the whole long-axis turn goes into flexion.
//!
//! # Elbow
//!
//! Elbow flexion is the hinge angle `q_e` (positive = flexion with the default axis −y).
//!
//! # Trunk: flexion → lateral bending → axial rotation (Y-X′-Z″)
//!
//! `pelvis_from_torso = R_y(flexion) · R_x(−lateral bending) · R_z(axial rotation)`:
//! **flexion** (+) bends forward, **lateral bending** (+) bends to the left,
//! **axial rotation** (+) turns the torso to the left (counter-clockwise seen from above).
//! The lock is at ±90° of lateral bending, far outside the human range.

use crate::kinematics::JointVariables;
use crate::math;
use crate::model::{Side, Sides};
use crate::so3;
use crate::types::{Mat3, Vec3};

/// Beyond this |middle angle| (rad) a decomposition is flagged as near gimbal lock (80°).
const NEAR_LOCK_RAD: f64 = 80.0 * core::f64::consts::PI / 180.0;

/// Shoulder angles (rad); see the module docs for the sequence and signs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ShoulderAngles {
    /// Flexion (+) / extension (−).
    pub flexion_rad: f64,
    /// Abduction (+) / adduction (−).
    pub abduction_rad: f64,
    /// Internal (+) / external (−) rotation.
    pub internal_rotation_rad: f64,
    /// |abduction| > 80°: flexion and rotation are poorly separated here.
    pub near_gimbal_lock: bool,
}

/// Trunk angles (rad), the torso relative to the pelvis; see the module docs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct TrunkAngles {
    /// Forward (+) / backward (−) bending.
    pub flexion_rad: f64,
    /// Bending to the left (+) / right (−).
    pub lateral_bending_rad: f64,
    /// Turning to the left (+) / right (−).
    pub axial_rotation_rad: f64,
}

/// Every clinical angle of one frame (rad).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ClinicalAngles {
    /// Trunk relative to pelvis.
    pub trunk: TrunkAngles,
    /// Shoulders (humerus relative to torso).
    pub shoulder: Sides<ShoulderAngles>,
    /// Elbow flexion (+).
    pub elbow_flexion_rad: Sides<f64>,
}

/// Intrinsic Y-X′-Z″ angles `(a, b, c)` with `R = R_y(a) R_x(b) R_z(c)`, and whether `|b|` is
/// near 90°. At the lock `c = 0`.
fn yxz(r: &Mat3) -> (f64, f64, f64, bool) {
    let sb = math::clamp(-r[(1, 2)], -1.0, 1.0);
    let cb = math::sqrt(r[(1, 0)] * r[(1, 0)] + r[(1, 1)] * r[(1, 1)]);
    let b = math::atan2(sb, cb);
    let near = math::abs(b) > NEAR_LOCK_RAD;
    if cb > 1e-9 {
        let a = math::atan2(r[(0, 2)], r[(2, 2)]);
        let c = math::atan2(r[(1, 0)], r[(1, 1)]);
        (a, b, c, near)
    } else {
        (math::atan2(-r[(2, 0)], r[(0, 0)]), b, 0.0, near)
    }
}

/// The shoulder angles of one side from `q_s` (`torso_from_upper_arm = exp(q_s)`).
pub fn shoulder_angles(side: Side, q_s: &Vec3) -> ShoulderAngles {
    let (a, b, c, near) = yxz(so3::exp(q_s).matrix());
    let (abd_sign, rot_sign) = match side {
        Side::Right => (-1.0, 1.0),
        Side::Left => (1.0, -1.0),
    };
    ShoulderAngles {
        flexion_rad: -a,
        abduction_rad: abd_sign * b,
        internal_rotation_rad: rot_sign * c,
        near_gimbal_lock: near,
    }
}

/// The trunk angles from `q_w` (`pelvis_from_torso = exp(q_w)`).
pub fn trunk_angles(q_w: &Vec3) -> TrunkAngles {
    let (a, b, c, _) = yxz(so3::exp(q_w).matrix());
    TrunkAngles {
        flexion_rad: a,
        lateral_bending_rad: -b,
        axial_rotation_rad: c,
    }
}

/// Every clinical angle of a frame.
pub fn clinical_angles(q: &JointVariables) -> ClinicalAngles {
    ClinicalAngles {
        trunk: trunk_angles(&q.waist),
        shoulder: Sides::from_fn(|s| shoulder_angles(s, &q.shoulder[s])),
        elbow_flexion_rad: q.elbow_rad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::forward;
    use crate::model::BodyModel;
    use crate::types::Quat;
    use core::f64::consts::FRAC_PI_2;
    use proptest::prelude::*;

    fn rx(t: f64) -> Mat3 {
        *so3::exp(&Vec3::new(t, 0.0, 0.0)).matrix()
    }
    fn ry(t: f64) -> Mat3 {
        *so3::exp(&Vec3::new(0.0, t, 0.0)).matrix()
    }
    fn rz(t: f64) -> Mat3 {
        *so3::exp(&Vec3::new(0.0, 0.0, t)).matrix()
    }

    /// The direction of the upper arm (shoulder → elbow) in the torso frame for given angles.
    fn arm_dir(side: Side, q_s: Vec3) -> Vec3 {
        let m = BodyModel::from_height(1.7).unwrap();
        let mut q = JointVariables::ZERO;
        q.shoulder[side] = q_s;
        let p = forward(&m, &Quat::identity(), &q);
        (p.elbow_in_world_m[side] - p.shoulder_in_world_m[side]).normalize()
    }

    #[test]
    fn pure_motions_read_as_named() {
        for side in Side::ALL {
            // Flexion 90°: the arm points forward.
            let q = so3::log(&so3::exp(&Vec3::new(0.0, -FRAC_PI_2 / 1.0, 0.0)));
            assert!((arm_dir(side, q) - Vec3::x()).norm() < 1e-12);
            let a = shoulder_angles(side, &q);
            assert!((a.flexion_rad - FRAC_PI_2).abs() < 1e-12, "{a:?}");
            // Abduction 60°: the arm moves away from the midline.
            let t = 60f64.to_radians();
            let q = Vec3::new(side.lateral_sign() * t, 0.0, 0.0);
            assert!(arm_dir(side, q).y * side.lateral_sign() > 0.5);
            let a = shoulder_angles(side, &q);
            assert!((a.abduction_rad - t).abs() < 1e-12 && a.flexion_rad.abs() < 1e-12);
            // Internal rotation 30°: a forearm flexed 90° (pointing +x) turns medially.
            let t = 30f64.to_radians();
            let q = Vec3::new(0.0, 0.0, -side.lateral_sign() * t);
            let forearm = so3::exp(&q) * Vec3::x();
            assert!(forearm.y * side.lateral_sign() < 0.0, "medial");
            let a = shoulder_angles(side, &q);
            assert!((a.internal_rotation_rad - t).abs() < 1e-12);
        }
    }

    #[test]
    fn trunk_motions_read_as_named() {
        let t = 0.4;
        let f = trunk_angles(&Vec3::new(0.0, t, 0.0));
        assert!((f.flexion_rad - t).abs() < 1e-12);
        let l = trunk_angles(&Vec3::new(-t, 0.0, 0.0));
        assert!((l.lateral_bending_rad - t).abs() < 1e-12);
        // Bending left tilts the torso's z toward +y.
        assert!((so3::exp(&Vec3::new(-t, 0.0, 0.0)) * Vec3::z()).y > 0.0);
        let r = trunk_angles(&Vec3::new(0.0, 0.0, t));
        assert!((r.axial_rotation_rad - t).abs() < 1e-12);
    }

    #[test]
    fn t_pose_is_flagged_not_nan() {
        let q = Vec3::new(-FRAC_PI_2, 0.0, 0.0); // right arm abducted 90°
        let a = shoulder_angles(Side::Right, &q);
        assert!(a.near_gimbal_lock);
        assert!((a.abduction_rad - FRAC_PI_2).abs() < 1e-9);
        assert!(a.flexion_rad.is_finite() && a.internal_rotation_rad.is_finite());
    }

    proptest! {
        #[test]
        fn angles_rebuild_the_rotation(w in proptest::array::uniform3(-1.5..1.5f64)) {
            let q = Vec3::new(w[0], w[1], w[2]);
            for side in Side::ALL {
                let a = shoulder_angles(side, &q);
                let (abd, rot) = match side {
                    Side::Right => (-a.abduction_rad, a.internal_rotation_rad),
                    Side::Left => (a.abduction_rad, -a.internal_rotation_rad),
                };
                let r = ry(-a.flexion_rad) * rx(abd) * rz(rot);
                prop_assert!((r - so3::exp(&q).matrix()).amax() < 1e-9);
            }
            let t = trunk_angles(&q);
            let r = ry(t.flexion_rad) * rx(-t.lateral_bending_rad) * rz(t.axial_rotation_rad);
            prop_assert!((r - so3::exp(&q).matrix()).amax() < 1e-9);
        }
    }
}
