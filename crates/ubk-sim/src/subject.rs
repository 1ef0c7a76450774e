//! The virtual subject: the true body (geometry and where each sensor sits) moving along a
//! [`Motion`], and what an ideal sensor at each mount feels.
//!
//! The accelerometer's truth is the specific force at the sensor's own point, `f = a − g`
//! (`g = −9.81 ẑ` in ENU), from a central second difference of that point's world position;
//! the gyroscope's is the angular rate in the sensor frame, from the body-frame log of the
//! orientation change over a central difference. Both use the analytic forward kinematics
//! (ubk-core), so they are exact up to O(h²).

use crate::motion::{Motion, ScriptPose};
use crate::rng::SimRng;
use crate::sensors::STANDARD_GRAVITY_M_S2;
use nalgebra::Vector3;
use ubk_core::kinematics::{self, BodyPose};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};

/// Where a sensor sits on its segment, and how it is turned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorPlacement {
    /// The sensor's point, from the segment origin (its proximal joint), segment frame, m.
    pub sensor_in_segment_m: Vec3,
    /// The true mount, `segment_from_sensor` (nominal strap orientation times the mounting
    /// error).
    pub segment_from_sensor: Quat,
}

/// The nominal placements: pelvis sensor on the sacrum facing backwards, torso on the
/// sternum, upper arms on the lateral side half way down, forearms on the back of the wrist.
pub fn nominal_placements(model: &BodyModel) -> SegmentMap<SensorPlacement> {
    SegmentMap::from_fn(|segment| {
        let (pos, yaw) = match segment {
            Segment::Pelvis => (Vec3::new(-0.10, 0.0, 0.05), 180.0),
            Segment::Torso => (Vec3::new(0.11, 0.0, 0.7 * model.neck_in_torso_m.z), 0.0),
            Segment::UpperArmR | Segment::UpperArmL => {
                let side = segment.side().unwrap_or(Side::Right);
                let arm = &model.arms[side];
                (
                    0.5 * arm.elbow_in_upper_arm_m
                        + Vec3::new(0.0, side.lateral_sign() * 0.05, 0.0),
                    side.lateral_sign() * 90.0,
                )
            }
            Segment::ForearmR | Segment::ForearmL => {
                let side = segment.side().unwrap_or(Side::Right);
                let arm = &model.arms[side];
                (
                    0.85 * arm.wrist_in_forearm_m + Vec3::new(0.0, side.lateral_sign() * 0.03, 0.0),
                    side.lateral_sign() * 90.0,
                )
            }
        };
        SensorPlacement {
            sensor_in_segment_m: pos,
            segment_from_sensor: so3::exp_quat(&Vec3::new(0.0, 0.0, yaw.to_radians())),
        }
    })
}

/// The nominal placements with a random mounting error per sensor: about 2° (rms per axis)
/// for the belt-strapped pelvis and torso sensors, 6° for the arm straps.
pub fn placements_with_error(model: &BodyModel, rng: &mut SimRng) -> SegmentMap<SensorPlacement> {
    nominal_placements(model).map(|segment, mut p| {
        let sigma_deg: f64 = match segment {
            Segment::Pelvis | Segment::Torso => 2.0,
            _ => 6.0,
        };
        let err = rng.normal3(sigma_deg.to_radians());
        p.segment_from_sensor *= so3::exp_quat(&err);
        p
    })
}

/// What an ideal IMU on one segment measures at an instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuTruth {
    /// `world_from_sensor`.
    pub world_from_sensor: Quat,
    /// Angular rate, sensor frame, rad/s.
    pub omega_in_sensor_rad_s: Vec3,
    /// Specific force (acceleration minus gravity), sensor frame, m/s².
    pub specific_force_in_sensor_m_s2: Vec3,
    /// The sensor point, world frame, m.
    pub position_in_world_m: Vec3,
}

/// The true state of the whole subject at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubjectTruth {
    /// Time, seconds.
    pub t_secs: f64,
    /// The script's pose (pelvis orientation, joint variables).
    pub pose: ScriptPose,
    /// Forward kinematics of the pose: segment orientations, joint and wrist positions.
    pub body: BodyPose,
    /// Every sensor's ideal readings.
    pub imu: SegmentMap<ImuTruth>,
}

/// The virtual subject.
#[derive(Debug, Clone)]
pub struct Subject {
    /// True geometry (its mounts are the true `segment_from_sensor`).
    pub model: BodyModel,
    /// True sensor placements.
    pub placements: SegmentMap<SensorPlacement>,
    motion: Motion,
}

/// Central-difference step for velocities and accelerations, seconds.
const DIFF_STEP_SECS: f64 = 1e-3;

impl Subject {
    /// A subject with `model`'s geometry, sensors at `placements`, moving along `motion`.
    pub fn new(model: BodyModel, placements: SegmentMap<SensorPlacement>, motion: Motion) -> Self {
        let mounts = placements.map(|_, p| p.segment_from_sensor);
        Self {
            model: model.with_mounts(mounts),
            placements,
            motion,
        }
    }

    /// The motion.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    fn sensor_frames(&self, t_secs: f64) -> (ScriptPose, BodyPose, SegmentMap<(Quat, Vec3)>) {
        let pose = self.motion.pose_at(t_secs);
        let body = kinematics::forward(&self.model, &pose.world_from_pelvis, &pose.joints);
        let origin = |s: Segment| match s {
            Segment::Pelvis => Vec3::zeros(),
            Segment::Torso => body.waist_in_world_m,
            Segment::UpperArmR => body.shoulder_in_world_m.right,
            Segment::UpperArmL => body.shoulder_in_world_m.left,
            Segment::ForearmR => body.elbow_in_world_m.right,
            Segment::ForearmL => body.elbow_in_world_m.left,
        };
        let frames = SegmentMap::from_fn(|s| {
            let w = body.world_from_segment[s];
            let p = self.placements[s];
            (
                w * p.segment_from_sensor,
                origin(s) + w * p.sensor_in_segment_m,
            )
        });
        (pose, body, frames)
    }

    /// The ground truth and every sensor's ideal readings at `t_secs`.
    pub fn truth_at(&self, t_secs: f64) -> SubjectTruth {
        let h = DIFF_STEP_SECS;
        let (pose, body, now) = self.sensor_frames(t_secs);
        let (_, _, before) = self.sensor_frames(t_secs - h);
        let (_, _, after) = self.sensor_frames(t_secs + h);
        let gravity_in_world = Vector3::new(0.0, 0.0, -STANDARD_GRAVITY_M_S2);
        let imu = SegmentMap::from_fn(|s| {
            let (q, p) = now[s];
            let (q0, p0) = before[s];
            let (q1, p1) = after[s];
            let accel_in_world = (p1 - 2.0 * p + p0) / (h * h);
            let specific_force_in_world = accel_in_world - gravity_in_world;
            let omega = so3::log_quat(&(q0.inverse() * q1)) / (2.0 * h);
            ImuTruth {
                world_from_sensor: q,
                omega_in_sensor_rad_s: omega,
                specific_force_in_sensor_m_s2: q.inverse() * specific_force_in_world,
                position_in_world_m: p,
            }
        });
        SubjectTruth {
            t_secs,
            pose,
            body,
            imu,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::MotionScript;

    fn subject(script: MotionScript) -> Subject {
        let model = BodyModel::from_height(1.75).unwrap();
        let placements = nominal_placements(&model);
        Subject::new(model, placements, Motion::new(script))
    }

    #[test]
    fn at_rest_the_accelerometers_read_plus_g_up() {
        let s = subject(MotionScript::ArmStill);
        let truth = s.truth_at(1.0);
        for (seg, imu) in truth.imu.iter() {
            let f_world = imu.world_from_sensor * imu.specific_force_in_sensor_m_s2;
            assert!(
                (f_world - Vec3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2)).norm() < 1e-6,
                "{seg}"
            );
            assert!(imu.omega_in_sensor_rad_s.norm() < 1e-9);
        }
    }

    #[test]
    fn gyro_truth_integrates_to_the_orientation() {
        let s = subject(MotionScript::Random { seed: 5 });
        let dt = 0.002;
        let mut q = s.truth_at(4.0).imu[Segment::ForearmR].world_from_sensor;
        let mut t = 4.0;
        while t < 6.0 {
            let w0 = s.truth_at(t).imu[Segment::ForearmR].omega_in_sensor_rad_s;
            let w1 = s.truth_at(t + dt).imu[Segment::ForearmR].omega_in_sensor_rad_s;
            q *= so3::exp_quat(&((w0 + w1) * 0.5 * dt));
            t += dt;
        }
        let truth = s.truth_at(t).imu[Segment::ForearmR].world_from_sensor;
        assert!(q.angle_to(&truth) < 0.01, "drift {}", q.angle_to(&truth));
    }
}
