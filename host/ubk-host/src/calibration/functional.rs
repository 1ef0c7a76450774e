//! The functional step: each elbow's hinge axis from the subject's own elbow motion, and
//! from the two axes the subject's heading.
//!
//! # Heading from the elbows
//!
//! A static pose fixes every mount but one common turn about the vertical, the subject's
//! heading, which the static calibration takes from the pelvis and torso sensors through
//! their nominal mounts ([`super::Facing::TrunkSensors`]). A belt or vest worn a few degrees
//! off turns every segment frame by that much, which shows as joint error wherever a joint
//! moves far from the pose (the simulator's trunk straps, 2° rms per axis, cost up to 2° of
//! joint RMS over the paper's experiments).
//!
//! The functional step measures each elbow's hinge axis in its upper-arm sensor's frame
//! from the motion alone, whatever the mount. Through the static mounts, the axis lands in
//! the upper-arm frame of the static pose; its yaw there against the model's elbow axis (the
//! turn about the subject's vertical, read in the subject frame of the pose) is how far that
//! arm says the heading is off. In the neutral pose, with the arms hanging and palms to the
//! thighs, a humerus turned in or out turns its elbow axis about the vertical too, but a
//! mirror image: the right arm's yaw by `+ε`, the left arm's by `−ε`. The mean of the two
//! arms cancels such a symmetric turn and keeps the common one, the heading error:
//!
//! `ψ' = ψ + atan2(Σ sin δ_side, Σ cos δ_side)`, `δ_side` the yaw from the model's axis to
//! the measured one.
//!
//! The mounts are then calibrated again from the same static window with `ψ'`, and the axes
//! applied to them. Only both arms together tell the heading, so an arm that did not move
//! enough (or whose axis is near vertical in the pose, as in a T-pose) keeps the static
//! heading; so do a stated heading and a two-pose calibration. With noise-free data the
//! step recovers the true heading and mounts exactly (tests below).
//!
//! # Axes from the gyros
//!
//! The orientation form of the axis estimate ([`RelativeAxisAccumulator`]) compares the two
//! sensors' orientations in one world frame: a heading offset between them that changes
//! during the take (a magnetic disturbance at one board, 6D fusion drifting on its own at
//! each) reads as relative rotation about the vertical and tilts the axis. A recording made
//! with `ubk record --raw` holds each board's gyro readings ([`super::raw_rates()`]); from them
//! the rate form ([`axes_from_rates`], Seel, Raisch and Schauer 2014) needs no common
//! heading. The axes' signs are then paired from the orientations' inclinations only
//! ([`pair_signs`]), which no heading error touches. [`elbow_axes_with_rates`] prefers the
//! gyros for every arm whose two boards recorded them, and falls back on the orientations
//! where the gyro estimate fails (too little motion, not a hinge); [`AxisSource`] says which
//! was used.
//!
//! # A forearm that turns too
//!
//! A real forearm pronates and supinates while the elbow bends: the forearm's sensor turns
//! with the radius about the forearm's long axis as well, and the one-axis estimate tilts
//! towards that axis (by 5–10° for ±20–45° of turn, simulated with 1° of noise) or, for a
//! larger turn, refuses the take as not a hinge. So the orientation form also runs the two-axis fit
//! ([`ubk_core::calib::two_dof`]: flexion axis fixed in the upper-arm sensor, pronation axis
//! fixed in the forearm sensor) on the same gap-free frames, and where its residuals say the
//! forearm turned ([`TwoDofAxes::pronation_observed`]) the flexion axis is the fit's; the
//! report then gives the pronation axis ([`Pronation`]). Where they say it did not, the
//! one-axis estimate is used as it was, to the bit.
//!
//! The fit needs the relative rate at each sample. A central difference of neighbouring
//! frames would read the orientations' per-sample noise as rate (1° of white noise at
//! 100 Hz is about 1.2 rad/s, as much as the elbow's motion): each rate is the difference
//! of the relative rotations [`RATE_HALF_BASELINE_FRAMES`] frames before and after its
//! sample, only where every frame between is gap-free. The noise then falls sixteen-fold
//! while the difference's error stays second order in the baseline (the two ends are
//! symmetric about the sample). At 1° of noise and 100 Hz, ±10 frames give much the same
//! axes, ±5 leave a residual the fit refuses, ±25 bend the flexion axis more (0.8° against
//! 0.4°, the worst of the simulated takes). A long take's rates are thinned to
//! [`MAX_RATE_PAIRS`], as the gyros' are. The frames here carry no times, so the baseline
//! is in frames, as the one-axis accumulator's lags are, and the rates are scaled by a
//! nominal
//! [`NOMINAL_FRAME_PERIOD_SECS`]: the fit does not depend on the rates' scale, but for the
//! 0.05 rad/s below which it skips a sample, which a period off by two moves to 0.025 or
//! 0.1 rad/s, both far below an elbow's motion.
//!
//! The body model's elbow is a hinge and has no pronation, so the forearm sensor's axis
//! (`axis_in_b`, which turns its mount) must be the flexion axis as the forearm sensor sees
//! it at the pronation the model calls zero: the static pose's, which its mounts hold. The
//! flexion axis seen from B lies on the cone about the pronation axis at the angle between
//! the two; the take alone places it on that cone only at the take's mean pronation (the
//! azimuth of `Σ a_from_bᵀ · j_a`), which is what [`elbow_axes`] gives, as the one-axis form
//! takes its axis at the take's mean relative rotation. A subject who bends the elbow
//! mid-prone puts that mean tens of degrees from the pose's, and through the mounts half of
//! that would tilt the model's axis. So the functional step, which knows the mounts, turns
//! that axis about the pronation axis to where it lies nearest the upper-arm sensor's
//! flexion axis through the two static mounts: the pronation the mounts were calibrated at.
//! A turn about the pronation axis is the one thing the take cannot tell the mounts; the two
//! sensors' disagreement then measures the rest of the static pose's error, as for a hinge.
//! The one-axis form's axis in B is not kept: it is its tilted axis in A carried across.
//! Where the one-axis form says the joint moved too little, so it is for the fit, and the
//! arm keeps the model's axis.

use super::CalibrationOutcome;
use super::raw_rates::{MAX_RATE_PAIRS, SegmentRates, paired_rates};
use ubk_core::calib::hinge::{
    HingeAxes, HingeError, RelativeAxisAccumulator, axes_from_rates, pair_signs,
};
use ubk_core::calib::two_dof::{TwoDofAxes, relative_rate_in_a, two_dof_axes};
use ubk_core::calib::{self, ElbowAxisCalibration, Heading};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use ubk_core::types::{Quat, Vec3};

/// The largest heading correction the elbows may make, rad (45°). More means the arms were
/// not held as the pose asks (both turned the same way), not that the trunk sensors are
/// worn that far off; the static heading is kept and the report says so.
pub const MAX_ELBOW_HEADING_CORRECTION_RAD: f64 = core::f64::consts::FRAC_PI_4;

/// An axis whose horizontal part, in the subject frame of the pose, is shorter than this
/// (unit axis) tells no heading: within 30° of the vertical.
const MIN_HORIZONTAL_AXIS: f64 = 0.5;

/// Where an arm's hinge axes came from (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisSource {
    /// The fused orientations; no raw gyros were given (a `.sto`, the live step).
    Orientations,
    /// The fused orientations: the recording holds no raw gyro stream for one of this
    /// arm's two boards (`ubk record --raw` keeps one).
    OrientationsWithoutRawGyros,
    /// The fused orientations, because the estimate from the gyros failed (this is why).
    OrientationsAfterGyros(HingeError),
    /// The fused orientations' two-axis fit: the forearm turned about its long axis too, and
    /// the gyro form, a one-axis fit, refused the take or fitted it poorly (its turn tilts
    /// that form's axis).
    OrientationsForearmTurned,
    /// The two boards' raw gyros, signs paired by the inclinations.
    Gyros {
        /// The angle between this axis and the orientation form's, in the upper-arm
        /// sensor's frame, rad (`None`: the orientation form gave none).
        orientation_form_rad: Option<f64>,
    },
}

/// One arm's functional elbow step ([`functional_elbows`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElbowReport {
    /// The hinge axes in the two sensors' frames, with the quality figures.
    pub axes: HingeAxes,
    /// The axis in the upper-arm frame and the turned mounts.
    pub calibration: ElbowAxisCalibration,
    /// The forearm's turn about its long axis, when the two-axis fit saw one and `axes`
    /// came from it (module docs); `None` for a hinge-only take, and for axes from the
    /// gyros.
    pub pronation: Option<Pronation>,
}

/// Why the functional step kept the static calibration's heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HeadingKept {
    /// The heading was stated (`--facing`, or a `.sto`'s convention).
    Stated,
    /// A two-pose calibration: its heading offsets are measured per sensor already.
    TwoPose,
    /// This arm gave no axis (too little elbow motion, or not a hinge).
    NoAxis(Side),
    /// This arm's axis is near vertical in the static pose (a T-pose): it tells no heading.
    AxisNotHorizontal(Side),
    /// The elbows asked for a correction larger than
    /// [`MAX_ELBOW_HEADING_CORRECTION_RAD`] (rad).
    TooFar(f64),
    /// The static window's mean orientations gave no mounts.
    NoMounts,
}

/// The subject's heading after the functional step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ElbowHeading {
    /// Re-estimated from both elbow axes (module docs).
    FromElbows {
        /// The new heading, rad from east toward north.
        heading_rad: f64,
        /// The new heading minus the static calibration's, rad.
        correction_rad: f64,
        /// Each arm's yaw from the model's axis to the measured one, rad.
        arm_yaw_rad: Sides<f64>,
    },
    /// The static calibration's heading is kept.
    Kept(HeadingKept),
}

/// The functional step's result: the model to solve with, each arm's report, the heading.
#[derive(Debug, Clone, PartialEq)]
pub struct FunctionalOutcome {
    /// The model with the functional elbow axes and the arm mounts (and, when the heading
    /// came from the elbows, every mount calibrated again with it).
    pub model: BodyModel,
    /// Per arm, the axis found or why that arm kept the model's.
    pub elbows: Sides<Result<ElbowReport, HingeError>>,
    /// Where the heading stands.
    pub heading: ElbowHeading,
    /// Per arm, where its axes came from (or were sought, for an arm that kept the model's).
    pub sources: Sides<AxisSource>,
}

/// What the two-axis fit of one arm saw of the forearm's turn about its long axis (module
/// docs), when it turned enough to tell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pronation {
    /// The pronation axis (the forearm's long axis), unit, in the forearm sensor's frame.
    /// Its sign is arbitrary.
    pub axis_in_forearm_sensor: Vec3,
    /// The angle between the flexion and the pronation axis, rad, from 0 to π/2 (the lines';
    /// an elbow's are about 80–90° apart). It does not change as the elbow bends.
    pub between_axes_rad: f64,
    /// The share of the relative rate that the turn explains beyond noise
    /// ([`TwoDofAxes::turned_share`]).
    pub turned_share: f64,
    /// The two-axis fit's quality figure ([`TwoDofAxes::residual_ratio`]: 0 is an ideal
    /// two-axis joint).
    pub residual_ratio: f64,
    /// The samples the two-axis fit rests on.
    pub samples: usize,
    /// The angle between the one-axis estimate's axis and the flexion axis, both in the
    /// upper-arm sensor's frame, rad: how far the turn tilted it; or why the one-axis
    /// estimate gave no axis.
    pub one_axis_tilt_rad: Result<f64, HingeError>,
}

/// Half the baseline of the relative rates for the two-axis fit, frames: each rate is the
/// central difference of the relative rotations this many frames before and after its
/// sample (module docs: 0.16 s at 100 Hz, 0.08 s at 200 Hz).
const RATE_HALF_BASELINE_FRAMES: usize = 16;

/// The frame period the relative rates are scaled by, s. The frames here carry no times
/// (module docs); the two-axis fit does not depend on the rates' scale but for its
/// stillness cut.
const NOMINAL_FRAME_PERIOD_SECS: f64 = 0.01;

/// One arm's relative rotations `a_from_b` over the frames where neither sensor has a gap,
/// each with its frame's number (so that a rate's difference never spans a gap).
#[derive(Debug, Clone, Default)]
struct RelativeTrack {
    frame: Vec<usize>,
    a_from_b: Vec<Quat>,
}

impl RelativeTrack {
    /// Adds frame `frame`'s two orientations; a non-finite relative rotation is skipped
    /// (as the one-axis accumulator skips it), which ends the gap-free run there.
    fn push(&mut self, frame: usize, world_from_a: &Quat, world_from_b: &Quat) {
        let a_from_b = world_from_a.inverse() * world_from_b;
        if a_from_b.coords.iter().all(|c| c.is_finite()) {
            self.frame.push(frame);
            self.a_from_b.push(a_from_b);
        }
    }

    /// The relative rotations with a rate, and the rates in A (rad/s): every sample whose
    /// frames `k` before and after are in the track with every frame between, at most
    /// [`MAX_RATE_PAIRS`] of them, evenly spaced over the take (the fit's cost is linear in
    /// them, as the rate form's, and a long take says no more about two fixed axes).
    fn rates(&self, k: usize) -> (Vec<Quat>, Vec<Vec3>) {
        let with_rate = self.a_from_b.len().saturating_sub(2 * k);
        let step = with_rate.div_ceil(MAX_RATE_PAIRS).max(1);
        let dt_secs = 2.0 * k as f64 * NOMINAL_FRAME_PERIOD_SECS;
        let mut at = Vec::new();
        let mut omega = Vec::new();
        for i in (k..self.a_from_b.len().saturating_sub(k)).step_by(step) {
            // Frame numbers rise strictly: 2k frames apart means none is missing between.
            if self.frame[i + k] - self.frame[i - k] != 2 * k {
                continue;
            }
            at.push(self.a_from_b[i]);
            omega.push(relative_rate_in_a(
                &self.a_from_b[i - k],
                &self.a_from_b[i + k],
                dt_secs,
            ));
        }
        (at, omega)
    }

    /// The flexion axis seen from B at the take's mean pronation (module docs): on the cone
    /// of the directions `between_rad` from the pronation axis `pronation_in_b`, at the
    /// azimuth about it of the mean view `Σ a_from_bᵀ · flexion_in_a`. The mean itself lies
    /// inside the cone (the views spread round it); its part along the axis says on which
    /// side of the cone's apex. `None` when the views spread all round (the mean's part off
    /// the axis shorter than a tenth).
    fn axis_in_b(
        &self,
        flexion_in_a: &Vec3,
        pronation_in_b: &Vec3,
        between_rad: f64,
    ) -> Option<Vec3> {
        let n = self.a_from_b.len().max(1) as f64;
        let mean = self
            .a_from_b
            .iter()
            .map(|r| r.inverse() * flexion_in_a)
            .sum::<Vec3>()
            / n;
        let along = mean.dot(pronation_in_b);
        let off = mean - pronation_in_b * along;
        if off.norm().is_nan() || off.norm() < 0.1 {
            return None;
        }
        let along_sign = if along < 0.0 { -1.0 } else { 1.0 };
        Some(
            pronation_in_b * (along_sign * between_rad.cos()) + off.normalize() * between_rad.sin(),
        )
    }
}

/// One arm's orientation form (module docs): the one-axis estimate `one_axis` as it is,
/// unless the two-axis fit on `track` says the forearm turned; then the flexion axis from
/// that fit, and what it saw of the turn.
fn orientation_axes(
    one_axis: Result<HingeAxes, HingeError>,
    track: &RelativeTrack,
) -> (Result<HingeAxes, HingeError>, Option<Pronation>) {
    // Too little motion for the one-axis form is too little for two axes as well: the
    // flexion axis would rest on a few degrees of bending (and the message says bend more).
    if matches!(one_axis, Err(HingeError::TooLittleMotion { .. })) {
        return (one_axis, None);
    }
    let (at, omega) = track.rates(RATE_HALF_BASELINE_FRAMES);
    let Ok(mut two) = two_dof_axes(&at, &omega) else {
        return (one_axis, None);
    };
    if !two.pronation_observed() {
        return (one_axis, None);
    }
    // The fit's signs are arbitrary: the one-axis estimate's, for reports that compare.
    if let Ok(h) = &one_axis
        && two.flexion_in_a.dot(&h.axis_in_a) < 0.0
    {
        two.flexion_in_a = -two.flexion_in_a;
    }
    let between_axes_rad = between_axes(&two, &at);
    let Some(axis_in_b) = track.axis_in_b(&two.flexion_in_a, &two.pronation_in_b, between_axes_rad)
    else {
        return (one_axis, None);
    };
    let pronation = Pronation {
        axis_in_forearm_sensor: two.pronation_in_b,
        between_axes_rad,
        turned_share: two.turned_share(),
        residual_ratio: two.residual_ratio,
        samples: two.samples,
        one_axis_tilt_rad: one_axis.map(|h| line_angle(&h.axis_in_a, &two.flexion_in_a)),
    };
    (Ok(two.flexion_hinge(axis_in_b)), Some(pronation))
}

/// The angle between the two-axis fit's lines, rad: from the mean over the samples of
/// `j_a · (a_from_b · j_b)`, which the flexion does not change (it turns about `j_a`).
fn between_axes(two: &TwoDofAxes, a_from_b: &[Quat]) -> f64 {
    let n = a_from_b.len().max(1) as f64;
    let cos = a_from_b
        .iter()
        .map(|r| two.flexion_in_a.dot(&(r * two.pronation_in_b)))
        .sum::<f64>()
        / n;
    let cos = cos.abs().min(1.0);
    f64::atan2((1.0 - cos * cos).max(0.0).sqrt(), cos)
}

/// Each arm's hinge axes, or why none.
type ArmAxes = Sides<Result<HingeAxes, HingeError>>;

/// Each arm's gap-free orientation pairs (upper arm's, forearm's).
type Inclinations = Sides<(Vec<Quat>, Vec<Quat>)>;

/// Each arm's axes from the orientations (one-axis accumulator, two-axis fit where the
/// forearm turned), what the fit saw of the turn, and, with `keep_inclinations`, each
/// arm's gap-free orientation pairs for the gyro axes' signs.
fn from_orientations<'a>(
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
    keep_inclinations: bool,
) -> (ArmAxes, Sides<Option<Pronation>>, Inclinations) {
    let mut acc = Sides::from_fn(|_| RelativeAxisAccumulator::new());
    let mut tracks = Sides::from_fn(|_| RelativeTrack::default());
    let mut inclinations: Inclinations = Sides::from_fn(|_| (Vec::new(), Vec::new()));
    for (k, (f, gaps)) in frames.into_iter().enumerate() {
        for side in Side::ALL {
            let (ua, fa) = (side.upper_arm(), side.forearm());
            if !(gaps[ua] || gaps[fa]) {
                acc[side].push(&f[ua], &f[fa]);
                tracks[side].push(k, &f[ua], &f[fa]);
                if keep_inclinations {
                    inclinations[side].0.push(f[ua]);
                    inclinations[side].1.push(f[fa]);
                }
            }
        }
    }
    let mut axes = Sides::from_fn(|side| acc[side].estimate());
    let mut pronation = Sides::from_fn(|_| None);
    for side in Side::ALL {
        (axes[side], pronation[side]) = orientation_axes(axes[side], &tracks[side]);
    }
    (axes, pronation, inclinations)
}

/// Each elbow's hinge axes in its two sensors' frames from a take's orientations, skipping
/// an arm's frames where either of its sensors has a gap (a held or extrapolated reading
/// against a moving one reads as elbow motion that never happened). Where the forearm also
/// turned about its long axis, the flexion axis is the two-axis fit's (module docs). The
/// axes do not depend on the mounts.
pub fn elbow_axes<'a>(
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
) -> Sides<Result<HingeAxes, HingeError>> {
    from_orientations(frames, false).0
}

/// [`elbow_axes`], preferring each arm's raw gyros where `rates` has them for both of its
/// boards (module docs): the axes per arm and where they came from. The orientations (with
/// their gap flags) still pair the gyro axes' signs, and are the fallback.
pub fn elbow_axes_with_rates<'a>(
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
    rates: Option<&SegmentRates>,
) -> (Sides<Result<HingeAxes, HingeError>>, Sides<AxisSource>) {
    let (axes, sources, _) = estimate(frames, rates);
    (axes, sources)
}

/// [`elbow_axes_with_rates`] with what the two-axis fit saw of each forearm's turn where
/// the axes came from it.
fn estimate<'a>(
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
    rates: Option<&SegmentRates>,
) -> (ArmAxes, Sides<AxisSource>, Sides<Option<Pronation>>) {
    let (mut axes, mut pronation, inclinations) = from_orientations(frames, rates.is_some());
    let mut sources = Sides::from_fn(|_| AxisSource::Orientations);
    let Some(rates) = rates else {
        return (axes, sources, pronation);
    };
    for side in Side::ALL {
        let (ua, fa) = (&rates[side.upper_arm()], &rates[side.forearm()]);
        if ua.is_empty() || fa.is_empty() {
            sources[side] = AxisSource::OrientationsWithoutRawGyros;
            continue;
        }
        let (wa, wb) = paired_rates(ua, fa);
        // A forearm that turned breaks the gyro form's one-axis model (its off-axis ratio
        // rises, or it refuses the take), while a heading drifting between the two boards,
        // which the gyro form is for, leaves it a clean hinge but can pass for a turn in
        // the orientations' two-axis fit: the fit's turn counts only where the gyros agree.
        let turned = pronation[side].is_some();
        match axes_from_rates(&wa, &wb) {
            Ok(gyro) if turned && gyro.off_axis_ratio > GYRO_FORM_TURNED_RATIO => {
                sources[side] = AxisSource::OrientationsForearmTurned;
            }
            Err(_) if turned => sources[side] = AxisSource::OrientationsForearmTurned,
            Ok(mut gyro) => {
                let (qa, qb) = &inclinations[side];
                pair_signs(&mut gyro, qa, qb);
                let orientation_form_rad = axes[side]
                    .as_ref()
                    .ok()
                    .map(|o| line_angle(&gyro.axis_in_a, &o.axis_in_a));
                sources[side] = AxisSource::Gyros {
                    orientation_form_rad,
                };
                axes[side] = Ok(gyro);
                // The gyro form is a one-axis fit: no two-axis figures go with its axes.
                pronation[side] = None;
            }
            Err(e) => sources[side] = AxisSource::OrientationsAfterGyros(e),
        }
    }
    (axes, sources, pronation)
}

/// A gyro-form fit with an off-axis ratio above this, where the orientations' two-axis fit
/// saw the forearm turn, gives way to the two-axis fit. Measured: 0.09 on the simulator's
/// recordings of a pure hinge (gyro noise and 2 % scale errors), 5e-6 for noise-free rates
/// under a drifting heading; a forearm turning ±30–60° is refused (above
/// [`ubk_core::calib::hinge::MAX_OFF_AXIS_RATIO`]).
const GYRO_FORM_TURNED_RATIO: f64 = 0.25;

/// The angle between the lines of two unit vectors (their signs ignored), rad.
fn line_angle(a: &Vec3, b: &Vec3) -> f64 {
    f64::atan2(a.cross(b).norm(), a.dot(b).abs())
}

/// The elbow axes `axes` applied to `model`'s mounts ([`calib::functional_elbow`]): the new
/// axis in each upper-arm frame and the turned arm mounts; an arm without axes keeps
/// `model`'s.
pub fn apply_elbow_axes(
    model: &BodyModel,
    axes: &Sides<Result<HingeAxes, HingeError>>,
) -> (BodyModel, Sides<Result<ElbowReport, HingeError>>) {
    apply_with_pronation(model, axes, &Sides::from_fn(|_| None))
}

/// [`apply_elbow_axes`], each report with what the two-axis fit saw of the forearm's turn.
fn apply_with_pronation(
    model: &BodyModel,
    axes: &Sides<Result<HingeAxes, HingeError>>,
    pronation: &Sides<Option<Pronation>>,
) -> (BodyModel, Sides<Result<ElbowReport, HingeError>>) {
    let mut out = *model;
    let reports = Sides::from_fn(|side| {
        let mut axes = axes[side]?;
        if let Some(p) = &pronation[side] {
            axes.axis_in_b = at_pose_pronation(
                &axes,
                &p.axis_in_forearm_sensor,
                &model.segment_from_sensor[side.upper_arm()],
                &model.segment_from_sensor[side.forearm()],
            );
        }
        let c = calib::functional_elbow(model, side, &model.segment_from_sensor, &axes);
        out.arms[side].elbow_axis_in_upper_arm = c.axis_in_upper_arm;
        out.segment_from_sensor[side.upper_arm()] = c.upper_arm_from_sensor;
        out.segment_from_sensor[side.forearm()] = c.forearm_from_sensor;
        Ok(ElbowReport {
            axes,
            calibration: c,
            pronation: pronation[side],
        })
    });
    (out, reports)
}

/// The flexion axis seen from the forearm sensor at the static pose's pronation (module
/// docs): `axes.axis_in_b` (seen at the take's mean pronation) turned about the pronation
/// axis `pronation_in_b` to where it lies nearest the upper-arm sensor's flexion axis, both
/// through their static-pose mounts. Turning `w` by `γ` about unit `j` gives
/// `(w·j) j + cos γ · w⊥ + sin γ · j × w⊥`, whose dot product with the upper-arm sensor's
/// axis `u` (in B) is largest at `γ = atan2((j × w⊥) · u, w⊥ · u)`.
fn at_pose_pronation(
    axes: &HingeAxes,
    pronation_in_b: &Vec3,
    upper_arm_from_sensor: &Quat,
    forearm_from_sensor: &Quat,
) -> Vec3 {
    let u = forearm_from_sensor.inverse() * (upper_arm_from_sensor * axes.axis_in_a);
    let w = axes.axis_in_b;
    let along = pronation_in_b * pronation_in_b.dot(&w);
    let perp = w - along;
    let across = pronation_in_b.cross(&perp);
    let gamma = f64::atan2(across.dot(&u), perp.dot(&u));
    along + perp * gamma.cos() + across * gamma.sin()
}

/// The functional step for both elbows: estimates each elbow's hinge axis from the take's
/// sensor orientations (`world_from_sensor` per frame, one common world frame) and, from the
/// static-pose mounts of `model`, the elbow axis in the upper-arm frame and the arm mounts
/// ([`calib::functional_elbow`]). An arm whose motion was too small or not a hinge keeps
/// `model`'s axis and mounts; its entry says why. The heading stays as it is: see
/// [`functional_calibration`] for the step with the heading.
pub fn functional_elbows<'a>(
    model: &BodyModel,
    frames: impl IntoIterator<Item = &'a SegmentMap<Quat>>,
) -> (BodyModel, Sides<Result<ElbowReport, HingeError>>) {
    functional_elbows_with_gaps(model, without_gaps(frames))
}

/// Frames that have no gaps (a `.sto`, the live wizard's own step), as the `_with_gaps`
/// functions and [`functional_calibration`] take them.
pub fn without_gaps<'a>(
    frames: impl IntoIterator<Item = &'a SegmentMap<Quat>>,
) -> impl Iterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)> {
    static NO_GAPS: SegmentMap<bool> = SegmentMap([false; Segment::COUNT]);
    frames.into_iter().map(|f| (f, &NO_GAPS))
}

/// [`functional_elbows`] over frames with gap flags (a recording's, as the pipeline solved
/// them): an arm skips every frame where either of its two sensors has a gap.
pub fn functional_elbows_with_gaps<'a>(
    model: &BodyModel,
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
) -> (BodyModel, Sides<Result<ElbowReport, HingeError>>) {
    let (model, reports, _) = functional_elbows_with_rates(model, frames, None);
    (model, reports)
}

/// [`functional_elbows_with_gaps`] preferring the raw gyros of `rates`
/// ([`elbow_axes_with_rates`]); also says per arm where the axes came from.
pub fn functional_elbows_with_rates<'a>(
    model: &BodyModel,
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
    rates: Option<&SegmentRates>,
) -> (
    BodyModel,
    Sides<Result<ElbowReport, HingeError>>,
    Sides<AxisSource>,
) {
    let (axes, sources, pronation) = estimate(frames, rates);
    let (model, reports) = apply_with_pronation(model, &axes, &pronation);
    (model, reports, sources)
}

/// The functional step with the heading (module docs): `model` carries the mounts that the
/// static calibration `static_outcome` gave (or that were solved with despite it), `frames`
/// the take's orientations with their gap flags.
pub fn functional_calibration<'a>(
    model: &BodyModel,
    static_outcome: &CalibrationOutcome,
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
) -> FunctionalOutcome {
    functional_calibration_with_rates(model, static_outcome, frames, None)
}

/// [`functional_calibration`] preferring the raw gyros of `rates` for the axes
/// ([`elbow_axes_with_rates`]).
pub fn functional_calibration_with_rates<'a>(
    model: &BodyModel,
    static_outcome: &CalibrationOutcome,
    frames: impl IntoIterator<Item = (&'a SegmentMap<Quat>, &'a SegmentMap<bool>)>,
    rates: Option<&SegmentRates>,
) -> FunctionalOutcome {
    let (axes, sources, pronation) = estimate(frames, rates);
    let (first, elbows) = apply_with_pronation(model, &axes, &pronation);
    let kept = |why| FunctionalOutcome {
        model: first,
        elbows,
        heading: ElbowHeading::Kept(why),
        sources,
    };
    if !static_outcome.heading_from_trunk_sensors {
        return kept(HeadingKept::Stated);
    }
    if static_outcome.two_pose {
        return kept(HeadingKept::TwoPose);
    }
    let subject_from_segment = static_outcome.pose.subject_from_segment(model);
    let mut arm_yaw_rad = Sides::from_fn(|_| 0.0);
    for side in Side::ALL {
        let Ok(report) = &elbows[side] else {
            return kept(HeadingKept::NoAxis(side));
        };
        let to_subject = subject_from_segment[side.upper_arm()];
        let was = to_subject * model.arms[side].elbow_axis_in_upper_arm;
        let now = to_subject * report.calibration.axis_in_upper_arm;
        match yaw_between(&was, &now) {
            Some(yaw) => arm_yaw_rad[side] = yaw,
            None => return kept(HeadingKept::AxisNotHorizontal(side)),
        }
    }
    let correction_rad = f64::atan2(
        Side::ALL.iter().map(|s| arm_yaw_rad[*s].sin()).sum(),
        Side::ALL.iter().map(|s| arm_yaw_rad[*s].cos()).sum(),
    );
    if correction_rad.abs() > MAX_ELBOW_HEADING_CORRECTION_RAD {
        return kept(HeadingKept::TooFar(correction_rad));
    }
    let heading_rad = static_outcome.heading_rad + correction_rad;
    let Ok(mounts) = calib::calibrate_static(
        model,
        static_outcome.pose,
        &static_outcome.mean_world_from_sensor,
        Heading::Known {
            subject_heading_rad: heading_rad,
        },
    ) else {
        return kept(HeadingKept::NoMounts);
    };
    let (model, elbows) = apply_with_pronation(
        &model.with_mounts(mounts.segment_from_sensor),
        &axes,
        &pronation,
    );
    FunctionalOutcome {
        model,
        elbows,
        heading: ElbowHeading::FromElbows {
            heading_rad,
            correction_rad,
            arm_yaw_rad,
        },
        sources,
    }
}

/// The turn about the vertical (z) from `from`'s horizontal part to `to`'s, rad; `None`
/// when either is too near the vertical to have a direction.
fn yaw_between(from: &Vec3, to: &Vec3) -> Option<f64> {
    let (a, b) = (from.xy(), to.xy());
    if a.norm() < MIN_HORIZONTAL_AXIS * from.norm() || b.norm() < MIN_HORIZONTAL_AXIS * to.norm() {
        return None;
    }
    Some(f64::atan2(a.perp(&b), a.dot(&b)))
}

/// An arm's name for people.
fn arm(side: Side) -> &'static str {
    match side {
        Side::Right => "right",
        Side::Left => "left",
    }
}

/// One line on where the heading stands after the functional step, as `ubk solve` and the
/// live calibration report it.
pub fn describe_heading(heading: &ElbowHeading) -> String {
    match heading {
        ElbowHeading::FromElbows {
            heading_rad,
            correction_rad,
            arm_yaw_rad,
        } => format!(
            "heading {:.1}°, from both elbow axes: {:+.1}° from the trunk sensors' (right arm \
             {:+.1}°, left arm {:+.1}°); every mount calibrated again with it",
            heading_rad.to_degrees(),
            correction_rad.to_degrees(),
            arm_yaw_rad.right.to_degrees(),
            arm_yaw_rad.left.to_degrees()
        ),
        ElbowHeading::Kept(why) => {
            let why = match why {
                HeadingKept::Stated => "it was stated".to_string(),
                HeadingKept::TwoPose => {
                    "a two-pose calibration measures each sensor's heading".to_string()
                }
                HeadingKept::NoAxis(side) => format!("the {} elbow gave no axis", arm(*side)),
                HeadingKept::AxisNotHorizontal(side) => format!(
                    "the {} elbow's axis is near vertical in the calibration pose",
                    arm(*side)
                ),
                HeadingKept::TooFar(c) => format!(
                    "the elbows asked for {:+.1}°, more than {:.0}° (were both arms turned the \
                     same way in the pose?)",
                    c.to_degrees(),
                    MAX_ELBOW_HEADING_CORRECTION_RAD.to_degrees()
                ),
                HeadingKept::NoMounts => "the static window gave no mounts".to_string(),
            };
            format!("heading kept from the static calibration: {why}")
        }
    }
}

/// One line on one arm's functional step from the orientations, as the live calibration
/// reports it ([`describe_elbow_from`] with [`AxisSource::Orientations`]).
pub fn describe_elbow(side: Side, report: &Result<ElbowReport, HingeError>) -> String {
    describe_elbow_from(side, report, &AxisSource::Orientations)
}

/// A unit axis for people.
fn axis_text(a: &Vec3) -> String {
    format!("({:.3}, {:.3}, {:.3})", a.x, a.y, a.z)
}

/// The report's part on a forearm that turned ([`describe_elbow_from`]).
fn pronation_text(p: &Pronation) -> String {
    let one_axis = match &p.one_axis_tilt_rad {
        Ok(tilt) => format!("was {:.1}° off it", tilt.to_degrees()),
        // Its advice (keep the other axes still) is not needed: the fit handles the turn.
        Err(HingeError::NotAHinge { off_axis_ratio }) => {
            format!("refused the take as not a hinge, off-axis ratio {off_axis_ratio:.2}")
        }
        Err(e) => format!("gave none: {e}"),
    };
    format!(
        "; the forearm turned about its long axis too (turned share {:.2}), so the flexion axis \
         is the two-axis fit's (the one-axis estimate {one_axis}): pronation axis in the \
         forearm sensor {}, {:.1}° from the flexion axis",
        p.turned_share,
        axis_text(&p.axis_in_forearm_sensor),
        p.between_axes_rad.to_degrees()
    )
}

/// One line on one arm's functional step with where its axes came from, as `ubk solve`
/// reports it: the axis in the upper-arm frame and in both sensors' frames, the change from
/// the model's, the two sensors' agreement, the quality figure, and the source; and, when the
/// forearm turned about its long axis too ([`ElbowReport::pronation`]), the pronation axis in
/// the forearm sensor's frame, its angle from the flexion axis and the turned share.
pub fn describe_elbow_from(
    side: Side,
    report: &Result<ElbowReport, HingeError>,
    source: &AxisSource,
) -> String {
    let arm = arm(side);
    match report {
        Ok(r) => {
            let (from, counted) = match source {
                AxisSource::Gyros { .. } => ("from the gyros", "samples"),
                _ => ("from the orientations", "pairs"),
            };
            let why = match source {
                AxisSource::Orientations => String::new(),
                AxisSource::OrientationsWithoutRawGyros => {
                    " (no raw gyro stream for this arm's boards: `ubk record --raw` keeps one)"
                        .to_string()
                }
                AxisSource::OrientationsAfterGyros(e) => format!(" (the gyros gave no axis: {e})"),
                AxisSource::OrientationsForearmTurned => " (not from the gyros: their one-axis \
                     fit cannot tell the forearm's turn from the elbow's)"
                    .to_string(),
                AxisSource::Gyros {
                    orientation_form_rad: Some(a),
                } => format!(
                    " (the orientations' estimate is {:.1}° from it)",
                    a.to_degrees()
                ),
                AxisSource::Gyros {
                    orientation_form_rad: None,
                } => " (the orientations gave no estimate)".to_string(),
            };
            let (quality, turned) = match &r.pronation {
                None => (
                    format!(
                        "off-axis ratio {:.2} over {} {counted} (0 is an ideal hinge)",
                        r.axes.off_axis_ratio, r.axes.samples
                    ),
                    String::new(),
                ),
                Some(p) => (
                    format!(
                        "two-axis residual ratio {:.2} over {} samples (0 is an ideal elbow \
                         and forearm)",
                        p.residual_ratio, p.samples
                    ),
                    pronation_text(p),
                ),
            };
            let at_mean = if r.pronation.is_some() {
                " (at the static pose's pronation)"
            } else {
                ""
            };
            format!(
                "{arm} elbow axis in the upper arm {}, {:.1}° from the model's; the two sensors \
                 agree within {:.1}°; {quality}; {from}: in the upper-arm sensor {}, in the \
                 forearm sensor {}{at_mean}{why}{turned}",
                axis_text(&r.calibration.axis_in_upper_arm),
                r.calibration.change_rad.to_degrees(),
                r.calibration.disagreement_rad.to_degrees(),
                axis_text(&r.axes.axis_in_a),
                axis_text(&r.axes.axis_in_b),
            )
        }
        Err(e) => {
            let gyros = match source {
                AxisSource::OrientationsAfterGyros(g) => format!(" (from the gyros: {g})"),
                AxisSource::OrientationsWithoutRawGyros => {
                    " (no raw gyro stream for this arm's boards)".to_string()
                }
                _ => String::new(),
            };
            format!("{arm} elbow keeps the model's axis and the static mounts: {e}{gyros}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::raw_rates::RateSample;
    use super::super::{CalibrationCollector, Facing};
    use super::*;
    use ubk_core::calib::StaticPose;
    use ubk_core::kinematics::{JointVariables, forward};
    use ubk_core::so3;

    const HEADING_RAD: f64 = 0.7;

    /// A subject with carrying angles (mirror images), arbitrary true mounts, and a host model
    /// that knows the geometry but believes the pelvis and torso sensors are worn `trunk_yaw`
    /// (rad, each its own) from where they are.
    fn subject(trunk_yaw: [f64; 2]) -> (BodyModel, BodyModel) {
        let mut truth = BodyModel::from_height(1.7).unwrap();
        truth.arms.right.elbow_axis_in_upper_arm =
            so3::exp_quat(&Vec3::new(0.2, 0.0, 0.0)) * -Vec3::y();
        truth.arms.left.elbow_axis_in_upper_arm =
            so3::exp_quat(&Vec3::new(-0.2, 0.0, 0.0)) * -Vec3::y();
        let mounts = SegmentMap::from_fn(|s| {
            so3::exp_quat(&Vec3::new(
                0.4,
                1.0 - 0.3 * s.index() as f64,
                2.0 - 0.5 * s.index() as f64,
            ))
        });
        let truth = truth.with_mounts(mounts);
        let mut believed = mounts;
        for (s, yaw) in [Segment::Pelvis, Segment::Torso].into_iter().zip(trunk_yaw) {
            believed[s] = so3::exp_quat(&Vec3::new(0.0, 0.0, yaw)) * mounts[s];
        }
        (
            truth,
            BodyModel::from_height(1.7).unwrap().with_mounts(believed),
        )
    }

    /// One second of the neutral pose (humeri turned `±axial` rad, a mirror image), then 15 s
    /// of both elbows bending while the upper arms swing.
    fn take(truth: &BodyModel, axial: f64) -> (Vec<SegmentMap<Quat>>, Vec<SegmentMap<Quat>>) {
        let facing = so3::exp_quat(&Vec3::new(0.0, 0.0, HEADING_RAD));
        let mut neutral = JointVariables::ZERO;
        neutral.shoulder.right = Vec3::new(0.0, 0.0, axial);
        neutral.shoulder.left = Vec3::new(0.0, 0.0, -axial);
        let still = vec![forward(truth, &facing, &neutral).world_from_sensor(truth); 100];
        let moving = (0..1500)
            .map(|k| {
                let t = k as f64 * 0.01;
                let mut q = JointVariables::ZERO;
                q.shoulder.right = Vec3::new(-0.3 * (0.6 * t).sin(), -0.4 * (0.4 * t).sin(), 0.2);
                q.shoulder.left = Vec3::new(0.3 * (0.5 * t).sin(), -0.3 * (0.7 * t).sin(), -0.1);
                q.elbow_rad.right = 1.0 - (1.5 * t).cos();
                q.elbow_rad.left = 1.0 - (1.1 * t + 0.5).cos();
                forward(truth, &facing, &q).world_from_sensor(truth)
            })
            .collect();
        (still, moving)
    }

    fn static_outcome(
        host: &BodyModel,
        still: &[SegmentMap<Quat>],
        facing: Facing,
    ) -> CalibrationOutcome {
        let mut c = CalibrationCollector::new(0.9, StaticPose::NPose);
        for (k, f) in still.iter().enumerate() {
            c.push(k as f64 * 0.01, f);
        }
        c.finish_facing(host, facing)
    }

    fn largest_mount_error(a: &BodyModel, b: &BodyModel) -> f64 {
        Segment::ALL
            .iter()
            .map(|s| a.segment_from_sensor[*s].angle_to(&b.segment_from_sensor[*s]))
            .fold(0.0, f64::max)
    }

    #[test]
    fn the_elbows_recover_the_heading_and_every_mount_that_worn_trunk_sensors_got_wrong() {
        let (truth, host) = subject([0.08, -0.02]);
        let (still, moving) = take(&truth, 0.0);
        let outcome = static_outcome(&host, &still, Facing::TrunkSensors);
        let static_model = outcome.model.unwrap();
        // The trunk sensors' heading is off by the mean of their yaws, and so is every mount.
        assert!((outcome.heading_rad - HEADING_RAD + 0.03).abs() < 1e-9);
        assert!(largest_mount_error(&static_model, &truth) > 0.02);
        let f = functional_calibration(&static_model, &outcome, without_gaps(&moving));
        let ElbowHeading::FromElbows {
            heading_rad,
            correction_rad,
            ..
        } = f.heading
        else {
            panic!("{:?}", f.heading);
        };
        assert!((heading_rad - HEADING_RAD).abs() < 1e-9, "{heading_rad}");
        assert!((correction_rad - 0.03).abs() < 1e-9);
        assert!(largest_mount_error(&f.model, &truth) < 1e-9);
        for side in Side::ALL {
            let (got, want) = (
                f.model.arms[side].elbow_axis_in_upper_arm,
                truth.arms[side].elbow_axis_in_upper_arm,
            );
            assert!((got - want).norm() < 1e-9, "{side:?}: {got} vs {want}");
        }
        // The elbows alone (today's step) keep the heading error in every mount.
        let (alone, _) = functional_elbows(&static_model, &moving);
        assert!(largest_mount_error(&alone, &truth) > 0.02);
    }

    #[test]
    fn humeri_turned_in_symmetrically_in_the_pose_do_not_move_the_heading() {
        let (truth, host) = subject([0.05, 0.05]);
        let (still, moving) = take(&truth, 0.15);
        let outcome = static_outcome(&host, &still, Facing::TrunkSensors);
        let f = functional_calibration(&outcome.model.unwrap(), &outcome, without_gaps(&moving));
        let ElbowHeading::FromElbows {
            heading_rad,
            arm_yaw_rad,
            ..
        } = f.heading
        else {
            panic!("{:?}", f.heading);
        };
        assert!((heading_rad - HEADING_RAD).abs() < 1e-9, "{heading_rad}");
        // Each arm alone would have been off by its humerus's turn.
        assert!((arm_yaw_rad.right - arm_yaw_rad.left).abs() > 0.25);
        // The trunk mounts are the true ones.
        for s in [Segment::Pelvis, Segment::Torso] {
            assert!(f.model.segment_from_sensor[s].angle_to(&truth.segment_from_sensor[s]) < 1e-9);
        }
    }

    #[test]
    fn a_stated_heading_or_one_still_arm_keeps_the_static_heading_and_says_why() {
        let (truth, host) = subject([0.08, 0.0]);
        let (still, moving) = take(&truth, 0.0);
        let stated = static_outcome(&host, &still, Facing::Known { heading_rad: 0.5 });
        let f = functional_calibration(&stated.model.unwrap(), &stated, without_gaps(&moving));
        assert_eq!(f.heading, ElbowHeading::Kept(HeadingKept::Stated));
        assert!(describe_heading(&f.heading).contains("stated"));

        let outcome = static_outcome(&host, &still, Facing::TrunkSensors);
        let static_model = outcome.model.unwrap();
        // The left forearm's sensor held still against its upper arm's: no left axis.
        let mut one_arm = moving.clone();
        for f in &mut one_arm {
            f[Segment::ForearmL] = f[Segment::UpperArmL]
                * still[0][Segment::UpperArmL].inverse()
                * still[0][Segment::ForearmL];
        }
        let f = functional_calibration(&static_model, &outcome, without_gaps(&one_arm));
        assert_eq!(
            f.heading,
            ElbowHeading::Kept(HeadingKept::NoAxis(Side::Left))
        );
        assert!(describe_heading(&f.heading).contains("left elbow gave no axis"));
        // The right arm's step still ran, on the static mounts.
        let (alone, _) = functional_elbows(&static_model, &one_arm);
        assert_eq!(f.model, alone);
    }

    /// Every sensor's body rate between consecutive frames (0.01 s apart), at the midpoint.
    fn rates_of(frames: &[SegmentMap<Quat>]) -> SegmentRates {
        SegmentMap::from_fn(|s| {
            frames
                .windows(2)
                .enumerate()
                .map(|(k, w)| RateSample {
                    t_secs: (k as f64 + 0.5) * 0.01,
                    omega_rad_s: so3::log_quat(&(w[0][s].inverse() * w[1][s])) / 0.01,
                })
                .collect()
        })
    }

    fn line_error(a: &Vec3, b: &Vec3) -> f64 {
        line_angle(a, b).to_degrees()
    }

    #[test]
    fn the_gyros_give_the_axes_that_a_drifting_heading_takes_from_the_orientations() {
        let (truth, _) = subject([0.0, 0.0]);
        let (_, moving) = take(&truth, 0.0);
        let rates = rates_of(&moving);
        // The right forearm's board drifts in heading, 3°/s, as a disturbed magnetometer
        // or 6D fusion would: its orientations turn about the vertical, its gyros do not.
        let mut drifting = moving.clone();
        for (k, f) in drifting.iter_mut().enumerate() {
            let delta = 3f64.to_radians() * k as f64 * 0.01;
            f[Segment::ForearmR] =
                so3::exp_quat(&Vec3::new(0.0, 0.0, delta)) * f[Segment::ForearmR];
        }
        let true_axes = |side: Side| {
            let axis = truth.arms[side].elbow_axis_in_upper_arm;
            (
                truth.segment_from_sensor[side.upper_arm()].inverse() * axis,
                truth.segment_from_sensor[side.forearm()].inverse() * axis,
            )
        };
        let orientations = elbow_axes(without_gaps(&drifting));
        let (axes, sources) = elbow_axes_with_rates(without_gaps(&drifting), Some(&rates));
        for side in Side::ALL {
            let (ja, jb) = true_axes(side);
            let Ok(g) = axes[side] else {
                panic!("{side:?}: {:?}", axes[side]);
            };
            // Both sensors' axes, and with their signs paired (a_from_b · j_b = j_a).
            assert!(line_error(&g.axis_in_a, &ja) < 0.1, "{side:?} {g:?}");
            assert!(line_error(&g.axis_in_b, &jb) < 0.1, "{side:?} {g:?}");
            assert!(g.axis_in_a.dot(&ja) * g.axis_in_b.dot(&jb) > 0.0);
            assert!(matches!(sources[side], AxisSource::Gyros { .. }));
        }
        // The orientation form is taken off the right axis; the left arm has no drift.
        let right_off = match orientations.right {
            Ok(o) => line_error(&o.axis_in_a, &true_axes(Side::Right).0),
            Err(_) => 90.0,
        };
        assert!(right_off > 3.0, "{right_off}°");
        let AxisSource::Gyros {
            orientation_form_rad: Some(left_off),
        } = sources.left
        else {
            panic!("{:?}", sources.left);
        };
        assert!(left_off.to_degrees() < 0.1, "{}", left_off.to_degrees());
        let report = describe_elbow_from(
            Side::Right,
            &apply_elbow_axes(&truth, &axes).1.right,
            &sources.right,
        );
        assert!(
            report.contains("; from the gyros: in the upper-arm sensor ("),
            "{report}"
        );
    }

    #[test]
    fn without_raw_gyros_or_with_too_little_gyro_motion_the_orientations_are_used_and_said() {
        let (truth, _) = subject([0.0, 0.0]);
        let (_, moving) = take(&truth, 0.0);
        let mut rates = rates_of(&moving);
        // No raw stream from the right forearm's board; the left arm's gyros read still.
        rates[Segment::ForearmR].clear();
        for s in [Segment::UpperArmL, Segment::ForearmL] {
            for r in &mut rates[s] {
                *r = RateSample {
                    omega_rad_s: Vec3::zeros(),
                    ..*r
                };
            }
        }
        let orientations = elbow_axes(without_gaps(&moving));
        let (axes, sources) = elbow_axes_with_rates(without_gaps(&moving), Some(&rates));
        assert_eq!(axes, orientations);
        assert_eq!(sources.right, AxisSource::OrientationsWithoutRawGyros);
        assert!(matches!(
            sources.left,
            AxisSource::OrientationsAfterGyros(HingeError::TooLittleMotion { .. })
        ));
        let reports = apply_elbow_axes(&truth, &axes).1;
        let right = describe_elbow_from(Side::Right, &reports.right, &sources.right);
        assert!(
            right.contains("; from the orientations: ") && right.contains("no raw gyro stream"),
            "{right}"
        );
        let left = describe_elbow_from(Side::Left, &reports.left, &sources.left);
        assert!(
            left.contains("(the gyros gave no axis: the joint moved too little"),
            "{left}"
        );
        // No rates at all (a `.sto`, the live step): the orientations, as before.
        let (_, none) = elbow_axes_with_rates(without_gaps(&moving), None);
        assert_eq!(none, Sides::from_fn(|_| AxisSource::Orientations));
        assert_eq!(
            describe_elbow(Side::Left, &reports.left),
            describe_elbow_from(Side::Left, &reports.left, &AxisSource::Orientations)
        );
    }

    /// The forearm's long axis in its segment frame: towards the wrist.
    fn long_axis(model: &BodyModel, side: Side) -> Vec3 {
        model.arms[side].wrist_in_forearm_m.normalize()
    }

    /// A subject with carrying angles and random mounts (`seed`).
    fn random_subject(seed: u64) -> BodyModel {
        let (truth, _) = subject([0.0, 0.0]);
        let mut rng = ubk_sim::rng::Lcg(seed);
        truth.with_mounts(SegmentMap::from_fn(|_| rng.rotation(2.0)))
    }

    /// 15 s at 100 Hz: the upper arms swing, the elbows bend 0–120° and each forearm turns
    /// about its long axis by `pronation_rad` (amplitude) at another frequency; every
    /// sensor's orientation carries `noise_rms_rad` of white noise per sample.
    fn pronating_take(
        truth: &BodyModel,
        pronation_rad: f64,
        noise_rms_rad: f64,
        seed: u64,
    ) -> Vec<SegmentMap<Quat>> {
        let facing = so3::exp_quat(&Vec3::new(0.0, 0.0, HEADING_RAD));
        let mut rng = ubk_sim::rng::Lcg(seed);
        (0..1500)
            .map(|k| {
                let t = k as f64 * 0.01;
                let mut q = JointVariables::ZERO;
                q.shoulder.right = Vec3::new(-0.3 * (0.6 * t).sin(), -0.4 * (0.4 * t).sin(), 0.2);
                q.shoulder.left = Vec3::new(0.3 * (0.5 * t).sin(), -0.3 * (0.7 * t).sin(), -0.1);
                q.elbow_rad.right = 60f64.to_radians() * (1.0 - (1.5 * t).cos());
                q.elbow_rad.left = 60f64.to_radians() * (1.0 - (1.1 * t + 0.5).cos());
                let pose = forward(truth, &facing, &q);
                let mut f = pose.world_from_sensor(truth);
                for (side, w) in [(Side::Right, 0.9), (Side::Left, 1.7)] {
                    let fa = side.forearm();
                    let beta = pronation_rad * (w * t + 0.3).sin();
                    f[fa] = pose.world_from_segment[fa]
                        * so3::exp_quat(&(long_axis(truth, side) * beta))
                        * truth.segment_from_sensor[fa];
                }
                SegmentMap::from_fn(|s| f[s] * rng.rotation(noise_rms_rad))
            })
            .collect()
    }

    /// The true flexion axis in the upper-arm sensor and pronation axis in the forearm
    /// sensor of `side`.
    fn true_two_axes(truth: &BodyModel, side: Side) -> (Vec3, Vec3) {
        (
            truth.segment_from_sensor[side.upper_arm()].inverse()
                * truth.arms[side].elbow_axis_in_upper_arm,
            truth.segment_from_sensor[side.forearm()].inverse() * long_axis(truth, side),
        )
    }

    #[test]
    fn a_forearm_that_turns_keeps_the_two_axis_fit_over_the_one_axis_gyro_form() {
        let truth = random_subject(100);
        let frames = pronating_take(&truth, 60f64.to_radians(), 0.5f64.to_radians(), 0);
        let rates = rates_of(&frames);
        let (_, reports, sources) =
            functional_elbows_with_rates(&truth, without_gaps(&frames), Some(&rates));
        for side in Side::ALL {
            assert_eq!(
                sources[side],
                AxisSource::OrientationsForearmTurned,
                "{side:?}"
            );
            let Ok(r) = &reports[side] else {
                panic!("{side:?}: {:?}", reports[side]);
            };
            assert!(r.pronation.is_some(), "{side:?}: {r:?}");
            let (ja, _) = true_two_axes(&truth, side);
            assert!(line_error(&r.axes.axis_in_a, &ja) < 1.0, "{side:?}: {r:?}");
            let line = describe_elbow_from(side, &reports[side], &sources[side]);
            assert!(line.contains("not from the gyros"), "{line}");
        }
        // The one-axis gyro form on the same rates is tilted by the forearm's turn (or
        // refuses the take outright: no better).
        let (wa, wb) = paired_rates(&rates[Segment::UpperArmR], &rates[Segment::ForearmR]);
        let (ja, _) = true_two_axes(&truth, Side::Right);
        if let Ok(g) = axes_from_rates(&wa, &wb) {
            assert!(line_error(&g.axis_in_a, &ja) > 2.0, "{g:?}");
        }
    }

    #[test]
    fn a_forearm_that_turns_gets_its_flexion_axis_from_the_two_axis_fit() {
        let mut worst = [0.0f64; 4];
        let (mut tilted, mut refused, mut least_tilt_deg) = (0, 0, f64::INFINITY);
        for seed in 0..3u64 {
            let truth = random_subject(100 + seed);
            for noise_deg in [0.5, 1.0] {
                for pronation_deg in [30.0, 60.0f64] {
                    let frames = pronating_take(
                        &truth,
                        pronation_deg.to_radians(),
                        f64::to_radians(noise_deg),
                        seed,
                    );
                    let (_, reports, _) =
                        functional_elbows_with_rates(&truth, without_gaps(&frames), None);
                    for side in Side::ALL {
                        let (ja, jb) = true_two_axes(&truth, side);
                        let what = format!("seed {seed}, {noise_deg}°, ±{pronation_deg}° {side:?}");
                        let Ok(r) = &reports[side] else {
                            panic!("{what}: {:?}", reports[side]);
                        };
                        let Some(p) = r.pronation else {
                            panic!("{what}: no pronation seen: {r:?}");
                        };
                        // Through the true mounts, the new elbow axis is the true one: the
                        // forearm sensor's view of it at the take's mean pronation too.
                        worst[0] = worst[0].max(line_error(&r.axes.axis_in_a, &ja));
                        worst[1] = worst[1].max(line_error(
                            &r.calibration.axis_in_upper_arm,
                            &truth.arms[side].elbow_axis_in_upper_arm,
                        ));
                        worst[2] = worst[2].max(line_error(&p.axis_in_forearm_sensor, &jb));
                        let between = line_error(&truth.arms[side].elbow_axis_in_upper_arm, &{
                            long_axis(&truth, side)
                        });
                        worst[3] = worst[3].max((p.between_axes_rad.to_degrees() - between).abs());
                        // The one-axis estimate: off by more than 4°, or refused as not a hinge.
                        match p.one_axis_tilt_rad {
                            Ok(tilt) => {
                                assert!(tilt.to_degrees() > 4.0, "{what}: {}", tilt.to_degrees());
                                tilted += 1;
                                least_tilt_deg = least_tilt_deg.min(tilt.to_degrees());
                            }
                            Err(HingeError::NotAHinge { .. }) => refused += 1,
                            Err(e) => panic!("{what}: one-axis {e:?}"),
                        }
                        let line = describe_elbow(side, &reports[side]);
                        assert!(
                            line.contains("the forearm turned about its long axis too")
                                && line.contains("pronation axis in the forearm sensor (")
                                && line.contains("(at the static pose's pronation)"),
                            "{line}"
                        );
                    }
                }
            }
        }
        // Measured: the one-axis estimate 5.0° off at least where it gave an axis; the
        // worst flexion axis 0.42°, elbow axis 0.41°, pronation axis 1.0°, angle 0.96°.
        eprintln!("one-axis: {tilted} tilted by at least {least_tilt_deg:.1}°, {refused} refused");
        assert!(tilted > 0 && refused > 0, "{tilted} {refused}");
        let [flexion, elbow, pronation, between] = worst;
        eprintln!(
            "worst: flexion {flexion:.2}°, elbow {elbow:.2}°, pronation {pronation:.2}°, between {between:.2}°"
        );
        assert!(flexion < 1.0, "{flexion}°");
        assert!(elbow < 1.0, "{elbow}°");
        assert!(pronation < 2.0, "{pronation}°");
        assert!(between < 2.0, "{between}°");
    }

    /// Today's orientation form, as the functional step ran it before the two-axis fit.
    fn one_axis_only(frames: &[SegmentMap<Quat>]) -> Sides<Result<HingeAxes, HingeError>> {
        let mut acc = Sides::from_fn(|_| RelativeAxisAccumulator::new());
        for f in frames {
            for side in Side::ALL {
                acc[side].push(&f[side.upper_arm()], &f[side.forearm()]);
            }
        }
        Sides::from_fn(|side| acc[side].estimate())
    }

    #[test]
    fn a_hinge_only_take_gives_the_one_axis_result_to_the_bit_and_no_pronation() {
        let (exact, _) = subject([0.0, 0.0]);
        let (_, noise_free) = take(&exact, 0.0);
        let noisy_subject = random_subject(7);
        let noisy = pronating_take(&noisy_subject, 0.0, 1f64.to_radians(), 3);
        for (truth, frames) in [(&exact, &noise_free), (&noisy_subject, &noisy)] {
            let today = one_axis_only(frames);
            assert!(today.right.is_ok() && today.left.is_ok(), "{today:?}");
            assert_eq!(elbow_axes(without_gaps(frames)), today);
            let (_, reports, _) = functional_elbows_with_rates(truth, without_gaps(frames), None);
            let (_, before) = apply_elbow_axes(truth, &today);
            assert_eq!(reports, before);
            for side in Side::ALL {
                let r = reports[side].as_ref().map_err(|e| e.to_string());
                assert!(r.is_ok_and(|r| r.pronation.is_none()));
                let line = describe_elbow(side, &reports[side]);
                assert!(
                    !line.contains("pronation") && !line.contains("turned"),
                    "{line}"
                );
                assert!(line.contains("(0 is an ideal hinge)"), "{line}");
            }
        }
    }

    #[test]
    fn a_long_take_is_thinned_for_the_two_axis_fit() {
        let mut track = RelativeTrack::default();
        let n = 3 * MAX_RATE_PAIRS;
        for k in 0..n {
            let turned = so3::exp_quat(&Vec3::new(0.0, 0.01 * k as f64, 0.0));
            track.push(k, &Quat::identity(), &turned);
        }
        let (at, omega) = track.rates(RATE_HALF_BASELINE_FRAMES);
        assert!(at.len() <= MAX_RATE_PAIRS && at.len() > MAX_RATE_PAIRS / 2);
        assert_eq!(at.len(), omega.len());
        // Evenly spaced over the whole take, not its start: the last one within the
        // baseline and a step (3 frames here) of the last frame.
        let from_last = at[at.len() - 1].angle_to(&track.a_from_b[n - 1]);
        let within = 0.01 * (RATE_HALF_BASELINE_FRAMES + 3) as f64 + 1e-9;
        assert!(from_last < within, "{from_last}");
        // The rate is the turn over the baseline, over the baseline's nominal time.
        let want = 0.01 / NOMINAL_FRAME_PERIOD_SECS;
        assert!((omega[0].y - want).abs() < 1e-9, "{:?}", omega[0]);
    }

    #[test]
    fn a_rate_never_spans_a_gap() {
        let truth = random_subject(11);
        let frames = pronating_take(&truth, 0.8, 0.0, 1);
        let gaps: Vec<SegmentMap<bool>> = (0..frames.len())
            .map(|k| SegmentMap::from_fn(|s| s == Segment::ForearmR && k % 100 == 0))
            .collect();
        let mut track = RelativeTrack::default();
        for (k, (f, g)) in frames.iter().zip(&gaps).enumerate() {
            if !g[Segment::ForearmR] {
                track.push(k, &f[Segment::UpperArmR], &f[Segment::ForearmR]);
            }
        }
        let k = RATE_HALF_BASELINE_FRAMES;
        let (at, _) = track.rates(k);
        // Every 100th frame missing: of each 99 frames between two gaps, the 2k at the ends
        // have no rate.
        assert_eq!(at.len(), (frames.len() / 100) * (99 - 2 * k));
        // And the arm with gaps still gets its axes from the two-axis fit.
        let (_, reports, _) =
            functional_elbows_with_rates(&truth, frames.iter().zip(gaps.iter()), None);
        let Ok(r) = &reports.right else {
            panic!("{:?}", reports.right);
        };
        assert!(r.pronation.is_some());
        let (ja, _) = true_two_axes(&truth, Side::Right);
        // Noise-free, the central differences' second-order error alone: 0.28°.
        let error = line_error(&r.axes.axis_in_a, &ja);
        assert!(error < 0.5, "{error}° {r:?}");
    }
}
