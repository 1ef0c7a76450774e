//! One board's whole sensor calibration from the raw stream of one tumble.
//!
//! The procedure the README gives users: hold the board still for two seconds, then turn it
//! slowly in every direction for twenty, pausing a moment with each side up. From that one
//! stream of [`RawSample`]s (counts as read, before any calibration):
//!
//! - the magnetometer's hard and soft iron come from every magnetometer reading
//!   ([`mag::fit`]);
//! - the accelerometer's offset and scale from the still moments ([`accel::still_periods`],
//!   [`accel::fit`]);
//! - the gyro's zero rate from the same still moments, pooled ([`gyro::fit`]). A board
//!   whose gyro never rested long enough keeps the zero it has (the gyro part is optional:
//!   the board's `CalibrateGyroBias` command measures it again at every session start).

use super::accel::{self, AccelFit, AccelFitError, StillLimits};
use super::gyro::{self, GyroFitError, GyroZeroRate};
use super::mag::{self, MagFit, MagFitError};
use nalgebra::Vector3;
use ubk_proto::si::{STANDARD_GRAVITY_M_S2, SiScales};
use ubk_proto::{RawSample, RawScales};

/// The fitted calibration of one board, in its own counts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardFit {
    /// Magnetometer hard and soft iron.
    pub mag: MagFit,
    /// Accelerometer offset and scale.
    pub accel: AccelFit,
    /// Gyro zero rate, if the still moments were long and quiet enough.
    pub gyro: Option<GyroZeroRate>,
    /// Why the gyro part was left out, if it was.
    pub gyro_skipped: Option<GyroFitError>,
    /// Seconds of stream fitted.
    pub duration_secs: f64,
}

/// Why a tumble gave no calibration.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum BoardFitError {
    /// No raw samples at all.
    #[error(
        "no raw samples arrived: is the board streaming (a firmware with the raw stream, protocol 2 or later)?"
    )]
    NoSamples,
    /// The board's hello (its scales) is unknown, or gives a zero count size.
    #[error("the board's count sizes are unknown or zero: ask it for its hello first")]
    NoScales,
    /// The stream is shorter than a tumble can be.
    #[error(
        "only {secs:.1} s of raw samples arrived; tumble the board for 20 s (is the link dropping samples?)"
    )]
    TooShort {
        /// Seconds received.
        secs: f64,
    },
    /// The magnetometer fit refused the readings.
    #[error("magnetometer: {0}")]
    Mag(MagFitError),
    /// The accelerometer fit refused the still moments.
    #[error("accelerometer: {0}")]
    Accel(AccelFitError),
}

/// The shortest stream worth fitting, seconds: a tumble is 20 s; under about 10 s a person
/// cannot cover every direction at a calm pace (the shortest motion the procedure asks for is
/// 10 s, of which a link may lose a few samples).
pub const MIN_TUMBLE_SECS: f64 = 8.0;

fn counts<T: Into<f64> + Copy>(c: [T; 3]) -> Vector3<f64> {
    Vector3::new(c[0].into(), c[1].into(), c[2].into())
}

/// Fits a board's calibration to the raw samples of one tumble streamed at `rate_hz`.
/// Magnetometer markers (`RawSample::MAG_NONE`, overflowed channels) and accelerometer
/// "no reading" zeros are left out.
pub fn fit_tumble(
    samples: &[RawSample],
    scales: &RawScales,
    rate_hz: f64,
) -> Result<BoardFit, BoardFitError> {
    if samples.is_empty() {
        return Err(BoardFitError::NoSamples);
    }
    let si = SiScales::new(scales);
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let usable = positive(f64::from(si.accel_m_s2_per_lsb))
        && positive(f64::from(si.gyro_rad_s_per_lsb))
        && positive(rate_hz);
    if !usable {
        return Err(BoardFitError::NoScales);
    }
    let duration_secs = samples.len() as f64 / rate_hz;
    if duration_secs < MIN_TUMBLE_SECS {
        return Err(BoardFitError::TooShort {
            secs: duration_secs,
        });
    }
    let mag_counts: Vec<Vector3<f64>> = samples
        .iter()
        .map(|s| s.mag)
        .filter(|m| !m.contains(&RawSample::MAG_NONE[0]))
        .map(counts)
        .collect();
    let mag = mag::fit(&mag_counts).map_err(BoardFitError::Mag)?;

    // The accelerometer reads exactly zero on every axis only when it gave no reading.
    let imu: Vec<&RawSample> = samples.iter().filter(|s| s.accel != [0; 3]).collect();
    let accel_counts: Vec<Vector3<f64>> = imu.iter().map(|s| counts(s.accel)).collect();
    let gyro_counts: Vec<Vector3<f64>> = imu.iter().map(|s| counts(s.gyro)).collect();
    let zero = f64::from(si.gyro_zero_counts);
    let gyro_lsb = f64::from(si.gyro_rad_s_per_lsb);
    let gyro_rad_s: Vec<Vector3<f64>> = gyro_counts
        .iter()
        .map(|c| (c - Vector3::repeat(zero)) * gyro_lsb)
        .collect();
    let accel_lsb = f64::from(si.accel_m_s2_per_lsb);
    let periods = accel::still_periods(
        &accel_counts,
        &gyro_rad_s,
        rate_hz,
        accel_lsb,
        &StillLimits::default(),
    )
    .map_err(BoardFitError::Accel)?;
    let means: Vec<Vector3<f64>> = periods.iter().map(|p| p.mean_counts).collect();
    let accel = accel::fit(&means, accel_lsb, f64::from(STANDARD_GRAVITY_M_S2))
        .map_err(BoardFitError::Accel)?;

    let still_gyro: Vec<Vector3<f64>> = periods
        .iter()
        .flat_map(|p| gyro_counts[p.samples.clone()].iter().copied())
        .collect();
    let (gyro, gyro_skipped) = match gyro::fit(&still_gyro) {
        Ok(g) => (Some(g), None),
        Err(e) => (None, Some(e)),
    };
    Ok(BoardFit {
        mag,
        accel,
        gyro,
        gyro_skipped,
        duration_secs,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scales() -> RawScales {
        RawScales {
            accel_ug_per_lsb: 3900,
            gyro_urad_s_per_lsb: 20_992,
            gyro_zero_counts: 1526,
            mag_counts_per_gauss: 1300,
        }
    }

    #[test]
    fn an_empty_or_short_stream_is_refused_with_its_reason() {
        assert_eq!(
            fit_tumble(&[], &scales(), 200.0),
            Err(BoardFitError::NoSamples)
        );
        let s = RawSample {
            seq: 0,
            t_micros: 0,
            accel: [0, 0, 256],
            gyro: [1526; 3],
            mag: [100, 0, -300],
        };
        let short = vec![s; 400];
        assert!(matches!(
            fit_tumble(&short, &scales(), 200.0),
            Err(BoardFitError::TooShort { .. })
        ));
        let mut zero = scales();
        zero.accel_ug_per_lsb = 0;
        assert_eq!(
            fit_tumble(&short, &zero, 200.0),
            Err(BoardFitError::NoScales)
        );
    }

    #[test]
    fn a_board_that_never_turned_is_refused_by_the_magnetometer_fit() {
        let s = RawSample {
            seq: 0,
            t_micros: 0,
            accel: [0, 0, 256],
            gyro: [1526; 3],
            mag: [100, 0, -300],
        };
        let still = vec![s; 4000];
        let e = fit_tumble(&still, &scales(), 200.0).err();
        assert!(matches!(e, Some(BoardFitError::Mag(_))), "{e:?}");
    }
}
