//! The virtual subject: the true body (geometry and where each sensor sits) moving along a
//! [`Motion`], and what an ideal sensor at each mount feels.
//!
//! The accelerometer's truth is the specific force at the sensor's own point, `f = a − g`
//! (`g = −9.81 ẑ` in ENU), from a central second difference of that point's world position;
//! the gyroscope's is the angular rate in the sensor frame, from the body-frame log of the
//! orientation change over a central difference. Both use the analytic forward kinematics
//! (ubk-core), so they are exact up to O(h²).

use crate::motion::{Directed, Motion, STATIC_SECS, ScriptPose, Tumble};
use crate::rng::SimRng;
use crate::sensors::STANDARD_GRAVITY_M_S2;
use nalgebra::Vector3;
use ubk_core::kinematics::JointVariables;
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
    /// How far the subject holds the static calibration pose from the ideal one (joint
    /// variables added during the static window, faded out over [`POSE_ERROR_FADE_SECS`]).
    calibration_pose_error: JointVariables,
}

/// After the static window the calibration pose error fades out over this long, seconds.
pub const POSE_ERROR_FADE_SECS: f64 = 1.0;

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
            calibration_pose_error: JointVariables::ZERO,
        }
    }

    /// The subject holds its static calibration pose off by `error_deg` at every joint: each
    /// spherical joint turned by that angle about a random axis, each elbow flexed by it (an
    /// elbow held "straight" is never hyperextended). Random per joint from `seed`.
    pub fn with_calibration_pose_error(mut self, seed: u64, error_deg: f64) -> Self {
        let mut rng = SimRng::new(seed).fork(0x706f_7365);
        let angle = error_deg.to_radians();
        let mut spherical = || {
            let v = rng.normal3(1.0);
            if v.norm() > 1e-9 {
                v.normalize() * angle
            } else {
                Vec3::new(angle, 0.0, 0.0)
            }
        };
        let mut e = JointVariables::ZERO;
        e.waist = spherical();
        e.shoulder.right = spherical();
        e.shoulder.left = spherical();
        e.elbow_rad.right = angle;
        e.elbow_rad.left = angle;
        self.calibration_pose_error = e;
        self
    }

    /// The script's pose with the calibration pose error of the static window.
    fn pose_at(&self, t_secs: f64) -> ScriptPose {
        let mut pose = self.motion.pose_at(t_secs);
        let u = ((t_secs - STATIC_SECS) / POSE_ERROR_FADE_SECS).clamp(0.0, 1.0);
        // Smooth (min-jerk) fade so the rates stay continuous.
        let fade = 1.0 - u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        if fade > 0.0 {
            let e = &self.calibration_pose_error;
            let q = &mut pose.joints;
            q.waist += e.waist * fade;
            for side in Side::ALL {
                q.shoulder[side] += e.shoulder[side] * fade;
                q.elbow_rad[side] += e.elbow_rad[side] * fade;
            }
        }
        pose
    }

    /// The motion.
    pub fn motion(&self) -> &Motion {
        &self.motion
    }

    fn sensor_frames(&self, t_secs: f64) -> (ScriptPose, BodyPose, SegmentMap<(Quat, Vec3)>) {
        self.sensor_frames_of(self.pose_at(t_secs))
    }

    fn sensor_frames_of(
        &self,
        pose: ScriptPose,
    ) -> (ScriptPose, BodyPose, SegmentMap<(Quat, Vec3)>) {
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
        Self::truth_of(t_secs, pose, body, before, now, after)
    }

    /// [`Subject::truth_at`] while the subject follows `directed`: the script's pose at
    /// `script_secs` with the direction at `directed_secs` (the direction's own clock, e.g.
    /// the rig's time, which does not loop with the script) blended over it.
    pub fn truth_directed(
        &self,
        script_secs: f64,
        directed: &Directed,
        directed_secs: f64,
    ) -> SubjectTruth {
        let h = DIFF_STEP_SECS;
        let at = |dt: f64| {
            self.sensor_frames_of(
                directed.apply(directed_secs + dt, self.pose_at(script_secs + dt)),
            )
        };
        let (pose, body, now) = at(0.0);
        let (_, _, before) = at(-h);
        let (_, _, after) = at(h);
        Self::truth_of(script_secs, pose, body, before, now, after)
    }

    fn truth_of(
        t_secs: f64,
        pose: ScriptPose,
        body: BodyPose,
        before: SegmentMap<(Quat, Vec3)>,
        now: SegmentMap<(Quat, Vec3)>,
        after: SegmentMap<(Quat, Vec3)>,
    ) -> SubjectTruth {
        let h = DIFF_STEP_SECS;
        let imu = SegmentMap::from_fn(|s| imu_truth(before[s], now[s], after[s], h));
        SubjectTruth {
            t_secs,
            pose,
            body,
            imu,
        }
    }
}

/// An ideal IMU's readings at the middle of three frames (`world_from_sensor`, position in
/// world, m) taken `h_secs` apart, by central differences.
fn imu_truth(
    before: (Quat, Vec3),
    now: (Quat, Vec3),
    after: (Quat, Vec3),
    h_secs: f64,
) -> ImuTruth {
    let gravity_in_world = Vector3::new(0.0, 0.0, -STANDARD_GRAVITY_M_S2);
    let ((q0, p0), (q, p), (q1, p1)) = (before, now, after);
    let accel_in_world = (p1 - 2.0 * p + p0) / (h_secs * h_secs);
    let specific_force_in_world = accel_in_world - gravity_in_world;
    let omega = so3::log_quat(&(q0.inverse() * q1)) / (2.0 * h_secs);
    ImuTruth {
        world_from_sensor: q,
        omega_in_sensor_rad_s: omega,
        specific_force_in_sensor_m_s2: q.inverse() * specific_force_in_world,
        position_in_world_m: p,
    }
}

/// What an ideal IMU on a board in a calibration tumble measures `t_secs` after the tumble
/// started, the hand holding it about `held_at_in_world_m`.
///
/// This is the truth a virtual board follows instead of its segment's while its firmware
/// says a calibration motion is in progress.
pub fn tumble_truth_at(tumble: &Tumble, t_secs: f64, held_at_in_world_m: Vec3) -> ImuTruth {
    let frame = |t: f64| {
        (
            tumble.world_from_board(t),
            held_at_in_world_m + tumble.offset_in_world_m(t),
        )
    };
    let h = DIFF_STEP_SECS;
    imu_truth(frame(t_secs - h), frame(t_secs), frame(t_secs + h), h)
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

    /// The 26 directions of a cube's faces, edges and corners.
    fn cube_directions() -> Vec<Vec3> {
        let mut dirs = Vec::new();
        for i in -1..=1 {
            for j in -1..=1 {
                for k in -1..=1 {
                    if (i, j, k) != (0, 0, 0) {
                        dirs.push(Vec3::new(i as f64, j as f64, k as f64).normalize());
                    }
                }
            }
        }
        dirs
    }

    /// How many of the 26 cube directions are the nearest to at least two of `dirs`.
    fn bins_hit(dirs: &[Vec3]) -> usize {
        let bins = cube_directions();
        let mut hits = vec![0usize; bins.len()];
        for d in dirs {
            let nearest = (0..bins.len())
                .max_by(|&a, &b| bins[a].dot(d).total_cmp(&bins[b].dot(d)))
                .unwrap();
            hits[nearest] += 1;
        }
        hits.iter().filter(|&&h| h >= 2).count()
    }

    #[test]
    fn a_tumble_turns_gravity_and_the_field_through_every_direction_at_a_human_pace() {
        let field = crate::sensors::earth_field_in_world(0.5, 53.5_f64.to_radians());
        for seed in 1..=16 {
            let tumble = Tumble::new(seed);
            assert!((tumble.duration_secs() - 20.0).abs() < 0.5, "seed {seed}");
            let mut up = Vec::new();
            let mut north = Vec::new();
            let mut peak_rad_s: f64 = 0.0;
            let mut t = 0.0;
            while t < tumble.duration_secs() {
                let imu = tumble_truth_at(&tumble, t, Vec3::new(0.3, 0.0, 1.0));
                up.push(imu.world_from_sensor.inverse() * Vec3::z());
                north.push((imu.world_from_sensor.inverse() * field).normalize());
                peak_rad_s = peak_rad_s.max(imu.omega_in_sensor_rad_s.norm());
                t += 0.02;
            }
            let balance = |dirs: &[Vec3]| (dirs.iter().sum::<Vec3>() / dirs.len() as f64).norm();
            let (field_bins, up_bins) = (bins_hit(&north), bins_hit(&up));
            let report = format!(
                "seed {seed}: peak {:.1}°/s, field {field_bins} bins, balance {:.2}, gravity {up_bins} bins, balance {:.2}",
                peak_rad_s.to_degrees(),
                balance(&north),
                balance(&up)
            );
            assert!(peak_rad_s.to_degrees() <= 90.0, "{report}");
            // Of the 26 directions of a cube's faces, edges and corners, a hemisphere holds
            // about 17 and leaves the mean direction half a unit off centre.
            assert!(field_bins >= 17 && up_bins >= 20, "{report}");
            assert!(balance(&north) < 0.25 && balance(&up) < 0.25, "{report}");
        }
    }

    #[test]
    fn a_tumble_pauses_with_each_axis_up_and_moves_smoothly() {
        let tumble = Tumble::new(3);
        let pauses = tumble.pauses_secs();
        assert_eq!(pauses.len(), 6);
        let mut ups = Vec::new();
        for (start, end) in pauses {
            assert!(end - start >= 0.69, "{start}–{end}");
            let mid = 0.5 * (start + end);
            let still = tumble_truth_at(&tumble, mid, Vec3::zeros());
            assert!(still.omega_in_sensor_rad_s.norm() < 1e-9);
            let f = still.specific_force_in_sensor_m_s2;
            assert!((f.norm() - STANDARD_GRAVITY_M_S2).abs() < 1e-6);
            ups.push(f / f.norm());
        }
        // Each of ±x, ±y, ±z points up at one pause, within about 30° (the spiral passes the
        // edges at tilts from 60° to 120°) and the hand's few degrees.
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                assert!(
                    ups.iter().any(|u| sign * u[axis] > 0.85),
                    "axis {axis} sign {sign}: {ups:?}"
                );
            }
        }
        // No jolts: the specific force changes by less than 0.3 m/s² per 5 ms sample.
        let mut prev = tumble_truth_at(&tumble, 0.0, Vec3::zeros());
        let mut t = 0.005;
        while t < tumble.duration_secs() + 1.0 {
            let now = tumble_truth_at(&tumble, t, Vec3::zeros());
            let jump = (now.world_from_sensor * now.specific_force_in_sensor_m_s2
                - prev.world_from_sensor * prev.specific_force_in_sensor_m_s2)
                .norm();
            assert!(jump < 0.3, "at {t}: {jump}");
            prev = now;
            t += 0.005;
        }
    }

    #[test]
    fn tumbles_are_seeded() {
        let (a, b, c) = (Tumble::new(4), Tumble::new(4), Tumble::new(5));
        for t in [0.0, 3.3, 11.7, 19.0] {
            assert_eq!(a.world_from_board(t), b.world_from_board(t));
        }
        assert!(a.world_from_board(7.0).angle_to(&c.world_from_board(7.0)) > 1e-3);
    }
}
