//! A two-axis joint (the elbow with the forearm's pronation and supination) from the two
//! sensors' orientations: the flexion axis fixed in sensor A and the pronation axis fixed in
//! sensor B.
//!
//! # Model
//!
//! A forearm sensor turns with the radius, which turns about the forearm's long axis as the
//! hand pronates and supinates, on top of the elbow's flexion. The relative rotation of the
//! two sensors is then
//!
//! ```text
//! a_from_b(t) = Rot(j_a, α(t)) · C · Rot(j_b, β(t))
//! ```
//!
//! with `j_a` fixed in sensor A (flexion, angle α), `j_b` fixed in sensor B (pronation,
//! angle β) and `C` constant. Its derivative is `[ω]× · a_from_b` with the relative angular
//! velocity, in A's frame,
//!
//! ```text
//! ω(t) = α̇ · j_a + β̇ · Rot(j_a, α) · C · j_b = α̇ · j_a + β̇ · a_from_b(t) · j_b
//! ```
//!
//! (`Rot(j_b, β)` leaves `j_b` alone). So `ω` lies in the plane of `j_a` and
//! `a_from_b(t) · j_b`, and has no component along its normal:
//!
//! ```text
//! e_k = ω_k · n_k = 0,   n_k = normalize(j_a × (a_from_b,k · j_b))      for every sample k
//! ```
//!
//! whatever α and β do. Both axes' signs are free (`e` changes sign with either). The
//! normal is normalised: with `j_a × v` unnormalised, noise alone would pull the two axes
//! towards parallel, where the product vanishes (for a pure hinge, onto the hinge axis seen
//! from B).
//!
//! # Solve
//!
//! Gauss–Newton on the two unit axes, each updated in its tangent plane and re-centred at
//! each step (as [`super::hinge::axes_from_rates`]), with Levenberg damping and a
//! backtracking line search. With `u = j_a × v`, `v = a_from_b,k · j_b`, the derivative of
//! `ω · u/‖u‖` is `w_pᵀ ∂u` with `w_p = (ω − e n) / ‖u‖` (the rate's part in the plane), and
//! from `w · (j_a × v) = j_a · (v × w)` and `w · (j_a × R j_b) = j_b · Rᵀ (w × j_a)` row k
//! of the Jacobian is
//!
//! ```text
//! ∂e_k/∂j_a = v × w_p,      ∂e_k/∂j_b = a_from_b,kᵀ · (w_p × j_a)
//! ```
//!
//! Starts: the one-axis fit for `j_a` (the dominant direction of `ω`: flexion moves the
//! most) and the coordinate axes, each with several starts for `j_b`. The lowest cost wins;
//! among fits within 20 % of it, the one whose flexion axis carries more of the motion than
//! its pronation axis (see below).
//! The quality figure is `RMS(e) / RMS(‖ω‖)`.
//!
//! # What it cannot tell
//!
//! If the forearm did not turn (β constant), `e` does not depend on `j_b` at the true `j_a`:
//! the pronation axis is not observed, and spending it on the noise loosens the flexion
//! axis (by a degree or so at 0.05° of orientation noise per sample). Then (the residuals
//! say so: [`TwoDofAxes::pronation_observed`]) the flexion axis returned is the one-axis
//! fit's, [`hinge_fit`], and the pronation axis is whatever the fit left. Nor can the two axes be told apart from one when they
//! are nearly parallel; worse, with `a_from_b · j_b` along the flexion axis the plane
//! contains the hinge's rate whatever `j_a` is. So the two axes are kept at least 30° apart
//! ([`MIN_AXES_APART_SINE`]; an elbow's are about 80–90°): a start or a step nearer than
//! that is refused. [`TwoDofAxes::pronation_observed`] says whether the
//! motion about it was large enough to tell it (from the two models' residuals:
//! [`TwoDofAxes::turned_share`]). Like the orientation form of
//! [`super::hinge`], `ω` and `a_from_b` need both sensors in one world frame.
//!
//! # The one-axis model on the same data
//!
//! [`hinge_fit`] is the one-axis (hinge) least-squares fit on the same rates: the `j` that
//! minimises `Σ ‖ω_k × j‖²`, the dominant eigenvector of `Σ ω ωᵀ`, with the ratio
//! `RMS(‖ω × j‖) / RMS(‖ω‖)`. Comparing the two ratios tells whether the forearm turned
//! enough to matter.
//!
//! Our own implementation of the idea (after Laidig, Lehmann, Bégin and Seel 2019, who
//! treat two-axis joints in general).

use super::hinge::{
    HingeAxes, HingeError, MIN_PAIRS, dominant_eigenvector, refine_two_axes, start_axes,
};
use crate::math;
use crate::so3;
use crate::types::{Mat3, Quat, Vec3};

/// Samples whose relative rate is below this (rad/s) carry no information and are skipped.
const MIN_RATE_RAD_S: f64 = 0.05;

/// A quality figure ([`TwoDofAxes::residual_ratio`]) above this is not a two-axis joint (a
/// noise-free tumble about three axes gives about 0.22).
pub const MAX_TWO_DOF_RATIO: f64 = 0.15;

/// A [`TwoDofAxes::turned_share`] below this and the second axis is not observed
/// ([`TwoDofAxes::pronation_observed`]): the forearm turned too little to matter.
pub const MIN_PRONATION_SHARE: f64 = 0.15;

/// A two-axis joint's axes (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub struct TwoDofAxes {
    /// The flexion axis, unit, in sensor A's frame.
    pub flexion_in_a: Vec3,
    /// The pronation axis, unit, in sensor B's frame.
    pub pronation_in_b: Vec3,
    /// The samples the estimate rests on.
    pub samples: usize,
    /// `RMS(e) / RMS(‖ω‖)`: 0 for an ideal two-axis joint.
    pub residual_ratio: f64,
    /// The one-axis fit's ratio on the same rates ([`hinge_fit`]).
    pub hinge_ratio: f64,
    /// RMS rate about the flexion axis, rad/s (noise included).
    pub flexion_rms_rad_s: f64,
    /// RMS rate about the pronation axis, rad/s (noise included).
    pub pronation_rms_rad_s: f64,
}

impl TwoDofAxes {
    /// The share of the RMS relative rate that the second axis explains beyond noise:
    /// `sqrt(max(0, hinge_ratio² − 2 · residual_ratio²))`. Isotropic rate noise of RMS σ
    /// (over the RMS rate) leaves `σ²` in the two-axis residual (one direction) and `2σ²` in
    /// the one-axis residual (two directions); what the one-axis fit leaves beyond that is
    /// the turn about the second axis (its part perpendicular to the first).
    pub fn turned_share(&self) -> f64 {
        let excess =
            self.hinge_ratio * self.hinge_ratio - 2.0 * self.residual_ratio * self.residual_ratio;
        math::sqrt(excess.max(0.0))
    }

    /// The forearm turned enough about the second axis to tell it, and to tilt a one-axis
    /// estimate: [`TwoDofAxes::turned_share`] at least [`MIN_PRONATION_SHARE`].
    pub fn pronation_observed(&self) -> bool {
        self.turned_share() >= MIN_PRONATION_SHARE
    }

    /// The one-axis joint a hinge model (one without pronation) takes from this fit: the
    /// flexion axis in A, and `axis_in_b`, the caller's choice of it in B (the flexion axis
    /// seen from B turns with the pronation angle), signed so that
    /// `a_from_b · axis_in_b` is near `flexion_in_a`. The quality figure is this fit's
    /// [`TwoDofAxes::residual_ratio`], the samples its own, and the on-axis figure the RMS
    /// flexion rate (rad/s, as for the rate form of [`super::hinge`]): the one-axis
    /// estimate's own figures would count the pronation as off-axis motion, and it may have
    /// refused the take for it.
    pub fn flexion_hinge(&self, axis_in_b: Vec3) -> HingeAxes {
        HingeAxes {
            axis_in_a: self.flexion_in_a,
            axis_in_b,
            samples: self.samples,
            on_axis_rms_rad: self.flexion_rms_rad_s,
            off_axis_ratio: self.residual_ratio,
        }
    }
}

/// The relative angular velocity in A's frame (rad/s) between two relative rotations
/// `dt_secs` apart: `log(a_from_b(t + dt) · a_from_b(t)ᵀ) / dt`. Take the two neighbours of
/// a sample (a central difference) to have it at that sample.
pub fn relative_rate_in_a(a_from_b_before: &Quat, a_from_b_after: &Quat, dt_secs: f64) -> Vec3 {
    so3::log_quat(&(a_from_b_after * a_from_b_before.inverse())) / dt_secs
}

/// The one-axis fit on relative rates (module docs): the axis in A and
/// `RMS(‖ω × j‖) / RMS(‖ω‖)`; `None` without motion.
pub fn hinge_fit(omega_in_a: &[Vec3]) -> Option<(Vec3, f64)> {
    let mut scatter = Mat3::zeros();
    for w in omega_in_a.iter().filter(|w| usable(w)) {
        scatter += w * w.transpose();
    }
    let total = scatter.trace();
    if total.is_nan() || total <= 0.0 {
        return None;
    }
    let j = dominant_eigenvector(&scatter);
    let along = (j.transpose() * scatter * j)[0];
    Some((j, math::sqrt((total - along).max(0.0) / total)))
}

fn usable(w: &Vec3) -> bool {
    let n = w.norm();
    n.is_finite() && n > MIN_RATE_RAD_S
}

/// A sample whose two axes (in A) are closer to parallel than this (sine) has no plane and
/// is skipped.
const MIN_AXES_SINE: f64 = 1e-3;

/// The residual of one sample (module docs, with the unit normal) and the normal's length
/// before normalising: `None` for a sample without information.
fn residual(r: &Quat, w: &Vec3, ja: &Vec3, jb: &Vec3) -> Option<(f64, Vec3, f64)> {
    if !usable(w) {
        return None;
    }
    let u = ja.cross(&(r * jb));
    let len = u.norm();
    if len.is_nan() || len <= MIN_AXES_SINE {
        return None;
    }
    let normal = u / len;
    let e = w.dot(&normal);
    e.is_finite().then_some((e, normal, len))
}

/// The two axes must stay at least this far apart (sine of the angle between `j_a` and
/// `a_from_b · j_b`, RMS over the samples; 30°): nearer, the model degenerates (module docs).
pub const MIN_AXES_APART_SINE: f64 = 0.5;

/// The cost `Σ e_k²` and the samples counted; `None` when the axes are nearer than
/// [`MIN_AXES_APART_SINE`].
fn cost(a_from_b: &[Quat], omega: &[Vec3], ja: &Vec3, jb: &Vec3) -> Option<(f64, usize)> {
    let (mut c, mut n, mut sine_sq) = (0.0, 0, 0.0);
    for (r, w) in a_from_b.iter().zip(omega) {
        if let Some((e, _, len)) = residual(r, w, ja, jb) {
            c += e * e;
            n += 1;
            sine_sq += len * len;
        }
    }
    (n > 0 && math::sqrt(sine_sq / n as f64) >= MIN_AXES_APART_SINE).then_some((c, n))
}

/// One start's result: the two axes, the cost and the samples it counts.
type Fit = (Vec3, Vec3, f64, usize);

/// Gauss–Newton from one start: the axes and their cost. Damping keeps the unobserved
/// direction (the pronation axis of a pure hinge) still; skipping samples must not pass for a
/// better fit.
fn solve_from(a_from_b: &[Quat], omega: &[Vec3], ja: Vec3, jb: Vec3) -> Option<Fit> {
    let (c, n) = cost(a_from_b, omega, &ja, &jb)?;
    let normal_equations = |ja: &Vec3, jb: &Vec3, [a1, a2, b1, b2]: [&Vec3; 4]| {
        let mut jtj = nalgebra::Matrix4::<f64>::zeros();
        let mut jte = nalgebra::Vector4::<f64>::zeros();
        for (r, w) in a_from_b.iter().zip(omega) {
            let Some((e, normal, len)) = residual(r, w, ja, jb) else {
                continue;
            };
            // The rate's part in the plane: what a change of the normal's direction sees.
            let wp = (w - normal * e) / len;
            let ga = (r * jb).cross(&wp);
            let gb = r.inverse() * wp.cross(ja);
            let row = nalgebra::Vector4::new(ga.dot(a1), ga.dot(a2), gb.dot(b1), gb.dot(b2));
            if row.iter().all(|v| v.is_finite()) {
                jtj += row * row.transpose();
                jte += row * e;
            }
        }
        (jtj, jte)
    };
    Some(refine_two_axes(
        (ja, jb, c, n),
        normal_equations,
        |ja: &Vec3, jb: &Vec3| cost(a_from_b, omega, ja, jb),
        |new, old| 2 * new >= old,
    ))
}

/// The sums of `‖ω‖²`, `α̇²` and `β̇²` over the usable samples: `ω = α̇ j_a + β̇ v` with
/// `v = a_from_b · j_b`, solved per sample in the plane of the two (least squares, 2×2).
fn split_rates(a_from_b: &[Quat], omega: &[Vec3], ja: &Vec3, jb: &Vec3) -> (f64, f64, f64) {
    let (mut rate_sq, mut flex_sq, mut pron_sq) = (0.0, 0.0, 0.0);
    for (r, w) in a_from_b.iter().zip(omega) {
        if !usable(w) {
            continue;
        }
        rate_sq += w.norm_squared();
        let v = r * jb;
        let g = ja.dot(&v);
        let det = 1.0 - g * g;
        if det > 1e-6 {
            let (p, q) = (w.dot(ja), w.dot(&v));
            let alpha_dot = (p - g * q) / det;
            let beta_dot = (q - g * p) / det;
            flex_sq += alpha_dot * alpha_dot;
            pron_sq += beta_dot * beta_dot;
        }
    }
    (rate_sq, flex_sq, pron_sq)
}

/// The two axes from the relative rotations `a_from_b` and the relative rates in A
/// (`omega_in_a`, rad/s, sample by sample: [`relative_rate_in_a`]) (module docs). The axes'
/// signs are arbitrary.
pub fn two_dof_axes(a_from_b: &[Quat], omega_in_a: &[Vec3]) -> Result<TwoDofAxes, TwoDofError> {
    let Some((hinge_axis, hinge_ratio)) = hinge_fit(omega_in_a) else {
        return Err(TwoDofError::Hinge(HingeError::TooLittleMotion { pairs: 0 }));
    };
    let starts = start_axes();
    const STARTS_A: usize = 4;
    let mut results: [Option<Fit>; STARTS_A * 6] = [None; STARTS_A * 6];
    let starts_a: [Vec3; STARTS_A] = [hinge_axis, Vec3::x(), Vec3::y(), Vec3::z()];
    for (i, sa) in starts_a.iter().enumerate() {
        for (k, sb) in starts.iter().enumerate() {
            results[i * starts.len() + k] = solve_from(a_from_b, omega_in_a, *sa, *sb);
        }
    }
    // A start that lost most samples to near-parallel axes is out.
    let most = results.iter().flatten().map(|r| r.3).max().unwrap_or(0);
    let mean = |x: &Fit| x.2 / x.3.max(1) as f64;
    let lowest = results
        .iter()
        .flatten()
        .filter(|r| 2 * r.3 >= most)
        .map(mean)
        .fold(f64::INFINITY, f64::min);
    // Among the fits as good as the best (within noise), the one whose flexion axis carries
    // the most of the motion: for a forearm that did not turn, a pronation axis along the
    // hinge fits as well as the true flexion axis and leaves the flexion axis free; that
    // fit puts all the motion on the pronation axis (module docs).
    let mut best: Option<(Fit, (f64, f64, f64))> = None;
    for r in results.iter().flatten() {
        if 2 * r.3 < most || mean(r) > 1.2 * lowest + 1e-12 {
            continue;
        }
        let split = split_rates(a_from_b, omega_in_a, &r.0, &r.1);
        let lead = |s: &(f64, f64, f64)| s.1 - s.2;
        if best.is_none_or(|(_, b)| lead(&split) > lead(&b)) {
            best = Some((*r, split));
        }
    }
    let Some(((ja, jb, c, n), (rate_sq, flex_sq, pron_sq))) = best else {
        return Err(TwoDofError::Hinge(HingeError::TooLittleMotion { pairs: 0 }));
    };
    if n < MIN_PAIRS {
        return Err(TwoDofError::Hinge(HingeError::TooLittleMotion { pairs: n }));
    }
    let ratio = math::sqrt(c / rate_sq.max(1e-300));
    if ratio.is_nan() || ratio > MAX_TWO_DOF_RATIO {
        return Err(TwoDofError::NotTwoAxes {
            residual_ratio: ratio,
        });
    }
    let mut axes = TwoDofAxes {
        flexion_in_a: ja,
        pronation_in_b: jb,
        samples: n,
        residual_ratio: ratio,
        hinge_ratio,
        flexion_rms_rad_s: math::sqrt(flex_sq / n as f64),
        pronation_rms_rad_s: math::sqrt(pron_sq / n as f64),
    };
    if !axes.pronation_observed() {
        // The forearm did not turn: the second axis only fits noise, and takes the first
        // with it. The flexion axis is the one-axis fit's (module docs).
        let sign = if hinge_axis.dot(&ja) < 0.0 { -1.0 } else { 1.0 };
        axes.flexion_in_a = hinge_axis * sign;
    }
    Ok(axes)
}

/// Why no two-axis estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum TwoDofError {
    /// As for a hinge (too little motion).
    Hinge(HingeError),
    /// The relative motion is not two fixed axes' (`residual_ratio` above
    /// [`MAX_TWO_DOF_RATIO`]).
    NotTwoAxes {
        /// The quality figure found.
        residual_ratio: f64,
    },
}

impl core::fmt::Display for TwoDofError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Self::Hinge(e) => e.fmt(f),
            Self::NotTwoAxes { residual_ratio } => write!(
                f,
                "the motion is not that of two fixed axes (residual ratio {residual_ratio:.2}, \
                 at most {MAX_TWO_DOF_RATIO})"
            ),
        }
    }
}

impl core::error::Error for TwoDofError {}

#[cfg(test)]
mod tests {
    use super::super::test_support::{axis, rotation};
    use super::*;
    use proptest::prelude::*;

    fn line_error_deg(a: &Vec3, b: &Vec3) -> f64 {
        math::atan2(a.cross(b).norm(), a.dot(b).abs()).to_degrees()
    }

    /// `n` samples at 100 Hz of `a_from_b = Rot(j_a, α) C Rot(j_b, β)` with α and β
    /// sinusoids (`beta_amp` rad), the rates by central differences of orientations
    /// carrying `noise_rad` of white noise (a little Gaussian-like: the sum of uniforms).
    fn motion(
        ja: &Vec3,
        jb: &Vec3,
        c: &Quat,
        beta_amp: f64,
        noise_rad: f64,
        seed: u64,
    ) -> (Vec<Quat>, Vec<Vec3>) {
        let mut state = seed
            .wrapping_mul(2862933555777941757)
            .wrapping_add(3037000493);
        let mut noise = || {
            let mut s = 0.0;
            for _ in 0..3 {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                s += ((state >> 11) as f64) / ((1u64 << 53) as f64) - 0.5;
            }
            s * 2.0 * noise_rad
        };
        let dt = 0.01;
        let at = |t: f64| {
            let alpha = 1.0 - (1.3 * t).cos();
            let beta = beta_amp * (0.9 * t + 0.4).sin();
            so3::exp_quat(&(ja * alpha)) * c * so3::exp_quat(&(jb * beta))
        };
        let noisy: Vec<Quat> = (0..2002)
            .map(|k| at(k as f64 * dt) * so3::exp_quat(&Vec3::new(noise(), noise(), noise())))
            .collect();
        let rates = noisy
            .windows(3)
            .map(|w| relative_rate_in_a(&w[0], &w[2], 2.0 * dt))
            .collect();
        (noisy[1..noisy.len() - 1].to_vec(), rates)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(16))]
        #[test]
        fn random_axes_and_motion_with_noise_give_both_axes(
            ja in axis(),
            jb in axis(),
            c in rotation(),
            seed in 0..1000u64,
        ) {
            // Two axes within 30° of each other are nearly one: not a two-axis joint.
            prop_assume!(line_error_deg(&ja, &(c * jb)) > 35.0);
            let (r, w) = motion(&ja, &jb, &c, 0.8, 0.05f64.to_radians(), seed);
            let est = two_dof_axes(&r, &w).unwrap();
            prop_assert!(line_error_deg(&est.flexion_in_a, &ja) < 1.0,
                "flexion {}", line_error_deg(&est.flexion_in_a, &ja));
            prop_assert!(line_error_deg(&est.pronation_in_b, &jb) < 1.0,
                "pronation {}", line_error_deg(&est.pronation_in_b, &jb));
            prop_assert!(est.pronation_observed());
            prop_assert!(est.residual_ratio < 0.1, "{}", est.residual_ratio);
            // The one-axis model fits it badly.
            prop_assert!(est.hinge_ratio > 3.0 * est.residual_ratio);
        }

        #[test]
        fn a_pure_hinge_gives_the_one_axis_forms_flexion_axis(
            ja in axis(),
            c in rotation(),
            seed in 0..1000u64,
        ) {
            let (r, w) = motion(&ja, &Vec3::x(), &c, 0.0, 0.05f64.to_radians(), seed);
            let est = two_dof_axes(&r, &w).unwrap();
            let (hinge_axis, _) = hinge_fit(&w).unwrap();
            // And the orientation form of the hinge estimate, on the same orientations.
            let mut acc = super::super::hinge::RelativeAxisAccumulator::new();
            for q in &r {
                acc.push(&Quat::identity(), q);
            }
            let one_axis = acc.estimate().unwrap();
            // The two models' residuals say the forearm did not turn, so the flexion axis is
            // the one-axis fit's, and the orientation form's.
            prop_assert!(!est.pronation_observed(), "{}", est.turned_share());
            prop_assert!(line_error_deg(&est.flexion_in_a, &hinge_axis) < 1e-9);
            prop_assert!(line_error_deg(&est.flexion_in_a, &one_axis.axis_in_a) < 0.5,
                "{}", line_error_deg(&est.flexion_in_a, &one_axis.axis_in_a));
            prop_assert!(line_error_deg(&est.flexion_in_a, &ja) < 0.1);
        }
    }

    #[test]
    fn too_little_motion_and_a_tumble_are_refused() {
        let still = vec![Quat::identity(); 500];
        let zero = vec![Vec3::zeros(); 500];
        assert!(matches!(
            two_dof_axes(&still, &zero),
            Err(TwoDofError::Hinge(HingeError::TooLittleMotion { .. }))
        ));
        // B tumbling about all three axes relative to A: no two fixed axes.
        let at = |t: f64| {
            so3::exp_quat(&Vec3::new(
                1.2 * (1.3 * t).sin(),
                1.2 * (1.1 * t + 1.0).sin(),
                1.2 * (0.9 * t + 2.0).sin(),
            ))
        };
        let r: Vec<Quat> = (0..1500).map(|k| at(k as f64 * 0.01)).collect();
        let w: Vec<Vec3> = (0..1500)
            .map(|k| {
                let t = k as f64 * 0.01;
                relative_rate_in_a(&at(t - 0.005), &at(t + 0.005), 0.01)
            })
            .collect();
        let got = two_dof_axes(&r, &w);
        assert!(
            matches!(got, Err(TwoDofError::NotTwoAxes { .. })),
            "{got:?}"
        );
    }
}
