//! Static-pose calibration of the sensor mounts.
//!
//! The subject stands in the neutral pose (every joint variable zero) for a few seconds.
//! Then every segment has the same orientation, a turn `R_h` about the vertical (the
//! subject's heading), so each mount follows from its sensor's mean orientation:
//! `segment_from_sensor = R_hᵀ · world_from_sensor`. The heading is the one free parameter:
//! it is taken from the pelvis and torso sensors through their mounts as given in the body
//! model (a belt or vest fixes their yaw well), and every mount's tilt and yaw are then
//! re-estimated. The window is rejected if any sensor turned faster than
//! [`MAX_STILL_RATE_RAD_S`].
//!
//! The mount estimate is ubk-core's [`calib::calibrate_static`]; this module adds the
//! collection over a window, the mean orientation and the stillness check.
//!
//! One pose cannot tell an arm sensor's heading offset (9D headings differ between boards by
//! a few degrees: residual magnetometer hard/soft iron, and tilt error seen through the
//! field's dip) from a yaw of its mount. [`two_pose_outcome`] adds a T-pose window and
//! measures the offsets ([`calib::calibrate_two_poses`]); the pipeline applies them as
//! [`CalibrationOutcome::alignment`].

use ubk_core::calib::{self, Heading, StaticPose};
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::{Quat, Vec3};

/// The largest rotation rate of a still subject, rad/s (10°/s).
pub const MAX_STILL_RATE_RAD_S: f64 = 10.0 * core::f64::consts::PI / 180.0;

/// The rotation rate is measured between samples at least this far apart, seconds: over one
/// 5 ms sample period the fused estimates' jitter alone reads several °/s, which would make
/// a subject holding a pose with normal sway (≈5°/s) look moving.
pub const RATE_BASELINE_SECS: f64 = 0.1;

/// The result of one calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationOutcome {
    /// The model with the new mounts (`None` if the window was rejected).
    pub model: Option<BodyModel>,
    /// Angle between the old and the new mount per sensor, radians.
    pub mount_correction_rad: SegmentMap<f64>,
    /// The subject's heading (pelvis x axis) in the window, radians from east toward north.
    pub heading_rad: f64,
    /// Largest rotation rate seen, rad/s.
    pub max_rate_rad_s: f64,
    /// The subject was still.
    pub still: bool,
    /// Per sensor, the heading alignment to apply to its readings before the IK
    /// (`R_z(h_n) · world_from_sensor`, see [`calib::Calibration::alignment`]): identity for a
    /// one-pose calibration, measured for the arm sensors by [`two_pose_outcome`].
    pub alignment: SegmentMap<Quat>,
    /// The mean sensor orientations over the window (raw readings, before any alignment).
    pub mean_world_from_sensor: SegmentMap<Quat>,
}

/// Collects the static window frame by frame.
#[derive(Debug, Clone)]
pub struct CalibrationCollector {
    hold_secs: f64,
    pose: StaticPose,
    start_secs: Option<f64>,
    last: Option<(f64, SegmentMap<Quat>)>,
    sums: SegmentMap<nalgebra::Vector4<f64>>,
    reference: Option<SegmentMap<Quat>>,
    max_rate_rad_s: f64,
    elapsed_secs: f64,
}

impl CalibrationCollector {
    /// A collector for a window of `hold_secs` while the subject holds `pose`.
    pub fn new(hold_secs: f64, pose: StaticPose) -> Self {
        Self {
            hold_secs: hold_secs.max(0.1),
            pose,
            start_secs: None,
            last: None,
            sums: SegmentMap::splat(nalgebra::Vector4::zeros()),
            reference: None,
            max_rate_rad_s: 0.0,
            elapsed_secs: 0.0,
        }
    }

    /// Adds the sensors' orientations at host time `t_secs`.
    pub fn push(&mut self, t_secs: f64, world_from_sensor: &SegmentMap<Quat>) {
        let start = *self.start_secs.get_or_insert(t_secs);
        self.elapsed_secs = t_secs - start;
        let anchor_due = match &self.last {
            Some((t0, prev)) => {
                let dt = t_secs - t0;
                if dt >= RATE_BASELINE_SECS {
                    for s in Segment::ALL {
                        let rate = prev[s].angle_to(&world_from_sensor[s]) / dt;
                        self.max_rate_rad_s = self.max_rate_rad_s.max(rate);
                    }
                }
                dt >= RATE_BASELINE_SECS
            }
            None => true,
        };
        if anchor_due {
            self.last = Some((t_secs, *world_from_sensor));
        }
        let reference = *self.reference.get_or_insert(*world_from_sensor);
        for s in Segment::ALL {
            // Sign-align with the first sample so the chordal mean is meaningful.
            let mut c = world_from_sensor[s].quaternion().coords;
            if c.dot(&reference[s].quaternion().coords) < 0.0 {
                c = -c;
            }
            self.sums[s] += c;
        }
    }

    /// Fraction of the window collected.
    pub fn progress(&self) -> f64 {
        (self.elapsed_secs / self.hold_secs).clamp(0.0, 1.0)
    }

    /// Still so far.
    pub fn still(&self) -> bool {
        self.max_rate_rad_s <= MAX_STILL_RATE_RAD_S
    }

    /// The window is complete.
    pub fn done(&self) -> bool {
        self.elapsed_secs >= self.hold_secs
    }

    /// The mean orientation of every sensor over the window so far (chordal mean).
    pub fn mean(&self) -> SegmentMap<Quat> {
        self.sums.map(|_, c| {
            let n = c.norm();
            if n > 1e-9 {
                Quat::new_unchecked(nalgebra::Quaternion::from(c / n))
            } else {
                Quat::identity()
            }
        })
    }

    /// Computes the mounts for `model` from the window.
    pub fn finish(&self, model: &BodyModel) -> CalibrationOutcome {
        let mean = self.mean();
        let heading_rad = subject_heading(model, &mean);
        // The mounts themselves are ubk-core's one-pose calibration (N-pose or T-pose), with
        // the heading taken from the pelvis and torso through their nominal mounts (the
        // arms' pose does not change the trunk's heading).
        let calibration = calib::calibrate_static(
            model,
            self.pose,
            &mean,
            Heading::Known {
                subject_heading_rad: heading_rad,
            },
        )
        .ok();
        let mounts = calibration.map_or(model.segment_from_sensor, |c| c.segment_from_sensor);
        let mount_correction_rad =
            SegmentMap::from_fn(|s| model.segment_from_sensor[s].angle_to(&mounts[s]));
        let still = self.still() && self.last.is_some() && calibration.is_some();
        CalibrationOutcome {
            model: still.then(|| model.with_mounts(mounts)),
            mount_correction_rad,
            heading_rad,
            max_rate_rad_s: self.max_rate_rad_s,
            still,
            alignment: SegmentMap::splat(Quat::identity()),
            mean_world_from_sensor: mean,
        }
    }
}

/// Two-pose calibration from an N-pose window (`first`) and a T-pose window (`second`,
/// both arms abducted 90°, elbows straight) held without turning.
///
/// One pose cannot tell a sensor's heading offset (its fused heading differs from the
/// others' by the magnetometer's residual hard/soft-iron errors and by its tilt error seen
/// through the field's dip) from a yaw of its mount; the one-pose calibration puts it all
/// in the mount, which is exact only in that pose: with the arm raised by `θ` the offset
/// `h` turns into a joint error of about `2 sin(θ/2) h` (twice `h` over the head). The arm's
/// known rotation axis between the two poses (horizontal, anterior) measures `h` for each
/// arm sensor ([`calib::calibrate_two_poses`]); the pelvis and torso sensors stay the
/// heading reference, with the subject's heading from their nominal mounts as in
/// [`CalibrationCollector::finish`].
pub fn two_pose_outcome(
    model: &BodyModel,
    first: &CalibrationOutcome,
    second: &CalibrationOutcome,
) -> CalibrationOutcome {
    let n = &first.mean_world_from_sensor;
    let heading_rad = subject_heading(model, n);
    let calibration = calib::calibrate_two_poses(
        model,
        n,
        &second.mean_world_from_sensor,
        Heading::Known {
            subject_heading_rad: heading_rad,
        },
    )
    .ok();
    let mounts = calibration.map_or(model.segment_from_sensor, |c| c.segment_from_sensor);
    let still = first.still && second.still && calibration.is_some();
    CalibrationOutcome {
        model: still.then(|| model.with_mounts(mounts)),
        mount_correction_rad: SegmentMap::from_fn(|s| {
            model.segment_from_sensor[s].angle_to(&mounts[s])
        }),
        heading_rad,
        max_rate_rad_s: first.max_rate_rad_s.max(second.max_rate_rad_s),
        still,
        alignment: calibration.map_or(SegmentMap::splat(Quat::identity()), |c| c.alignment),
        mean_world_from_sensor: *n,
    }
}

/// Heading of the pelvis and torso (circular mean of their x axes' yaw) through the mounts of
/// `model`.
pub fn subject_heading(model: &BodyModel, world_from_sensor: &SegmentMap<Quat>) -> f64 {
    let mut sum = nalgebra::Vector2::zeros();
    for s in [Segment::Pelvis, Segment::Torso] {
        let seg = model.world_from_segment(s, &world_from_sensor[s]);
        let x = seg * Vec3::x();
        let horizontal = nalgebra::Vector2::new(x.x, x.y);
        if horizontal.norm() > 1e-6 {
            sum += horizontal.normalize();
        }
    }
    if sum.norm() > 1e-9 {
        sum.y.atan2(sum.x)
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_core::so3;

    #[test]
    fn recovers_mounts_from_a_still_neutral_pose() {
        let model = BodyModel::from_height(1.7).unwrap();
        let heading = so3::exp_quat(&Vec3::new(0.0, 0.0, 0.7));
        let true_mounts = SegmentMap::from_fn(|s| {
            if matches!(s, Segment::Pelvis | Segment::Torso) {
                Quat::identity()
            } else {
                so3::exp_quat(&Vec3::new(0.1 * s.index() as f64, -0.2, 1.0))
            }
        });
        let readings = true_mounts.map(|_, m| heading * m);
        let mut c = CalibrationCollector::new(1.0, StaticPose::NPose);
        for i in 0..=100 {
            c.push(i as f64 * 0.01, &readings);
        }
        assert!(c.done());
        let out = c.finish(&model);
        assert!(out.still);
        assert!((out.heading_rad - 0.7).abs() < 1e-9);
        let m = out.model.unwrap();
        for s in Segment::ALL {
            assert!(m.segment_from_sensor[s].angle_to(&true_mounts[s]) < 1e-9);
        }
    }

    #[test]
    fn recovers_mounts_from_a_still_t_pose() {
        let model = BodyModel::from_height(1.7).unwrap();
        let heading = so3::exp_quat(&Vec3::new(0.0, 0.0, -1.2));
        let true_mounts = SegmentMap::from_fn(|s| {
            if matches!(s, Segment::Pelvis | Segment::Torso) {
                Quat::identity()
            } else {
                so3::exp_quat(&Vec3::new(-0.3, 0.05 * s.index() as f64, 0.8))
            }
        });
        let subject_from_segment = StaticPose::TPose.subject_from_segment(&model);
        let readings = SegmentMap::from_fn(|s| heading * subject_from_segment[s] * true_mounts[s]);
        let mut c = CalibrationCollector::new(1.0, StaticPose::TPose);
        for i in 0..=100 {
            c.push(i as f64 * 0.01, &readings);
        }
        let out = c.finish(&model);
        assert!(out.still);
        assert!((out.heading_rad + 1.2).abs() < 1e-9);
        let m = out.model.unwrap();
        for s in Segment::ALL {
            assert!(
                m.segment_from_sensor[s].angle_to(&true_mounts[s]) < 1e-9,
                "{s:?}"
            );
        }
        // The same readings taken as an N-pose put the arms' mounts 90° off.
        let mut wrong = CalibrationCollector::new(1.0, StaticPose::NPose);
        for i in 0..=100 {
            wrong.push(i as f64 * 0.01, &readings);
        }
        let m = wrong.finish(&model).model.unwrap();
        let upper = Segment::UpperArmR;
        assert!(m.segment_from_sensor[upper].angle_to(&true_mounts[upper]) > 1.0);
    }

    #[test]
    fn two_poses_recover_mounts_and_heading_offsets() {
        let model = BodyModel::from_height(1.7).unwrap();
        let psi = 0.4;
        let heading = so3::exp_quat(&Vec3::new(0.0, 0.0, psi));
        let true_mounts = SegmentMap::from_fn(|s| {
            if matches!(s, Segment::Pelvis | Segment::Torso) {
                Quat::identity()
            } else {
                so3::exp_quat(&Vec3::new(0.2, -0.1 * s.index() as f64, 1.3))
            }
        });
        // Each arm sensor's own heading reference is off by a few degrees.
        let offset = SegmentMap::from_fn(|s| match s {
            Segment::Pelvis | Segment::Torso => 0.0,
            _ => (1.0 + s.index() as f64).to_radians(),
        });
        let reading = |pose: StaticPose| {
            let p = pose.subject_from_segment(&model);
            SegmentMap::from_fn(|s| {
                so3::exp_quat(&Vec3::new(0.0, 0.0, -offset[s])) * heading * p[s] * true_mounts[s]
            })
        };
        let window = |pose: StaticPose| {
            let mut c = CalibrationCollector::new(1.0, pose);
            for i in 0..=100 {
                c.push(i as f64 * 0.01, &reading(pose));
            }
            c.finish(&model)
        };
        let out = two_pose_outcome(
            &model,
            &window(StaticPose::NPose),
            &window(StaticPose::TPose),
        );
        assert!(out.still);
        let m = out.model.unwrap();
        for s in Segment::ALL {
            assert!(
                m.segment_from_sensor[s].angle_to(&true_mounts[s]) < 1e-9,
                "{s:?}"
            );
            let h = so3::log_quat(&out.alignment[s]).z;
            assert!((h - offset[s]).abs() < 1e-9, "{s:?}: {h} vs {}", offset[s]);
        }
        // The one-pose calibration of the same N-pose leaves no alignment.
        let one = window(StaticPose::NPose);
        assert!(one.alignment.0.iter().all(|q| q.angle() < 1e-12));
    }

    #[test]
    fn motion_rejects_the_window() {
        let model = BodyModel::from_height(1.7).unwrap();
        let mut c = CalibrationCollector::new(0.5, StaticPose::NPose);
        for i in 0..=50 {
            let q = so3::exp_quat(&Vec3::new(0.0, 0.0, i as f64 * 0.02));
            c.push(i as f64 * 0.01, &SegmentMap::splat(q));
        }
        let out = c.finish(&model);
        assert!(!out.still);
        assert!(out.model.is_none());
    }
}
