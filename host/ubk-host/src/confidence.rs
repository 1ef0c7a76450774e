//! Per-joint confidence of a solved frame: a standard deviation per joint and a value in
//! [0, 1] from it (docs/CONFIDENCE.md).
//!
//! Per joint (the waist, each shoulder, each elbow) the standard deviation per rotation axis,
//! in radians, is built from three things the pipeline knows:
//!
//! 1. **The sensors' noise.** σ per axis of each sensor's orientation: the fusion's known
//!    accuracy [`FUSION_SIGMA_RAD`] (or a larger σ measured from the take / the recent
//!    stream), times [`MAG_DISTURBED_FACTOR`] for a board that reports a disturbed magnetic
//!    field (its heading is then held on the gyro and drifts), times [`REST_FACTOR`] for a
//!    board whose fusion reports it at rest (no linear acceleration corrupts its tilt, and
//!    the rest refines its gyro bias).
//! 2. **The IK residual.** For one arm, `r_arm = √((r_u² + r_f²)/2)` of the upper-arm and
//!    forearm residual angles. Under white sensor noise of σ per axis its expectation is
//!    σ (ubk-core `smooth` docs: `E|r|² = tr((I − P) Σ_r) = 12σ² − 10σ² = 2σ²`), so it is a
//!    one-frame measurement of the noise the model could not explain: the arm's effective σ
//!    is `max(σ_sensors, r_arm)`. (The waist is exact by construction: no residual.)
//! 3. **The least-squares covariance**, in body coordinates (rotation angles, not exponential
//!    coordinates): per axis `√(5/3) σ` for a shoulder, `√2 σ` for an elbow (`C` of
//!    ubk-core `smooth`: `tr C_ss = 5`, `C_ee = 2`) and `√(σ_p² + σ_t²)` for the waist. A
//!    smoother (offline, or the live fixed-lag option) scales that by `√ρ`, the ratio of its
//!    posterior variance to the one-frame variance at the σ it used ([`SmoothedRatios`]):
//!    below 1 where neighbouring frames agree, above 1 inside a gap it bridges.
//!
//! A joint with a gap on a sensor it depends on (the waist: pelvis, torso; an arm: torso,
//! upper arm, forearm) that no smoother bridged is not measured: σ is
//! [`NO_INFORMATION_SIGMA_RAD`] and the confidence 0.
//!
//! The confidence is `c = σ_ref² / (σ_ref² + σ²)` with `σ_ref` = [`REFERENCE_SIGMA_RAD`]
//! (5°, where joint-angle errors stop being "reasonable" for clinical use): 1 for a perfect
//! joint, ½ at 5°, 0.2 at 10°, always finite and in [0, 1].

use core::f64::consts::FRAC_PI_2;
use nalgebra::{Matrix3, Matrix4};
use ubk_core::model::{Segment, SegmentMap, Side, Sides};
use ubk_core::so3;
use ubk_core::types::Vec3;

/// The fusion's orientation accuracy per axis, rad: the 9D filter's mean total error on the
/// 24 BROAD trials, 1.97° (README), spread over three axes (`1.97° / √3`).
pub const FUSION_SIGMA_RAD: f64 = 1.97 / 1.732_050_807_568_877_2 * (core::f64::consts::PI / 180.0);

/// A board with a disturbed magnetic field holds its heading on the gyro: its σ is taken as
/// this many times the undisturbed one (an assumption, documented as such: the heading's
/// drift depends on the gyro bias and on how long the disturbance lasts).
pub const MAG_DISTURBED_FACTOR: f64 = 3.0;

/// A board at rest: its σ is this many times the one in motion. Measured, not tuned: over
/// the 24 BROAD trials (after each trial's first 10 s), ubk's 9D filter reads 1.49° RMS
/// total error on the samples it flags at rest and 2.65° on the others, a ratio of 0.56
/// (`cargo run --release -p ubk-eval --example rest_accuracy`). Rest and a disturbed
/// field combine (both factors apply).
pub const REST_FACTOR: f64 = 0.56;

/// The σ at which the confidence is ½, rad (5°).
pub const REFERENCE_SIGMA_RAD: f64 = 5.0 * (core::f64::consts::PI / 180.0);

/// σ of a joint nothing measured, rad: a quarter turn, the spread of a joint's range.
pub const NO_INFORMATION_SIGMA_RAD: f64 = FRAC_PI_2;

/// One joint's confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointConfidence {
    /// In [0, 1]: `σ_ref² / (σ_ref² + σ²)` (module docs).
    pub confidence: f64,
    /// Standard deviation per rotation axis, rad.
    pub sigma_rad: f64,
}

impl JointConfidence {
    /// The confidence of a joint of standard deviation `sigma_rad` (non-finite or negative:
    /// nothing known).
    pub fn from_sigma(sigma_rad: f64) -> Self {
        if !(sigma_rad.is_finite() && sigma_rad >= 0.0) || sigma_rad >= NO_INFORMATION_SIGMA_RAD {
            return Self::UNKNOWN;
        }
        let r2 = REFERENCE_SIGMA_RAD * REFERENCE_SIGMA_RAD;
        Self {
            confidence: r2 / (r2 + sigma_rad * sigma_rad),
            sigma_rad,
        }
    }

    /// A joint nothing measured: confidence 0, σ [`NO_INFORMATION_SIGMA_RAD`].
    pub const UNKNOWN: Self = Self {
        confidence: 0.0,
        sigma_rad: NO_INFORMATION_SIGMA_RAD,
    };
}

impl Default for JointConfidence {
    fn default() -> Self {
        Self::UNKNOWN
    }
}

/// What a solved frame knows of its own quality.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrameQuality {
    /// Per arm, the IK residual `√((r_u² + r_f²)/2)` of its upper-arm and forearm residual
    /// angles, rad (0 for a refused solve).
    pub arm_residual_rad: Sides<f64>,
    /// The waist.
    pub waist: JointConfidence,
    /// Each shoulder.
    pub shoulder: Sides<JointConfidence>,
    /// Each elbow.
    pub elbow: Sides<JointConfidence>,
}

impl Default for FrameQuality {
    /// Nothing known: zero residuals, every joint [`JointConfidence::UNKNOWN`].
    fn default() -> Self {
        Self {
            arm_residual_rad: Sides::default(),
            waist: JointConfidence::UNKNOWN,
            shoulder: Sides::from_fn(|_| JointConfidence::UNKNOWN),
            elbow: Sides::from_fn(|_| JointConfidence::UNKNOWN),
        }
    }
}

/// The joints in the order of [`FrameQuality::joints`] and of the CSV's columns.
pub const JOINT_NAMES: [&str; 5] = ["waist", "shoulder_r", "elbow_r", "shoulder_l", "elbow_l"];

impl FrameQuality {
    /// The five joints in [`JOINT_NAMES`] order.
    pub fn joints(&self) -> [JointConfidence; 5] {
        [
            self.waist,
            self.shoulder.right,
            self.elbow.right,
            self.shoulder.left,
            self.elbow.left,
        ]
    }

    /// The least confidence of any joint.
    pub fn min_confidence(&self) -> f64 {
        self.joints()
            .iter()
            .map(|j| j.confidence)
            .fold(1.0, f64::min)
    }
}

/// A smoother's posterior variance over the one-frame variance per joint (module docs);
/// `None` where it has no estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SmoothedRatios {
    /// The waist.
    pub waist: Option<f64>,
    /// Each shoulder.
    pub shoulder: Sides<Option<f64>>,
    /// Each elbow.
    pub elbow: Sides<Option<f64>>,
}

/// A finite, positive ratio or `None` (a smoother cannot know a joint exactly).
fn ratio(v: f64) -> Option<f64> {
    (v.is_finite() && v > 0.0).then_some(v)
}

/// The waist's variance ratio from the smoother's covariance `cov` of `q_w` (exponential
/// coordinates) at the σ it used: `tr(J_r P J_rᵀ) / (3 · 2σ²)`.
pub fn waist_ratio(q_w: &Vec3, cov: &Matrix3<f64>, sigma_rad: f64) -> Option<f64> {
    let jr = so3::right_jacobian(q_w);
    let s2 = sigma_rad.max(ubk_core::smooth::MIN_SIGMA_RAD).powi(2);
    ratio((jr * cov * jr.transpose()).trace() / (6.0 * s2))
}

/// An arm's (shoulder, elbow) variance ratios from the smoother's covariance of
/// `(q_s, q_e)` at the σ it used: `tr(J_r P_ss J_rᵀ) / 5σ²` and `P_ee / 2σ²`.
pub fn arm_ratios(q_s: &Vec3, cov: &Matrix4<f64>, sigma_rad: f64) -> (Option<f64>, Option<f64>) {
    let jr = so3::right_jacobian(q_s);
    let pss: Matrix3<f64> = cov.fixed_view::<3, 3>(0, 0).into_owned();
    let s2 = sigma_rad.max(ubk_core::smooth::MIN_SIGMA_RAD).powi(2);
    (
        ratio((jr * pss * jr.transpose()).trace() / (5.0 * s2)),
        ratio(cov[(3, 3)] / (2.0 * s2)),
    )
}

/// The arm residual `√((r_u² + r_f²)/2)` from the per-sensor residuals, rad.
pub fn arm_residual_rad(residual_rad: &SegmentMap<f64>, side: Side) -> f64 {
    let (u, f) = (residual_rad[side.upper_arm()], residual_rad[side.forearm()]);
    let r = ((u * u + f * f) / 2.0).sqrt();
    if r.is_finite() { r } else { 0.0 }
}

/// A frame's quality (module docs) from its per-sensor residuals, gap, magnetic and rest
/// flags, the sensors' noise σ per axis (`noise_rad`: [`FUSION_SIGMA_RAD`] or a measured one; the
/// larger is used) and, if a smoother ran, its variance ratios.
pub fn frame_quality(
    residual_rad: &SegmentMap<f64>,
    gaps: &SegmentMap<bool>,
    mag_disturbed: &SegmentMap<bool>,
    rest: &SegmentMap<bool>,
    noise_rad: f64,
    smoothed: Option<&SmoothedRatios>,
) -> FrameQuality {
    let base = if noise_rad.is_finite() {
        noise_rad.max(FUSION_SIGMA_RAD)
    } else {
        FUSION_SIGMA_RAD
    };
    let sensor = |s: Segment| {
        let mag = if mag_disturbed[s] {
            MAG_DISTURBED_FACTOR
        } else {
            1.0
        };
        let still = if rest[s] { REST_FACTOR } else { 1.0 };
        base * mag * still
    };
    // A joint's σ: measured (no gap) or bridged by a smoother, scaled by its ratio.
    let joint = |one_frame_sigma: f64, gap: bool, r: Option<f64>| match (gap, r.and_then(ratio)) {
        (_, Some(r)) => JointConfidence::from_sigma(one_frame_sigma * r.sqrt()),
        (false, None) => JointConfidence::from_sigma(one_frame_sigma),
        (true, None) => JointConfidence::UNKNOWN,
    };
    let none = SmoothedRatios::default();
    let smoothed = smoothed.unwrap_or(&none);
    let (p, t) = (sensor(Segment::Pelvis), sensor(Segment::Torso));
    let waist = joint(
        (p * p + t * t).sqrt(),
        gaps[Segment::Pelvis] || gaps[Segment::Torso],
        smoothed.waist,
    );
    let arm_residual = Sides::from_fn(|side| arm_residual_rad(residual_rad, side));
    let arm = |side: Side| {
        let (u, f) = (sensor(side.upper_arm()), sensor(side.forearm()));
        let sensors = ((t * t + u * u + f * f) / 3.0).sqrt();
        let sigma = sensors.max(arm_residual[side]);
        let gap = gaps[Segment::Torso] || gaps[side.upper_arm()] || gaps[side.forearm()];
        (
            joint((5.0_f64 / 3.0).sqrt() * sigma, gap, smoothed.shoulder[side]),
            joint(core::f64::consts::SQRT_2 * sigma, gap, smoothed.elbow[side]),
        )
    };
    let (sr, er) = arm(Side::Right);
    let (sl, el) = arm(Side::Left);
    FrameQuality {
        arm_residual_rad: arm_residual,
        waist,
        shoulder: Sides {
            right: sr,
            left: sl,
        },
        elbow: Sides {
            right: er,
            left: el,
        },
    }
}

/// [`frame_quality`] of a solved frame from its own residuals and flags: how a smoother
/// redoes a frame's quality with its σ and ratios.
pub fn quality_of(
    frame: &crate::pipeline::BodyFrame,
    noise_rad: f64,
    smoothed: Option<&SmoothedRatios>,
) -> FrameQuality {
    frame_quality(
        &frame.residual_rad,
        &frame.gaps,
        &frame.mag_disturbed,
        &frame.rest,
        noise_rad,
        smoothed,
    )
}

#[cfg(test)]
mod tests;
