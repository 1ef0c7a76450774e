//! The conventions of ubk, written once (docs only; the tests below pin them).
//!
//! # Frames
//!
//! - **World**: ENU, right-handed, z up (x east, y north). Gravity points along −z; an
//!   accelerometer at rest reads the specific force +9.81 m/s² along world +z, expressed in
//!   its own frame.
//! - **Segments** (pelvis, torso, upper arms, forearms): in the neutral pose (standing, arms
//!   hanging, palms facing the thighs) x anterior, y left, z superior, for both sides alike.
//!   A segment's frame moves with it. Origins and joint centres: [`crate::model`].
//! - **Sensors**: each board's own axes. A sensor relates to its segment by a constant mount
//!   `segment_from_sensor`: `world_from_segment = world_from_sensor · sensor_from_segment`.
//!
//! # Names
//!
//! A rotation or transform is `<to>_from_<from>`: `world_from_sensor` rotates a vector given
//! in sensor coordinates into world coordinates, `v_in_world = world_from_sensor · v_in_sensor`.
//! It is the paper's `R_n`. Chains read left to right and inner names cancel:
//! `world_from_forearm = world_from_torso · torso_from_upper_arm · upper_arm_from_forearm`.
//! Vectors are `<quantity>_in_<frame>` (`gravity_in_world`).
//!
//! # Rotations
//!
//! - Quaternions are Hamilton (`ij = k`), **scalar first** `(w, x, y, z)` wherever a person or
//!   a file sees them. nalgebra's constructor is `Quaternion::new(w, x, y, z)`, but it *stores*
//!   `[x, y, z, w]`: never index its storage, never pass a bare `[f64; 4]` across a crate
//!   boundary (files use `model::file::QuatWxyz`, feature `serde`).
//! - Tangent vectors of SO(3) are rotation vectors `ω` (axis × angle, rad);
//!   `exp(ω)` is the rotation by `|ω|` about `ω/|ω|`, counter-clockwise seen from the tip.
//! - Perturbations are local (right): `R ⊕ δ = R · exp(δ)`, `A ⊖ B = log(B⁻¹ A)`. Jacobians are
//!   right Jacobians, named `j_<out>_<in>`. See [`crate::so3`].
//!
//! # Joint variables
//!
//! Spherical joints (waist, shoulders) are exponential coordinates — the paper's `e^{q}` —
//! of the child relative to the parent: `pelvis_from_torso = exp(q_w)`,
//! `torso_from_upper_arm = exp(q_s)`. The elbow is one angle about its hinge axis,
//! `upper_arm_from_forearm = exp(q_e · axis)`, positive for flexion. All zero is the neutral
//! pose. Clinical angles (flexion, abduction, rotation) are a documented conversion in
//! [`crate::clinical`], never solver state.
//!
//! # Units
//!
//! SI and radians inside; degrees only in UI and reports. Units are in names wherever they
//! could be unclear: `dt_secs`, `t_micros`, `gyro_rad_s`, `accel_m_s2`, `len_m`, `*_deg`.
//!
//! # Paper symbols
//!
//! | paper | ubk |
//! |---|---|
//! | `R_n` (sensor n to global) | `world_from_sensor[n]` |
//! | `T_t`, `T_u`, `T_p` (measured) | `world_from_segment` of torso, upper arm, pelvis |
//! | `T_ts`, `T_ue`, `T_tw`, `T_wp` | offsets `shoulder_in_torso_m`, `elbow_in_upper_arm_m`, `waist_in_pelvis_m` |
//! | `q_s`, `q_e`, `q_w` | [`crate::kinematics::JointVariables`] |
//! | `lin(R − I)` (eq. 10) | [`crate::so3::lin`] |
//! | `f_n⁻¹ ∂f_n/∂q_j` (eq. 9) | [`crate::so3::right_jacobian`], [`crate::ik::arm_jacobian`] |

#[cfg(test)]
mod tests {
    use crate::so3;
    use crate::types::{Mat3, Quat, RotMat, Vec3};
    use core::f64::consts::FRAC_PI_2;
    use nalgebra::{Quaternion, Unit};

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).norm() < 1e-12
    }

    /// A sensor rotated +90° about world z (a yaw to the left): its x axis points to world +y
    /// (north), its y axis to world −x. Every constructor we use must agree.
    #[test]
    fn a_quarter_turn_about_z_maps_sensor_x_to_world_y() {
        let h = core::f64::consts::FRAC_1_SQRT_2;
        let by_wxyz = Quat::new_normalize(Quaternion::new(h, 0.0, 0.0, h));
        let by_exp_quat = so3::exp_quat(&Vec3::new(0.0, 0.0, FRAC_PI_2));
        let by_axis_angle = Quat::from_axis_angle(&Unit::new_normalize(Vec3::z()), FRAC_PI_2);
        let by_exp: RotMat = so3::exp(&Vec3::new(0.0, 0.0, FRAC_PI_2));
        let by_columns = so3::validate(
            // Columns are the sensor axes in world coordinates.
            &Mat3::from_columns(&[Vec3::y(), -Vec3::x(), Vec3::z()]),
            1e-12,
        )
        .unwrap();
        for world_from_sensor in [
            by_wxyz,
            by_exp_quat,
            by_axis_angle,
            so3::mat_to_quat(&by_exp),
            so3::mat_to_quat(&by_columns),
        ] {
            assert!(close(world_from_sensor * Vec3::x(), Vec3::y()));
            assert!(close(world_from_sensor * Vec3::y(), -Vec3::x()));
            // Scalar first: w = cos 45°, the vector part along +z.
            assert!(
                (world_from_sensor.w - h).abs() < 1e-12 && (world_from_sensor.k - h).abs() < 1e-12
            );
        }
        assert!(close(by_exp * Vec3::x(), Vec3::y()));
        assert!(close(so3::quat_to_mat(&by_wxyz) * Vec3::x(), Vec3::y()));
    }

    /// +90° about x takes y to z, and about y takes z to x (right-handed).
    #[test]
    fn right_handed_quarter_turns() {
        let rx = so3::exp(&Vec3::new(FRAC_PI_2, 0.0, 0.0));
        let ry = so3::exp_quat(&Vec3::new(0.0, FRAC_PI_2, 0.0));
        assert!(close(rx * Vec3::y(), Vec3::z()));
        assert!(close(ry * Vec3::z(), Vec3::x()));
    }

    /// Chains compose left to right and the right perturbation acts in the body frame.
    #[test]
    fn chains_and_right_perturbations() {
        let world_from_a = so3::exp(&Vec3::new(0.0, 0.0, FRAC_PI_2));
        let a_from_b = so3::exp(&Vec3::new(FRAC_PI_2, 0.0, 0.0));
        let world_from_b = world_from_a * a_from_b;
        // b's y axis: a's z (by a_from_b), which is world z.
        assert!(close(world_from_b * Vec3::y(), Vec3::z()));
        // R ⊕ δ with δ about body x is the same as composing a_from_b.
        let plus = so3::plus(&world_from_a, &Vec3::new(FRAC_PI_2, 0.0, 0.0));
        assert!((plus.matrix() - world_from_b.matrix()).amax() < 1e-12);
    }

    /// The elbow's positive angle is flexion and the default hinge is −y on both sides.
    #[test]
    fn elbow_flexion_is_positive_about_minus_y() {
        let m = crate::model::BodyModel::from_height(1.7).unwrap();
        for side in crate::model::Side::ALL {
            let axis = m.arms[side].elbow_axis_in_upper_arm;
            let forearm_dir = so3::exp(&(axis * FRAC_PI_2)) * -Vec3::z();
            assert!(close(forearm_dir, Vec3::x()), "forward is anterior");
        }
    }

    /// An accelerometer at rest, level, reads +g along its z.
    #[test]
    fn gravity_reads_up() {
        let world_from_sensor = Quat::identity();
        let specific_force_in_world = Vec3::new(0.0, 0.0, 9.81);
        let reading = world_from_sensor.inverse() * specific_force_in_world;
        assert!(reading.z > 0.0);
    }
}
