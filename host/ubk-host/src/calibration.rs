//! Static-pose calibration of the sensor mounts.
//!
//! The subject stands in the neutral pose (every joint variable zero) for a few seconds.
//! Then every segment has the same orientation, a turn `R_h` about the vertical (the
//! subject's heading), so each mount follows from its sensor's mean orientation:
//! `segment_from_sensor = R_hᵀ · world_from_sensor`. The heading is the one free parameter:
//! it is taken from the pelvis and torso sensors through their mounts as given in the body
//! model (a belt or vest fixes their yaw well), and every mount's tilt and yaw are then
//! re-estimated, unless the caller states the heading ([`Facing::Known`]).
//!
//! # Stillness
//!
//! The window is cut into sub-windows of [`SUBWINDOW_SECS`]; the subject was still if no
//! sensor's mean orientation over one sub-window is more than [`MAX_STILL_DRIFT_RAD`] from
//! its mean over any other. Sample-to-sample differences would read the per-sample noise of
//! the orientations as motion (5° of white noise at 100 Hz is ~700°/s of "rate"); means over
//! 25 samples cut that noise five-fold, while a real turn of 20°/s for 0.3 s (6°) moves the
//! means by its full size.
//!
//! The mount estimate is ubk-core's [`calib::calibrate_static`]; this module adds the
//! collection over a window, the mean orientation and the stillness check.
//!
//! One pose cannot tell an arm sensor's heading offset (9D headings differ between boards by
//! a few degrees: residual magnetometer hard/soft iron, and tilt error seen through the
//! field's dip) from a yaw of its mount. [`two_pose_outcome`] adds a T-pose window and
//! measures the offsets ([`calib::calibrate_two_poses`]); the pipeline applies them as
//! [`CalibrationOutcome::alignment`].

mod functional;
mod raw_rates;

pub use functional::{
    AxisSource, ElbowHeading, ElbowReport, FunctionalOutcome, HeadingKept,
    MAX_ELBOW_HEADING_CORRECTION_RAD, Pronation, apply_elbow_axes, describe_elbow,
    describe_elbow_from, describe_heading, elbow_axes, elbow_axes_with_rates,
    functional_calibration, functional_calibration_with_rates, functional_elbows,
    functional_elbows_with_gaps, functional_elbows_with_rates, without_gaps,
};
pub use raw_rates::{MAX_RATE_PAIRS, RateSample, SegmentRates, paired_rates, raw_rates};
use ubk_core::calib::{self, Heading, StaticPose};
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::{Quat, Vec3};

/// The largest drift (rad, 4°) between two sub-window means of one sensor of a still
/// subject (module docs). Noise of 5° rms per sample at 100 Hz gives at most ~3°; normal sway
/// while holding a pose 1–2°.
pub const MAX_STILL_DRIFT_RAD: f64 = 4.0 * core::f64::consts::PI / 180.0;

/// Length of the sub-windows whose mean orientations are compared, seconds.
pub const SUBWINDOW_SECS: f64 = 0.25;

/// Where the subject's heading in the calibration window comes from.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Facing {
    /// The pelvis and torso sensors through their mounts as the body model gives them (the
    /// default for recordings: the belt and vest are worn as the model says).
    #[default]
    TrunkSensors,
    /// The subject faced this heading (rad, counter-clockwise from world +x).
    Known {
        /// The heading, rad.
        heading_rad: f64,
    },
}

/// The result of one calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationOutcome {
    /// The model with the new mounts (`None` if the window was rejected).
    pub model: Option<BodyModel>,
    /// Angle between the old and the new mount per sensor, radians.
    pub mount_correction_rad: SegmentMap<f64>,
    /// The subject's heading (pelvis x axis) in the window, radians from east toward north.
    pub heading_rad: f64,
    /// Largest rate between adjacent sub-window means (a low-passed rotation rate), rad/s.
    pub max_rate_rad_s: f64,
    /// Largest drift between two sub-window means of one sensor, rad (see the module docs).
    pub motion_rad: f64,
    /// The sensor that drifted most (`None` with fewer than two sub-windows).
    pub moving_segment: Option<Segment>,
    /// Sub-windows the window was cut into.
    pub subwindows: usize,
    /// The heading was taken from the trunk sensors' nominal mounts, not stated.
    pub heading_from_trunk_sensors: bool,
    /// The subject was still.
    pub still: bool,
    /// Per sensor, the heading alignment to apply to its readings before the IK
    /// (`R_z(h_n) · world_from_sensor`, see [`calib::Calibration::alignment`]): identity for a
    /// one-pose calibration, measured for the arm sensors by [`two_pose_outcome`].
    pub alignment: SegmentMap<Quat>,
    /// The mean sensor orientations over the window (raw readings, before any alignment).
    pub mean_world_from_sensor: SegmentMap<Quat>,
    /// The pose held in the window (for a two-pose calibration, the first).
    pub pose: StaticPose,
    /// A two-pose calibration ([`two_pose_outcome`]).
    pub two_pose: bool,
}

/// Collects the static window frame by frame.
#[derive(Debug, Clone)]
pub struct CalibrationCollector {
    hold_secs: f64,
    pose: StaticPose,
    start_secs: Option<f64>,
    sums: SegmentMap<nalgebra::Vector4<f64>>,
    reference: Option<SegmentMap<Quat>>,
    elapsed_secs: f64,
    /// The open sub-window: its start and its sign-aligned quaternion sums.
    sub_start_secs: f64,
    sub_sums: SegmentMap<nalgebra::Vector4<f64>>,
    sub_count: usize,
    /// Samples in the first closed sub-window.
    first_sub_count: Option<usize>,
    /// The closed sub-windows' mid times and mean orientations.
    sub_means: Vec<(f64, SegmentMap<Quat>)>,
}

/// How far a set of sub-window means moved: the largest drift between any two of one sensor
/// (rad, and which sensor), and the largest rate between adjacent ones (rad/s).
fn drift(sub_means: &[(f64, SegmentMap<Quat>)]) -> (f64, Option<Segment>, f64) {
    let mut worst = (0.0, None);
    let mut rate: f64 = 0.0;
    for (i, (ti, a)) in sub_means.iter().enumerate() {
        for (_, b) in &sub_means[i + 1..] {
            for s in Segment::ALL {
                let d = a[s].angle_to(&b[s]);
                if d > worst.0 || worst.1.is_none() {
                    worst = (d, Some(s));
                }
            }
        }
        if let Some((tn, n)) = sub_means.get(i + 1) {
            let dt = (tn - ti).max(1e-9);
            for s in Segment::ALL {
                rate = rate.max(a[s].angle_to(&n[s]) / dt);
            }
        }
    }
    (worst.0, worst.1, rate)
}

fn chordal_mean(c: &nalgebra::Vector4<f64>) -> Quat {
    let n = c.norm();
    if n > 1e-9 && n.is_finite() {
        Quat::new_unchecked(nalgebra::Quaternion::from(c / n))
    } else {
        Quat::identity()
    }
}

impl CalibrationCollector {
    /// A collector for a window of `hold_secs` while the subject holds `pose`.
    pub fn new(hold_secs: f64, pose: StaticPose) -> Self {
        Self {
            hold_secs: hold_secs.max(0.1),
            pose,
            start_secs: None,
            sums: SegmentMap::splat(nalgebra::Vector4::zeros()),
            reference: None,
            elapsed_secs: 0.0,
            sub_start_secs: 0.0,
            sub_sums: SegmentMap::splat(nalgebra::Vector4::zeros()),
            sub_count: 0,
            first_sub_count: None,
            sub_means: Vec::new(),
        }
    }

    /// Adds the sensors' orientations at host time `t_secs`.
    pub fn push(&mut self, t_secs: f64, world_from_sensor: &SegmentMap<Quat>) {
        let start = *self.start_secs.get_or_insert(t_secs);
        self.elapsed_secs = t_secs - start;
        if self.sub_count > 0 && t_secs - self.sub_start_secs >= SUBWINDOW_SECS {
            self.close_subwindow();
        }
        if self.sub_count == 0 {
            self.sub_start_secs = t_secs;
        }
        let reference = *self.reference.get_or_insert(*world_from_sensor);
        for s in Segment::ALL {
            // Sign-align with the first sample so the chordal mean is meaningful.
            let mut c = world_from_sensor[s].quaternion().coords;
            if c.dot(&reference[s].quaternion().coords) < 0.0 {
                c = -c;
            }
            self.sums[s] += c;
            self.sub_sums[s] += c;
        }
        self.sub_count += 1;
    }

    fn close_subwindow(&mut self) {
        let mean = self.sub_sums.map(|_, c| chordal_mean(&c));
        self.sub_means
            .push((self.sub_start_secs + 0.5 * SUBWINDOW_SECS, mean));
        self.first_sub_count.get_or_insert(self.sub_count);
        self.sub_sums = SegmentMap::splat(nalgebra::Vector4::zeros());
        self.sub_count = 0;
    }

    /// The closed sub-windows, with the open one if it holds at least half as many samples
    /// as a closed one (a few samples alone would bring back the per-sample noise).
    fn all_sub_means(&self) -> Vec<(f64, SegmentMap<Quat>)> {
        let mut all = self.sub_means.clone();
        let full = self.first_sub_count.unwrap_or(0);
        if self.sub_count > 0 && 2 * self.sub_count >= full {
            all.push((
                self.sub_start_secs + 0.5 * SUBWINDOW_SECS,
                self.sub_sums.map(|_, c| chordal_mean(&c)),
            ));
        }
        all
    }

    /// Fraction of the window collected.
    pub fn progress(&self) -> f64 {
        (self.elapsed_secs / self.hold_secs).clamp(0.0, 1.0)
    }

    /// Still so far (the closed sub-windows' drift within [`MAX_STILL_DRIFT_RAD`]).
    pub fn still(&self) -> bool {
        drift(&self.sub_means).0 <= MAX_STILL_DRIFT_RAD
    }

    /// The largest drift so far between two closed sub-windows' means of one sensor (rad),
    /// and that sensor (`None` before two sub-windows closed): the stillness figure of
    /// [`CalibrationOutcome::motion_rad`] while the window is being collected. It only grows
    /// as sub-windows are added, so once above [`MAX_STILL_DRIFT_RAD`] the window is lost.
    pub fn drift_so_far(&self) -> (f64, Option<Segment>) {
        let (d, s, _) = drift(&self.sub_means);
        (d, s)
    }

    /// The window is complete.
    pub fn done(&self) -> bool {
        self.elapsed_secs >= self.hold_secs
    }

    /// The mean orientation of every sensor over the window so far (chordal mean).
    pub fn mean(&self) -> SegmentMap<Quat> {
        self.sums.map(|_, c| chordal_mean(&c))
    }

    /// Computes the mounts for `model` from the window, the heading from the trunk sensors.
    pub fn finish(&self, model: &BodyModel) -> CalibrationOutcome {
        self.finish_facing(model, Facing::TrunkSensors)
    }

    /// Computes the mounts for `model` from the window, the subject's heading from `facing`.
    pub fn finish_facing(&self, model: &BodyModel, facing: Facing) -> CalibrationOutcome {
        let mean = self.mean();
        let (heading_rad, heading_from_trunk_sensors) = match facing {
            Facing::TrunkSensors => (subject_heading(model, &mean), true),
            Facing::Known { heading_rad } => (heading_rad, false),
        };
        let subs = self.all_sub_means();
        let (motion_rad, moving_segment, max_rate_rad_s) = drift(&subs);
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
        // Two sub-windows at least: one alone cannot tell motion from a pose.
        let still = motion_rad <= MAX_STILL_DRIFT_RAD && subs.len() >= 2 && calibration.is_some();
        CalibrationOutcome {
            model: still.then(|| model.with_mounts(mounts)),
            mount_correction_rad,
            heading_rad,
            max_rate_rad_s,
            motion_rad,
            moving_segment,
            subwindows: subs.len(),
            heading_from_trunk_sensors,
            still,
            alignment: SegmentMap::splat(Quat::identity()),
            mean_world_from_sensor: mean,
            pose: self.pose,
            two_pose: false,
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
        motion_rad: first.motion_rad.max(second.motion_rad),
        moving_segment: if first.motion_rad >= second.motion_rad {
            first.moving_segment
        } else {
            second.moving_segment
        },
        subwindows: first.subwindows.min(second.subwindows),
        heading_from_trunk_sensors: true,
        still,
        alignment: calibration.map_or(SegmentMap::splat(Quat::identity()), |c| c.alignment),
        mean_world_from_sensor: *n,
        pose: first.pose,
        two_pose: true,
    }
}

/// A sensor's name for people (`right forearm`), by its segment.
pub fn sensor_name(s: Segment) -> &'static str {
    match s {
        Segment::Pelvis => "pelvis",
        Segment::Torso => "torso",
        Segment::UpperArmR => "right upper-arm",
        Segment::UpperArmL => "left upper-arm",
        Segment::ForearmR => "right forearm",
        Segment::ForearmL => "left forearm",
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
    use ubk_sim::rng::Lcg;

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

    /// A 2 s window at 100 Hz of six sensors with `noise_deg` rms per sample, the torso
    /// turning at `rate_deg_s` for `move_secs` from 0.8 s.
    fn window(seed: u64, noise_deg: f64, rate_deg_s: f64, move_secs: f64) -> CalibrationOutcome {
        let model = BodyModel::from_height(1.7).unwrap();
        let mut rng = Lcg(seed);
        let base =
            SegmentMap::from_fn(|s| so3::exp_quat(&Vec3::new(0.1, -0.3, 0.2 * s.index() as f64)));
        let mut c = CalibrationCollector::new(2.0, StaticPose::NPose);
        for i in 0..=200 {
            let t = i as f64 * 0.01;
            let turned = (t - 0.8).clamp(0.0, move_secs) * rate_deg_s.to_radians();
            let r = SegmentMap::from_fn(|s| {
                let motion = if s == Segment::Torso {
                    so3::exp_quat(&Vec3::new(0.0, 0.0, turned))
                } else {
                    Quat::identity()
                };
                motion * base[s] * rng.rotation(noise_deg.to_radians())
            });
            c.push(t, &r);
        }
        c.finish(&model)
    }

    #[test]
    fn a_still_subject_with_five_degrees_of_noise_is_still() {
        for seed in 0..40 {
            let out = window(seed, 5.0, 0.0, 0.0);
            assert!(
                out.still,
                "seed {seed}: drift {:.2}°",
                out.motion_rad.to_degrees()
            );
            assert_eq!(out.subwindows, 8);
        }
    }

    #[test]
    fn twenty_degrees_per_second_for_a_third_of_a_second_is_motion() {
        for seed in 0..40 {
            let out = window(seed, 5.0, 20.0, 0.3);
            assert!(
                !out.still,
                "seed {seed}: drift {:.2}°",
                out.motion_rad.to_degrees()
            );
            assert_eq!(out.moving_segment, Some(Segment::Torso));
            assert!(out.model.is_none());
        }
        // Without noise as well.
        assert!(!window(1, 0.0, 20.0, 0.3).still);
    }

    #[test]
    fn a_stated_facing_is_used_not_the_trunk_sensors() {
        let model = BodyModel::from_height(1.7).unwrap();
        // Trunk sensors worn turned 40° from the model's nominal mounts: their heading lies.
        let worn = so3::exp_quat(&Vec3::new(0.0, 0.0, 0.7));
        let facing = so3::exp_quat(&Vec3::new(0.0, 0.0, -0.3));
        let mounts = SegmentMap::from_fn(|s| {
            worn * so3::exp_quat(&Vec3::new(0.05 * s.index() as f64, 0.0, 0.0))
        });
        let r = SegmentMap::from_fn(|s| facing * mounts[s]);
        let mut c = CalibrationCollector::new(1.0, StaticPose::NPose);
        for i in 0..=100 {
            c.push(i as f64 * 0.01, &r);
        }
        let guessed = c.finish(&model);
        assert!(guessed.heading_from_trunk_sensors);
        assert!((guessed.heading_rad - 0.4).abs() < 1e-9);
        let stated = c.finish_facing(&model, Facing::Known { heading_rad: -0.3 });
        assert!(!stated.heading_from_trunk_sensors);
        let m = stated.model.unwrap();
        for s in Segment::ALL {
            let d = so3::log_quat(&(m.segment_from_sensor[s].inverse() * mounts[s])).norm();
            assert!(d < 1e-9, "{s}: {d}");
        }
    }

    #[test]
    fn the_functional_step_recovers_a_carrying_angle_and_falls_back_without_motion() {
        use ubk_core::kinematics::{JointVariables, forward};
        let mut truth = BodyModel::from_height(1.7).unwrap();
        truth.arms.right.elbow_axis_in_upper_arm =
            so3::exp_quat(&Vec3::new(0.25, 0.0, 0.0)) * -Vec3::y();
        let mounts = SegmentMap::from_fn(|s| {
            so3::exp_quat(&Vec3::new(0.4, 1.0 - 0.3 * s.index() as f64, 2.0))
        });
        let truth = truth.with_mounts(mounts);
        // The mounts as a static pose gives them; only the right elbow moves.
        let host = BodyModel::from_height(1.7).unwrap().with_mounts(mounts);
        let frames: Vec<SegmentMap<Quat>> = (0..1500)
            .map(|k| {
                let t = k as f64 * 0.01;
                let mut q = JointVariables::ZERO;
                q.shoulder.right = Vec3::new(-0.3 * (0.6 * t).sin(), -0.4 * (0.4 * t).sin(), 0.2);
                q.elbow_rad.right = 1.0 - (1.5 * t).cos();
                forward(&truth, &Quat::identity(), &q).world_from_sensor(&truth)
            })
            .collect();
        let (m, reports) = functional_elbows(&host, &frames);
        let right = reports.right.unwrap();
        assert!(
            (m.arms.right.elbow_axis_in_upper_arm - truth.arms.right.elbow_axis_in_upper_arm)
                .norm()
                < 1e-9
        );
        assert!((right.calibration.change_rad - 0.25).abs() < 1e-9);
        assert!(matches!(
            reports.left,
            Err(ubk_core::calib::hinge::HingeError::TooLittleMotion { .. })
        ));
        assert_eq!(m.arms.left, host.arms.left);
    }

    #[test]
    fn the_functional_step_skips_an_arms_frames_with_gaps() {
        use ubk_core::kinematics::{JointVariables, forward};
        let mut truth = BodyModel::from_height(1.7).unwrap();
        truth.arms.right.elbow_axis_in_upper_arm =
            so3::exp_quat(&Vec3::new(0.2, 0.0, 0.0)) * -Vec3::y();
        let mounts =
            SegmentMap::from_fn(|s| so3::exp_quat(&Vec3::new(-0.3, 0.2 * s.index() as f64, 1.2)));
        let truth = truth.with_mounts(mounts);
        let host = BodyModel::from_height(1.7).unwrap().with_mounts(mounts);
        let mut frames: Vec<SegmentMap<Quat>> = (0..1500)
            .map(|k| {
                let t = k as f64 * 0.01;
                let mut q = JointVariables::ZERO;
                q.shoulder.right = Vec3::new(-0.4 * (0.7 * t).sin(), -0.5 * (0.3 * t).sin(), 0.3);
                q.elbow_rad.right = 1.0 - (1.3 * t).cos();
                forward(&truth, &Quat::identity(), &q).world_from_sensor(&truth)
            })
            .collect();
        // The right upper-arm board drops out for 3 s: the timeline holds its last reading
        // while the forearm moves on, and flags the gap.
        let mut gaps = vec![SegmentMap::splat(false); frames.len()];
        let held = frames[600][Segment::UpperArmR];
        for k in 600..900 {
            frames[k][Segment::UpperArmR] = held;
            gaps[k][Segment::UpperArmR] = true;
        }
        let (m, reports) = functional_elbows_with_gaps(&host, frames.iter().zip(gaps.iter()));
        assert!(reports.right.is_ok());
        let want = truth.arms.right.elbow_axis_in_upper_arm;
        assert!((m.arms.right.elbow_axis_in_upper_arm - want).norm() < 1e-9);
        // Taken as readings, the held ones are elbow motion that never happened.
        let (blind, _) = functional_elbows(&host, &frames);
        let err = (blind.arms.right.elbow_axis_in_upper_arm - want).norm();
        assert!(err > 1e-3, "{err}");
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
