//! Accelerometer offset and per-axis scale from still moments.
//!
//! At rest an accelerometer reads gravity alone, so in every still orientation the corrected
//! reading `(counts − offset)·scale·lsb` must have the norm `g`. Six unknowns need at least
//! six orientations, spread so that every axis points up at one of them and down at
//! another ("each side up in turn"). The still moments come either from the caller or from
//! a stream (the same slow tumble as the magnetometer's, whose pauses are still): a window
//! of about 0.5 s is still when the gyro and the accelerometer barely vary over it.
//!
//! The fit is linear first (the axis-aligned quadric through the still means), then refined
//! by Gauss–Newton on the norm residuals, which weighs every orientation alike. Exactly six
//! still moments determine the six unknowns with nothing left over, so their residual is
//! zero whatever happened: only more moments (a tumble's pauses twice, or stills held a
//! little longer in a few more orientations) let the residual reveal a moment that was not
//! still.

use super::{first_non_finite, mean_and_sd};
use core::ops::Range;
use nalgebra::{SMatrix, SVector, SymmetricEigen, Vector3};

/// When a stretch of a stream counts as still.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StillLimits {
    /// Window length, seconds.
    pub window_secs: f64,
    /// Largest standard deviation of any gyro axis over a window, rad/s (a held board's
    /// noise and tremor stay below about 1 °/s; the gyro's constant bias does not count).
    pub max_gyro_sd_rad_s: f64,
    /// Largest standard deviation of any accelerometer axis, and of its norm, over a window,
    /// m/s² (about 10 mg: a few counts of noise).
    pub max_accel_sd_m_s2: f64,
}

impl Default for StillLimits {
    fn default() -> Self {
        Self {
            window_secs: 0.5,
            max_gyro_sd_rad_s: 0.03,
            max_accel_sd_m_s2: 0.1,
        }
    }
}

/// A still moment found in a stream.
#[derive(Debug, Clone, PartialEq)]
pub struct StillPeriod {
    /// The samples it spans.
    pub samples: Range<usize>,
    /// Mean accelerometer reading over it, counts.
    pub mean_counts: Vector3<f64>,
}

/// What an accelerometer fit must reach to be accepted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelFitLimits {
    /// Fewest distinct still orientations.
    pub min_orientations: usize,
    /// Two still means closer than this count as one orientation, rad.
    pub distinct_rad: f64,
    /// Each of ±x, ±y, ±z must point within this of up at some still moment, rad.
    pub axis_up_within_rad: f64,
    /// Largest RMS of `|corrected|/g − 1` over the still moments, %.
    pub max_residual_pct: f64,
    /// Largest plausible offset, as a fraction of g.
    pub max_offset_g: f64,
    /// Largest plausible scale error, relative.
    pub max_scale_error: f64,
}

impl Default for AccelFitLimits {
    fn default() -> Self {
        Self {
            min_orientations: 6,
            distinct_rad: 20f64.to_radians(),
            axis_up_within_rad: 60f64.to_radians(),
            max_residual_pct: 0.5,
            max_offset_g: 0.5,
            max_scale_error: 0.15,
        }
    }
}

/// An accepted accelerometer calibration, in the board's counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AccelFit {
    /// Offset, counts.
    pub offset_counts: Vector3<f64>,
    /// Per-axis scale, multiplying the nominal count size (1 = nominal).
    pub scale: Vector3<f64>,
    /// RMS of `|corrected|/g − 1` over the still moments, %.
    pub residual_pct: f64,
    /// Distinct still orientations used.
    pub orientations: usize,
    /// Still moments used.
    pub still_moments: usize,
}

impl AccelFit {
    /// The corrected reading, `(counts − offset)·scale·lsb`, m/s².
    pub fn correct_m_s2(&self, counts: &Vector3<f64>, lsb_m_s2: f64) -> Vector3<f64> {
        (counts - self.offset_counts).component_mul(&self.scale) * lsb_m_s2
    }
}

/// Why no accelerometer calibration came out, each with what to do.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum AccelFitError {
    /// A parameter given by the caller is not a positive number.
    #[error("the accelerometer's {what} must be a positive number")]
    BadParameter {
        /// Which parameter.
        what: &'static str,
    },
    /// The accelerometer and gyro streams differ in length.
    #[error(
        "{accel} accelerometer samples but {gyro} gyro samples: the stream is damaged; record it again"
    )]
    LengthMismatch {
        /// Accelerometer samples.
        accel: usize,
        /// Gyro samples.
        gyro: usize,
    },
    /// A sample is NaN or infinite.
    #[error("sample {index} is not a number: the recording is damaged; record it again")]
    NotFinite {
        /// Index of the first bad sample.
        index: usize,
    },
    /// Too few distinct still orientations.
    #[error(
        "only {distinct} distinct still orientations (need {need}): hold the board still for a second with each side up in turn"
    )]
    TooFewOrientations {
        /// Distinct orientations found.
        distinct: usize,
        /// Orientations needed.
        need: usize,
    },
    /// An axis never pointed up at a still moment.
    #[error(
        "no still moment with the board's {axis} axis up (within {within_deg:.0}°): hold it still for a second with that side facing up"
    )]
    AxisNeverUp {
        /// The axis, `"+x"`…`"−z"`.
        axis: &'static str,
        /// The tolerance, degrees.
        within_deg: f64,
    },
    /// The still moments do not agree on one gravity.
    #[error(
        "the still moments disagree on gravity by {residual_pct:.2} % rms (> {limit_pct:.2} %): the board moved during them; hold it still"
    )]
    Residual {
        /// The fit's residual, %.
        residual_pct: f64,
        /// The limit, %.
        limit_pct: f64,
    },
    /// No offset and scale fit the still moments, or only implausible ones.
    #[error(
        "the still moments imply an offset of {offset_g:.2} g or a scale error of {scale_error_pct:.0} %, beyond any working accelerometer: check its range setting and repeat the still orientations"
    )]
    Implausible {
        /// Largest offset, fraction of g (NaN-free: 0 when none came out).
        offset_g: f64,
        /// Largest scale error, %.
        scale_error_pct: f64,
    },
}

fn check_positive(value: f64, what: &'static str) -> Result<(), AccelFitError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(AccelFitError::BadParameter { what })
    }
}

/// The still moments of a stream: runs of samples covered by windows in which no gyro or
/// accelerometer axis, nor the accelerometer's norm, varies beyond `limits`. `gyro_rad_s`
/// may carry any constant bias (only its variation counts).
pub fn still_periods(
    accel_counts: &[Vector3<f64>],
    gyro_rad_s: &[Vector3<f64>],
    rate_hz: f64,
    accel_lsb_m_s2: f64,
    limits: &StillLimits,
) -> Result<Vec<StillPeriod>, AccelFitError> {
    check_positive(rate_hz, "sample rate")?;
    check_positive(accel_lsb_m_s2, "count size")?;
    check_positive(limits.window_secs, "stillness window")?;
    if accel_counts.len() != gyro_rad_s.len() {
        return Err(AccelFitError::LengthMismatch {
            accel: accel_counts.len(),
            gyro: gyro_rad_s.len(),
        });
    }
    if let Some(index) = first_non_finite(accel_counts).or(first_non_finite(gyro_rad_s)) {
        return Err(AccelFitError::NotFinite { index });
    }
    let n = accel_counts.len();
    let window = ((limits.window_secs * rate_hz).round() as usize).max(2);
    let step = (window / 5).max(1);
    let mut still = vec![false; n];
    let mut start = 0;
    while start + window <= n {
        let range = start..start + window;
        let (_, gyro_sd) = mean_and_sd(&gyro_rad_s[range.clone()]);
        let accel = &accel_counts[range.clone()];
        let (_, accel_sd) = mean_and_sd(accel);
        let norms: Vec<Vector3<f64>> = accel
            .iter()
            .map(|a| Vector3::new(a.norm(), 0.0, 0.0))
            .collect();
        let (_, norm_sd) = mean_and_sd(&norms);
        let accel_sd_m_s2 = accel_sd.max().max(norm_sd.x) * accel_lsb_m_s2;
        if gyro_sd.max() <= limits.max_gyro_sd_rad_s && accel_sd_m_s2 <= limits.max_accel_sd_m_s2 {
            still[range].iter_mut().for_each(|s| *s = true);
        }
        start += step;
    }
    let mut periods = Vec::new();
    let mut i = 0;
    while i < n {
        if !still[i] {
            i += 1;
            continue;
        }
        let begin = i;
        while i < n && still[i] {
            i += 1;
        }
        let (mean_counts, _) = mean_and_sd(&accel_counts[begin..i]);
        periods.push(StillPeriod {
            samples: begin..i,
            mean_counts,
        });
    }
    Ok(periods)
}

/// Finds the still moments of a stream ([`still_periods`] with the default limits) and fits
/// offset and scale to them ([`fit`]).
pub fn fit_stream(
    accel_counts: &[Vector3<f64>],
    gyro_rad_s: &[Vector3<f64>],
    rate_hz: f64,
    lsb_m_s2: f64,
    gravity_m_s2: f64,
) -> Result<AccelFit, AccelFitError> {
    let periods = still_periods(
        accel_counts,
        gyro_rad_s,
        rate_hz,
        lsb_m_s2,
        &StillLimits::default(),
    )?;
    let means: Vec<Vector3<f64>> = periods.iter().map(|p| p.mean_counts).collect();
    fit(&means, lsb_m_s2, gravity_m_s2)
}

/// Fits offset and scale to still means (counts) with the default limits. See the module
/// docs.
pub fn fit(
    still_means_counts: &[Vector3<f64>],
    lsb_m_s2: f64,
    gravity_m_s2: f64,
) -> Result<AccelFit, AccelFitError> {
    fit_with(
        still_means_counts,
        lsb_m_s2,
        gravity_m_s2,
        &AccelFitLimits::default(),
    )
}

/// Labels of the six signed axes, in the order +x, −x, +y, −y, +z, −z.
const AXES: [&str; 6] = ["+x", "−x", "+y", "−y", "+z", "−z"];

/// Fits offset and scale to still means (counts), accepted only within `limits`.
pub fn fit_with(
    still_means_counts: &[Vector3<f64>],
    lsb_m_s2: f64,
    gravity_m_s2: f64,
    limits: &AccelFitLimits,
) -> Result<AccelFit, AccelFitError> {
    check_positive(lsb_m_s2, "count size")?;
    check_positive(gravity_m_s2, "gravity")?;
    if let Some(index) = first_non_finite(still_means_counts) {
        return Err(AccelFitError::NotFinite { index });
    }
    let directions: Vec<Vector3<f64>> = still_means_counts
        .iter()
        .filter_map(|m| m.try_normalize(1e-9))
        .collect();
    let distinct = distinct_orientations(&directions, limits.distinct_rad.cos());
    let need = limits.min_orientations.max(6);
    if distinct < need {
        return Err(AccelFitError::TooFewOrientations { distinct, need });
    }
    let up_cos = limits.axis_up_within_rad.cos();
    for (k, axis) in AXES.iter().enumerate() {
        let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
        if !directions.iter().any(|u| sign * u[k / 2] >= up_cos) {
            return Err(AccelFitError::AxisNeverUp {
                axis,
                within_deg: limits.axis_up_within_rad.to_degrees(),
            });
        }
    }
    let g_counts = gravity_m_s2 / lsb_m_s2;
    let implausible = |offset: &Vector3<f64>, scale: &Vector3<f64>| AccelFitError::Implausible {
        offset_g: finite_or_zero(offset.amax() / g_counts),
        scale_error_pct: finite_or_zero(100.0 * scale.map(|s| (s - 1.0).abs()).max()),
    };
    let (offset, scale) = linear_fit(still_means_counts, g_counts)
        .ok_or(implausible(&Vector3::zeros(), &Vector3::repeat(1.0)))?;
    let (offset, scale) = refine(still_means_counts, g_counts, offset, scale);
    let plausible = offset.iter().chain(scale.iter()).all(|v| v.is_finite())
        && offset.amax() <= limits.max_offset_g * g_counts
        && scale
            .iter()
            .all(|s| (s - 1.0).abs() <= limits.max_scale_error);
    if !plausible {
        return Err(implausible(&offset, &scale));
    }
    let residual_pct = 100.0
        * (still_means_counts
            .iter()
            .map(|m| ((m - offset).component_mul(&scale).norm() / g_counts - 1.0).powi(2))
            .sum::<f64>()
            / still_means_counts.len() as f64)
            .sqrt();
    if !residual_pct.is_finite() || residual_pct > limits.max_residual_pct {
        return Err(AccelFitError::Residual {
            residual_pct: finite_or_zero(residual_pct),
            limit_pct: limits.max_residual_pct,
        });
    }
    Ok(AccelFit {
        offset_counts: offset,
        scale,
        residual_pct,
        orientations: distinct,
        still_moments: still_means_counts.len(),
    })
}

fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() { v } else { 0.0 }
}

/// Greedy clusters of unit `directions`: one joins the first cluster whose first member is
/// within the angle whose cosine is `same_cos`.
fn distinct_orientations(directions: &[Vector3<f64>], same_cos: f64) -> usize {
    let mut representatives: Vec<Vector3<f64>> = Vec::new();
    for u in directions {
        if !representatives.iter().any(|r| r.dot(u) >= same_cos) {
            representatives.push(*u);
        }
    }
    representatives.len()
}

/// The axis-aligned quadric `Σ a_j·c_j² + b_j·c_j + k = 0` through the means (smallest
/// eigenvector of the scatter, in units of g), as offset and scale.
fn linear_fit(means: &[Vector3<f64>], g_counts: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let mut scatter = SMatrix::<f64, 7, 7>::zeros();
    for m in means {
        let p = m / g_counts;
        let d = SVector::<f64, 7>::from_column_slice(&[
            p.x * p.x,
            p.y * p.y,
            p.z * p.z,
            p.x,
            p.y,
            p.z,
            1.0,
        ]);
        scatter += d * d.transpose();
    }
    let eigen = SymmetricEigen::new(scatter);
    let w = eigen.eigenvectors.column(eigen.eigenvalues.imin());
    let a = Vector3::new(w[0], w[1], w[2]);
    if a.iter().any(|v| v.abs() < 1e-12) {
        return None;
    }
    let centre = Vector3::new(
        -w[3] / (2.0 * w[0]),
        -w[4] / (2.0 * w[1]),
        -w[5] / (2.0 * w[2]),
    );
    let k = a.dot(&centre.component_mul(&centre)) - w[6];
    let scale_sq = a / k;
    if !scale_sq.iter().all(|s| s.is_finite() && *s > 0.0) {
        return None;
    }
    Some((centre * g_counts, scale_sq.map(f64::sqrt)))
}

/// Gauss–Newton on `r_i = |(c_i − offset)∘scale| − g` from a first guess; keeps the guess
/// where a step cannot be solved.
fn refine(
    means: &[Vector3<f64>],
    g_counts: f64,
    mut offset: Vector3<f64>,
    mut scale: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    for _ in 0..20 {
        let mut jtj = SMatrix::<f64, 6, 6>::zeros();
        let mut jtr = SVector::<f64, 6>::zeros();
        for m in means {
            let d = m - offset;
            let v = d.component_mul(&scale);
            let norm = v.norm();
            if norm <= 0.0 {
                continue;
            }
            let r = norm - g_counts;
            let j = SVector::<f64, 6>::from_column_slice(&[
                -scale.x * v.x / norm,
                -scale.y * v.y / norm,
                -scale.z * v.z / norm,
                d.x * v.x / norm,
                d.y * v.y / norm,
                d.z * v.z / norm,
            ]);
            jtj += j * j.transpose();
            jtr += j * r;
        }
        let Some(step) = jtj.cholesky().map(|c| c.solve(&(-jtr))) else {
            break;
        };
        if !step.iter().all(|v| v.is_finite()) {
            break;
        }
        offset += Vector3::new(step[0], step[1], step[2]);
        scale += Vector3::new(step[3], step[4], step[5]);
        if step.amax() < 1e-10 * g_counts {
            break;
        }
    }
    (offset, scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use ubk_sim::rng::SimRng;

    const LSB: f64 = 0.0039 * 9.80665;
    const G: f64 = 9.80665;

    /// Still means of a unit with offset `o` (counts) and sensitivity `1 + e` per axis
    /// along `ups` (unit vectors in the board frame), plus noise `noise_counts`.
    fn means(
        o: &Vector3<f64>,
        e: &Vector3<f64>,
        ups: &[Vector3<f64>],
        noise_counts: f64,
        rng: &mut SimRng,
    ) -> Vec<Vector3<f64>> {
        ups.iter()
            .map(|u| {
                (u * (G / LSB)).component_mul(&(Vector3::repeat(1.0) + e))
                    + o
                    + rng.normal3(noise_counts)
            })
            .collect()
    }

    /// Each side up in turn, tilted by a random jitter of `jitter_rad` rms per axis, cut at
    /// 1.5 times that: a normal draw's tail could tilt two faces within the fit's 20° of
    /// each other, and the fit would then rightly see five orientations, not six.
    fn six_faces(rng: &mut SimRng, jitter_rad: f64) -> Vec<Vector3<f64>> {
        let mut ups = Vec::new();
        let cut = 1.5 * jitter_rad;
        for axis in 0..3 {
            for sign in [1.0, -1.0] {
                let mut u = Vector3::zeros();
                u[axis] = sign;
                let jitter = rng.normal3(jitter_rad).map(|x| x.clamp(-cut, cut));
                ups.push((u + jitter).normalize());
            }
        }
        ups
    }

    fn unit_errors() -> impl Strategy<Value = (Vector3<f64>, Vector3<f64>)> {
        (
            prop::array::uniform3(-40.0..40.0_f64),
            prop::array::uniform3(-0.03..0.03_f64),
        )
            .prop_map(|(o, e)| (Vector3::from(o), Vector3::from(e)))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn six_noise_free_faces_recover_offset_and_scale_exactly((o, e) in unit_errors(), seed in 0u64..1000) {
            let mut rng = SimRng::new(seed);
            let ups = six_faces(&mut rng, 0.2);
            let fit = fit(&means(&o, &e, &ups, 0.0, &mut rng), LSB, G)
                .map_err(|err| TestCaseError::fail(err.to_string()))?;
            prop_assert!((fit.offset_counts - o).amax() < 1e-6, "{} vs {o}", fit.offset_counts);
            let want = e.map(|x| 1.0 / (1.0 + x));
            prop_assert!((fit.scale - want).amax() < 1e-9, "{} vs {want}", fit.scale);
        }

        #[test]
        fn noisy_still_moments_recover_offset_and_scale_within_the_noise((o, e) in unit_errors(), seed in 0u64..1000) {
            let mut rng = SimRng::new(seed);
            // Twelve still moments of 0.5 s at 200 Hz, 1.1 counts rms: 0.08 counts each.
            // Jitter of 0.15 and 0.3 rad per axis: each side is up within 60° at least once
            // (with 0.5 rad the first set could miss an axis, which the fit rightly refuses).
            let mut ups = six_faces(&mut rng, 0.15);
            ups.extend(six_faces(&mut rng, 0.3));
            let fit = fit(&means(&o, &e, &ups, 0.08, &mut rng), LSB, G)
                .map_err(|err| TestCaseError::fail(err.to_string()))?;
            prop_assert!((fit.offset_counts - o).amax() < 0.5, "{} vs {o}", fit.offset_counts);
            let want = e.map(|x| 1.0 / (1.0 + x));
            prop_assert!((fit.scale - want).amax() < 0.002, "{} vs {want}", fit.scale);
            prop_assert!(fit.residual_pct < 0.05);
        }

        #[test]
        fn still_moments_in_one_hemisphere_are_refused((o, e) in unit_errors(), seed in 0u64..1000) {
            let mut rng = SimRng::new(seed);
            // Each side up but the back: z never points down.
            let mut ups = six_faces(&mut rng, 0.1);
            ups.retain(|u| u.z > -0.5);
            ups.extend((0..6).map(|_| {
                let u = rng.normal3(1.0).normalize();
                Vector3::new(u.x, u.y, u.z.abs() + 0.05).normalize()
            }));
            let result = fit(&means(&o, &e, &ups, 0.08, &mut rng), LSB, G);
            prop_assert!(
                matches!(result, Err(AccelFitError::AxisNeverUp { axis: "−z", .. })),
                "{result:?}"
            );
        }
    }

    #[test]
    fn five_orientations_are_not_enough() {
        let mut rng = SimRng::new(1);
        let mut ups = six_faces(&mut rng, 0.0);
        ups.pop();
        // The same five twice are still five.
        ups.extend(ups.clone());
        let err = fit(
            &means(&Vector3::zeros(), &Vector3::zeros(), &ups, 0.0, &mut rng),
            LSB,
            G,
        )
        .unwrap_err();
        assert_eq!(
            err,
            AccelFitError::TooFewOrientations {
                distinct: 5,
                need: 6
            }
        );
        assert!(err.to_string().contains("each side up in turn"), "{err}");
    }

    #[test]
    fn a_moving_board_is_refused() {
        let mut rng = SimRng::new(2);
        let mut ups = six_faces(&mut rng, 0.1);
        ups.extend(six_faces(&mut rng, 0.3));
        let mut m = means(&Vector3::zeros(), &Vector3::zeros(), &ups, 0.0, &mut rng);
        // Two of the "still" moments were a hand accelerating at about 0.5 m/s².
        m[0] *= 1.05;
        m[9] *= 0.95;
        let result = fit(&m, LSB, G);
        assert!(
            matches!(result, Err(AccelFitError::Residual { .. })),
            "{result:?}"
        );
    }

    #[test]
    fn still_periods_are_found_in_a_stream_and_motion_is_not() {
        let mut rng = SimRng::new(3);
        let rate = 200.0;
        let mut accel = Vec::new();
        let mut gyro = Vec::new();
        // 1 s still (z up), 1 s turning at 60 °/s about x, 1 s still.
        for i in 0..600 {
            let t = f64::from(i) / rate;
            let angle = (t - 1.0).clamp(0.0, 1.0) * 60_f64.to_radians();
            let moving = (1.0..2.0).contains(&t);
            let up = Vector3::new(0.0, angle.sin(), angle.cos());
            accel.push(up * (G / LSB) + rng.normal3(1.1));
            let rate_rad_s = if moving { 60_f64.to_radians() } else { 0.0 };
            gyro.push(
                Vector3::new(rate_rad_s, 0.0, 0.0) + rng.normal3(0.006) + Vector3::repeat(0.05),
            );
        }
        let periods = still_periods(&accel, &gyro, rate, LSB, &StillLimits::default()).unwrap();
        assert_eq!(periods.len(), 2, "{periods:?}");
        assert!(
            periods[0].samples.start == 0 && periods[0].samples.end <= 201,
            "{periods:?}"
        );
        assert!(
            periods[1].samples.start >= 399 && periods[1].samples.end == 600,
            "{periods:?}"
        );
        assert!((periods[0].mean_counts.z - G / LSB).abs() < 0.5);
        let mismatch = still_periods(&accel, &gyro[1..], rate, LSB, &StillLimits::default());
        assert_eq!(
            mismatch,
            Err(AccelFitError::LengthMismatch {
                accel: 600,
                gyro: 599
            })
        );
    }
}
