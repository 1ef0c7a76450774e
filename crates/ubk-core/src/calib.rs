//! Static-pose calibration: the sensor mounts `segment_from_sensor` and the heading alignment
//! between sensors, from the sensors' orientations while the subject holds known poses.
//!
//! # The model of a reading
//!
//! Sensor `n` on segment `n` reports `world_from_sensor` in its *own* reference, whose heading
//! may differ from the common world by a yaw `h_n` (a magnetometer disturbed differently at
//! each board, or no magnetometer at all). The segment's true orientation is then
//!
//! ```text
//! world_from_segment = R_z(h_n) · world_from_sensor · sensor_from_segment
//! ```
//!
//! `R_z(h_n)` is the **heading alignment** ([`Calibration::alignment`]) and
//! `segment_from_sensor` the **mount**. The subject faces heading `ψ` in the world
//! (`world_from_subject = R_z(ψ)`, subject frame = the pelvis frame of the pose), and each
//! pose gives every segment's orientation in the subject frame by forward kinematics of its
//! joint variables ([`StaticPose::joints`]).
//!
//! # What one pose can and cannot tell
//!
//! One pose gives three equations per sensor, for the three of the mount plus `h_n`: the
//! heading offset cannot be told apart from a yaw of the mount, and `ψ` not from a common yaw
//! of all mounts. [`calibrate_static`] therefore assumes one common heading reference
//! (`h_n = 0`, true for 9D fusion in an undisturbed field) and takes `ψ` from a [`Heading`]
//! the caller knows. [`calibrate_two_poses`] (N-pose then T-pose) also measures `h_n` for the
//! four arm sensors from the known rotation axis of the arm between the poses (the abduction
//! axis, horizontal and anterior); the pelvis and torso sensors, which do not move, are the
//! heading reference (`h = 0`).
//!
//! Both recover mounts exactly from noise-free readings (tests below).
//!
//! # Functional elbow axes
//!
//! [`hinge`] estimates an elbow's hinge axis in both of its sensors' frames from the take's
//! motion; [`functional_elbow`] maps them through the static-pose mounts into the upper-arm
//! frame (the carrying angle: the axis the model's default −y misses) and turns both arm
//! mounts minimally so that each sensor's axis lands on it.

pub mod hinge;
#[cfg(test)]
mod test_support;
pub mod two_dof;

use crate::kinematics::{JointVariables, forward};
use crate::math;
use crate::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use crate::so3;
use crate::types::{Quat, Vec3};
use core::f64::consts::FRAC_PI_2;
use core::fmt;

/// A pose the subject holds still during calibration.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[non_exhaustive]
pub enum StaticPose {
    /// Standing upright, arms hanging, palms facing the thighs: the neutral pose (all joint
    /// variables zero).
    NPose,
    /// Standing upright, both arms abducted 90° to horizontal, elbows straight, palms down.
    TPose,
}

impl StaticPose {
    /// The joint variables of this pose.
    pub fn joints(self) -> JointVariables {
        match self {
            StaticPose::NPose => JointVariables::ZERO,
            StaticPose::TPose => JointVariables {
                // Abduction: right arm about −x, left about +x (see `crate::clinical`).
                shoulder: Sides::from_fn(|s| Vec3::new(s.lateral_sign() * FRAC_PI_2, 0.0, 0.0)),
                ..JointVariables::ZERO
            },
        }
    }

    /// Every segment's orientation in the subject frame, `subject_from_segment`.
    pub fn subject_from_segment(self, model: &BodyModel) -> SegmentMap<Quat> {
        forward(model, &Quat::identity(), &self.joints()).world_from_segment
    }
}

/// Where the subject's heading `ψ` comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Heading {
    /// The subject faces this heading (rad, counter-clockwise from world +x, i.e. east).
    Known {
        /// `ψ`, rad.
        subject_heading_rad: f64,
    },
    /// This sensor axis (in the sensor's frame) lies along its segment's anterior axis (x):
    /// e.g. a pelvis board worn with its x axis forward.
    SensorAxis {
        /// The segment whose sensor is used.
        segment: Segment,
        /// The sensor axis, in sensor coordinates (need not be unit).
        axis_in_sensor: Vec3,
    },
}

/// Why a calibration failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CalibError {
    /// A reading is not a finite unit quaternion.
    InvalidOrientation {
        /// The segment whose sensor gave it.
        segment: Segment,
    },
    /// The heading axis is not finite or is within ~11° of vertical, so it has no heading.
    HeadingUndefined,
    /// An arm segment moved less than 30° between the two poses: its heading cannot be read.
    PoseChangeTooSmall {
        /// The segment that did not move enough.
        segment: Segment,
    },
}

impl fmt::Display for CalibError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidOrientation { segment } => {
                write!(f, "the {segment} reading is not a finite unit quaternion")
            }
            Self::HeadingUndefined => f.write_str("the heading axis is (nearly) vertical"),
            Self::PoseChangeTooSmall { segment } => {
                write!(f, "the {segment} moved too little between the two poses")
            }
        }
    }
}

impl core::error::Error for CalibError {}

/// The result of a calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct Calibration {
    /// The mounts, to put in the model ([`BodyModel::with_mounts`]).
    pub segment_from_sensor: SegmentMap<Quat>,
    /// Per sensor, the heading alignment `world_from_sensor_reference = R_z(h_n)` to apply to
    /// its readings before the IK ([`Calibration::align`]). Identity for [`calibrate_static`].
    pub alignment: SegmentMap<Quat>,
    /// The subject's heading `ψ` during calibration, rad.
    pub subject_heading_rad: f64,
}

impl Calibration {
    /// Applies the heading alignment to raw readings: `R_z(h_n) · world_from_sensor`.
    pub fn align(&self, world_from_sensor: &SegmentMap<Quat>) -> SegmentMap<Quat> {
        SegmentMap::from_fn(|s| self.alignment[s] * world_from_sensor[s])
    }

    /// The heading offset `h_n` of each sensor, rad.
    pub fn heading_offset_rad(&self) -> SegmentMap<f64> {
        self.alignment.map(|_, q| so3::log_quat(&q).z)
    }
}

fn yaw(q: f64) -> Quat {
    so3::exp_quat(&Vec3::new(0.0, 0.0, q))
}

/// Heading of a vector's horizontal projection, if it has one.
fn heading_of(v: &Vec3) -> Option<f64> {
    let h = math::sqrt(v.x * v.x + v.y * v.y);
    (h.is_finite() && h > 0.2 * v.norm()).then(|| math::atan2(v.y, v.x))
}

fn validated(world_from_sensor: &SegmentMap<Quat>) -> Result<SegmentMap<Quat>, CalibError> {
    let mut out = SegmentMap::splat(Quat::identity());
    for s in Segment::ALL {
        out[s] = so3::validate_quat(world_from_sensor[s].quaternion(), 1e-6)
            .map_err(|_| CalibError::InvalidOrientation { segment: s })?;
    }
    Ok(out)
}

fn subject_heading(
    heading: &Heading,
    subject_from_segment: &SegmentMap<Quat>,
    world_from_sensor: &SegmentMap<Quat>,
) -> Result<f64, CalibError> {
    match *heading {
        Heading::Known {
            subject_heading_rad,
        } => subject_heading_rad
            .is_finite()
            .then_some(subject_heading_rad)
            .ok_or(CalibError::HeadingUndefined),
        Heading::SensorAxis {
            segment,
            axis_in_sensor,
        } => {
            let in_world = world_from_sensor[segment] * axis_in_sensor;
            let in_subject = subject_from_segment[segment] * Vec3::x();
            let a = heading_of(&in_world).ok_or(CalibError::HeadingUndefined)?;
            let b = heading_of(&in_subject).ok_or(CalibError::HeadingUndefined)?;
            Ok(a - b)
        }
    }
}

/// One-pose calibration (see the module docs for what it assumes): every mount
/// `segment_from_sensor = (R_z(ψ) · subject_from_segment)⁻¹ · world_from_sensor`.
pub fn calibrate_static(
    model: &BodyModel,
    pose: StaticPose,
    world_from_sensor: &SegmentMap<Quat>,
    heading: Heading,
) -> Result<Calibration, CalibError> {
    let readings = validated(world_from_sensor)?;
    let subject = pose.subject_from_segment(model);
    let psi = subject_heading(&heading, &subject, &readings)?;
    let world_from_subject = yaw(psi);
    let segment_from_sensor =
        SegmentMap::from_fn(|s| (world_from_subject * subject[s]).inverse() * readings[s]);
    Ok(Calibration {
        segment_from_sensor,
        alignment: SegmentMap::splat(Quat::identity()),
        subject_heading_rad: psi,
    })
}

/// Two-pose calibration: the subject holds the N-pose (`first`), then the T-pose (`second`),
/// without turning. Measures each arm sensor's heading offset from the direction of its
/// segment's rotation axis between the poses, then the mounts from the first pose. The
/// heading [`Heading::SensorAxis`] is read in the first pose; use a pelvis or torso sensor
/// (arm sensors are not yet aligned there).
pub fn calibrate_two_poses(
    model: &BodyModel,
    first: &SegmentMap<Quat>,
    second: &SegmentMap<Quat>,
    heading: Heading,
) -> Result<Calibration, CalibError> {
    let r1 = validated(first)?;
    let r2 = validated(second)?;
    let p1 = StaticPose::NPose.subject_from_segment(model);
    let p2 = StaticPose::TPose.subject_from_segment(model);
    let psi = subject_heading(&heading, &p1, &r1)?;
    let mut alignment = SegmentMap::splat(Quat::identity());
    for side in Side::ALL {
        for s in [side.upper_arm(), side.forearm()] {
            // Segment rotation between the poses, in each frame it is known in:
            // R_z(h) (S₂ S₁ᵀ) R_z(h)ᵀ = R_z(ψ) (P₂ P₁ᵀ) R_z(ψ)ᵀ, so the axes' headings differ by
            // h − ψ.
            let measured = so3::log_quat(&(r2[s] * r1[s].inverse()));
            let known = so3::log_quat(&(p2[s] * p1[s].inverse()));
            if measured.norm() < 30f64.to_radians() {
                return Err(CalibError::PoseChangeTooSmall { segment: s });
            }
            let hm = heading_of(&measured).ok_or(CalibError::PoseChangeTooSmall { segment: s })?;
            let hk = heading_of(&known).ok_or(CalibError::PoseChangeTooSmall { segment: s })?;
            alignment[s] = yaw(psi + hk - hm);
        }
    }
    let world_from_subject = yaw(psi);
    let segment_from_sensor =
        SegmentMap::from_fn(|s| (world_from_subject * p1[s]).inverse() * (alignment[s] * r1[s]));
    Ok(Calibration {
        segment_from_sensor,
        alignment,
        subject_heading_rad: psi,
    })
}

/// The functional elbow calibration of one arm ([`functional_elbow`]).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct ElbowAxisCalibration {
    /// The elbow hinge axis in the upper-arm frame, unit, signed like the model's axis
    /// (flexion positive): the new [`crate::model::ArmModel::elbow_axis_in_upper_arm`].
    pub axis_in_upper_arm: Vec3,
    /// The upper-arm sensor's mount, turned so that its axis estimate lies on the axis.
    pub upper_arm_from_sensor: Quat,
    /// The forearm sensor's mount, likewise.
    pub forearm_from_sensor: Quat,
    /// Angle between the axis seen by the upper-arm sensor and by the forearm sensor, each
    /// through its static-pose mount, rad: 0 when the static pose was held as assumed.
    pub disagreement_rad: f64,
    /// Angle between the new axis and the model's previous one, rad.
    pub change_rad: f64,
}

/// The smallest rotation taking unit `from` onto unit `to`: the quaternion `(1 + a·b, a × b)`
/// normalised (exact near identity, where an `acos` of the dot product loses half the digits).
fn rotation_between(from: &Vec3, to: &Vec3) -> Quat {
    let w = 1.0 + from.dot(to);
    let v = from.cross(to);
    if w > 1e-9 {
        return Quat::new_normalize(nalgebra::Quaternion::new(w, v.x, v.y, v.z));
    }
    // Opposite vectors: a half turn about any perpendicular axis.
    let perp = if math::abs(from.x) < 0.9 {
        from.cross(&Vec3::x())
    } else {
        from.cross(&Vec3::y())
    };
    so3::exp_quat(&(perp.normalize() * core::f64::consts::PI))
}

/// The elbow axis of `side` in the upper-arm frame from a functional hinge estimate `axes`
/// (sensor A the upper arm's, B the forearm's) and the static-pose `mounts` (which in the
/// neutral pose, elbow straight, put both segments' frames together). The sign is chosen
/// closest to the model's axis (its flexion direction); each arm mount is then turned by the
/// smallest rotation that puts its sensor's axis on the mean of the two. With noise-free data
/// and mounts from an exact static pose, the mounts are returned unchanged and the axis is
/// the true one.
pub fn functional_elbow(
    model: &BodyModel,
    side: Side,
    mounts: &SegmentMap<Quat>,
    axes: &hinge::HingeAxes,
) -> ElbowAxisCalibration {
    let (ua, fa) = (side.upper_arm(), side.forearm());
    let previous = model.arms[side].elbow_axis_in_upper_arm;
    let mut from_upper = mounts[ua] * axes.axis_in_a;
    let mut from_forearm = mounts[fa] * axes.axis_in_b;
    if from_upper.dot(&previous) + from_forearm.dot(&previous) < 0.0 {
        from_upper = -from_upper;
        from_forearm = -from_forearm;
    }
    // atan2 of the cross and dot products: exact near 0, where an acos is not.
    let angle = |a: &Vec3, b: &Vec3| math::atan2(a.cross(b).norm(), a.dot(b));
    let disagreement_rad = angle(&from_upper, &from_forearm);
    let sum = from_upper + from_forearm;
    let axis = if sum.norm() > 1e-9 {
        sum.normalize()
    } else {
        from_upper
    };
    ElbowAxisCalibration {
        axis_in_upper_arm: axis,
        upper_arm_from_sensor: rotation_between(&from_upper, &axis) * mounts[ua],
        forearm_from_sensor: rotation_between(&from_forearm, &axis) * mounts[fa],
        disagreement_rad,
        change_rad: angle(&axis, &previous),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ik::IkSolver;
    use proptest::prelude::*;

    fn rotvec() -> impl Strategy<Value = Vec3> {
        proptest::array::uniform3(-1.8..1.8f64).prop_map(|a| Vec3::new(a[0], a[1], a[2]))
    }

    fn mounts() -> impl Strategy<Value = SegmentMap<Quat>> {
        proptest::array::uniform6(rotvec()).prop_map(|a| SegmentMap(a.map(|w| so3::exp_quat(&w))))
    }

    /// What sensors with `mounts` and heading offsets `h` read in `pose` at subject heading ψ.
    fn readings(
        model: &BodyModel,
        pose: StaticPose,
        psi: f64,
        mounts: &SegmentMap<Quat>,
        h: &SegmentMap<f64>,
    ) -> SegmentMap<Quat> {
        let subject = pose.subject_from_segment(model);
        SegmentMap::from_fn(|s| yaw(-h[s]) * yaw(psi) * subject[s] * mounts[s])
    }

    fn max_angle(a: &SegmentMap<Quat>, b: &SegmentMap<Quat>) -> f64 {
        Segment::ALL
            .iter()
            .fold(0.0, |m, s| m.max(a[*s].angle_to(&b[*s])))
    }

    proptest! {
        #[test]
        fn one_pose_recovers_mounts_exactly(mounts in mounts(), psi in -3.0..3.0f64,
                                            t_pose in any::<bool>()) {
            let model = BodyModel::from_height(1.7).unwrap();
            let pose = if t_pose { StaticPose::TPose } else { StaticPose::NPose };
            let r = readings(&model, pose, psi, &mounts, &SegmentMap::splat(0.0));
            let c = calibrate_static(&model, pose, &r, Heading::Known { subject_heading_rad: psi })
                .unwrap();
            prop_assert!(max_angle(&c.segment_from_sensor, &mounts) < 1e-12);
            // Through a sensor axis: the pelvis sensor axis that the mount puts on pelvis x.
            let axis = mounts[Segment::Pelvis].inverse() * Vec3::x();
            let c = calibrate_static(&model, pose, &r,
                Heading::SensorAxis { segment: Segment::Pelvis, axis_in_sensor: axis }).unwrap();
            prop_assert!(max_angle(&c.segment_from_sensor, &mounts) < 1e-12);
            prop_assert!((so3::log_quat(&(yaw(c.subject_heading_rad) * yaw(-psi)))).norm() < 1e-12);
        }

        #[test]
        fn two_poses_recover_mounts_and_heading_offsets(
            mounts in mounts(), psi in -3.0..3.0f64,
            offsets in proptest::array::uniform4(-3.0..3.0f64),
        ) {
            let model = BodyModel::from_height(1.7).unwrap();
            let mut h = SegmentMap::splat(0.0);
            h[Segment::UpperArmR] = offsets[0];
            h[Segment::ForearmR] = offsets[1];
            h[Segment::UpperArmL] = offsets[2];
            h[Segment::ForearmL] = offsets[3];
            let n = readings(&model, StaticPose::NPose, psi, &mounts, &h);
            let t = readings(&model, StaticPose::TPose, psi, &mounts, &h);
            let c = calibrate_two_poses(&model, &n, &t,
                Heading::Known { subject_heading_rad: psi }).unwrap();
            prop_assert!(max_angle(&c.segment_from_sensor, &mounts) < 1e-9);
            let got = c.heading_offset_rad();
            for s in Segment::ALL {
                let d = so3::log_quat(&(yaw(got[s]) * yaw(-h[s]))).norm();
                prop_assert!(d < 1e-9, "{s}: {} vs {}", got[s], h[s]);
            }
            // The calibrated, aligned readings solve to the pose.
            let m = model.with_mounts(c.segment_from_sensor);
            let sol = IkSolver::default().solve(&m, &c.align(&t)).unwrap();
            let truth = StaticPose::TPose.joints();
            for side in Side::ALL {
                let e = so3::exp_quat(&sol.joints.shoulder[side])
                    .angle_to(&so3::exp_quat(&truth.shoulder[side]));
                prop_assert!(e < 1e-8);
                prop_assert!(sol.joints.elbow_rad[side].abs() < 1e-8);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]
        #[test]
        fn functional_elbow_recovers_mounts_and_a_carrying_angle_exactly(
            mounts in mounts(), psi in -3.0..3.0f64, carrying in -0.35..0.35f64,
            tilt in -0.2..0.2f64,
        ) {
            // The true arm: its elbow axis off the default −y by a carrying angle (about x)
            // and a tilt (about z).
            let mut truth = BodyModel::from_height(1.7).unwrap();
            for side in Side::ALL {
                truth.arms[side].elbow_axis_in_upper_arm =
                    so3::exp_quat(&Vec3::new(carrying, 0.0, tilt)) * -Vec3::y();
            }
            let r = readings(&truth, StaticPose::NPose, psi, &mounts, &SegmentMap::splat(0.0));
            let host = BodyModel::from_height(1.7).unwrap();
            let c = calibrate_static(&host, StaticPose::NPose, &r,
                Heading::Known { subject_heading_rad: psi }).unwrap();
            let truth = truth.with_mounts(mounts);
            for side in Side::ALL {
                let mut acc = hinge::RelativeAxisAccumulator::new();
                for k in 0..1500 {
                    let t = k as f64 * 0.01;
                    let mut q = JointVariables::ZERO;
                    q.shoulder[side] = Vec3::new(0.4 * (0.7 * t).sin(), -0.5 * (0.5 * t).sin(),
                        0.3 * (0.9 * t).sin());
                    q.elbow_rad[side] = 1.0 - (1.3 * t).cos();
                    let pose = forward(&truth, &yaw(psi), &q).world_from_sensor(&truth);
                    acc.push(&pose[side.upper_arm()], &pose[side.forearm()]);
                }
                let axes = acc.estimate().unwrap();
                let e = functional_elbow(&host, side, &c.segment_from_sensor, &axes);
                let axis = truth.arms[side].elbow_axis_in_upper_arm;
                prop_assert!((e.axis_in_upper_arm - axis).norm() < 1e-9);
                // (`angle_to` bottoms out at ~1.5e-8 through its acos: compare by the log.)
                let off = |a: &Quat, b: &Quat| so3::log_quat(&(a.inverse() * b)).norm();
                prop_assert!(off(&e.upper_arm_from_sensor, &mounts[side.upper_arm()]) < 1e-9);
                prop_assert!(off(&e.forearm_from_sensor, &mounts[side.forearm()]) < 1e-9);
                prop_assert!(e.disagreement_rad < 1e-9);
            }
        }
    }

    #[test]
    fn bad_readings_and_degenerate_headings_are_errors() {
        let model = BodyModel::from_height(1.7).unwrap();
        let mut r = SegmentMap::splat(Quat::identity());
        let up = Heading::SensorAxis {
            segment: Segment::Torso,
            axis_in_sensor: Vec3::z(),
        };
        assert_eq!(
            calibrate_static(&model, StaticPose::NPose, &r, up),
            Err(CalibError::HeadingUndefined)
        );
        assert_eq!(
            calibrate_two_poses(
                &model,
                &r,
                &r,
                Heading::Known {
                    subject_heading_rad: 0.0
                }
            ),
            Err(CalibError::PoseChangeTooSmall {
                segment: Segment::UpperArmR
            })
        );
        r[Segment::ForearmL] =
            Quat::new_unchecked(nalgebra::Quaternion::new(f64::NAN, 0.0, 0.0, 0.0));
        assert_eq!(
            calibrate_static(
                &model,
                StaticPose::NPose,
                &r,
                Heading::Known {
                    subject_heading_rad: 0.0
                }
            ),
            Err(CalibError::InvalidOrientation {
                segment: Segment::ForearmL
            })
        );
    }
}
