//! The gyro's zero rate, in fractional ADC counts, from a still period.
//!
//! The board subtracts a zero rate from its raw ADC counts; a whole count of the LPY5150AL
//! through the 12-bit ADC is about 1.2 °/s, so rounding the zero to whole counts leaves up
//! to 0.6 °/s of bias. The mean over a still period resolves a fraction of a count: the
//! sensor's own noise (a few tenths of a count) dithers the quantization. A board turning
//! at a steady rate looks the same to the gyro alone, so the period must be still: the
//! readings' spread is checked, and the caller should take the period from a moment the
//! accelerometer also shows still ([`super::accel::still_periods`]).

use super::{first_non_finite, mean_and_sd};
use nalgebra::Vector3;

/// What a still period must show.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroStillLimits {
    /// Fewest samples (0.5 s at 200 Hz).
    pub min_samples: usize,
    /// Largest standard deviation of any axis, counts (a still LPY5150AL shows about 0.4).
    pub max_sd_counts: f64,
    /// Largest difference between the first and second half's means, counts (a start or
    /// stop of a slow turn).
    pub max_drift_counts: f64,
}

impl Default for GyroStillLimits {
    fn default() -> Self {
        Self {
            min_samples: 100,
            max_sd_counts: 1.0,
            max_drift_counts: 0.5,
        }
    }
}

/// A measured zero rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GyroZeroRate {
    /// The zero rate per axis, fractional ADC counts.
    pub zero_counts: Vector3<f64>,
    /// The readings' standard deviation per axis, counts.
    pub sd_counts: Vector3<f64>,
    /// Samples averaged.
    pub samples: usize,
}

/// Why no zero rate came out, each with what to do.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GyroFitError {
    /// Too short a period.
    #[error("too few samples: {got} gyro readings, need {need}; hold the board still for a second")]
    TooFewSamples {
        /// Samples given.
        got: usize,
        /// Samples needed.
        need: usize,
    },
    /// A sample is NaN or infinite.
    #[error("gyro reading {index} is not a number: the recording is damaged; record it again")]
    NotFinite {
        /// Index of the first bad sample.
        index: usize,
    },
    /// The readings vary more than a still board's.
    #[error(
        "not still: gyro {axis} varied by {sd_counts:.2} counts rms (limit {limit:.2}); put the board down and keep it still"
    )]
    Moving {
        /// The worst axis.
        axis: char,
        /// Its standard deviation, counts.
        sd_counts: f64,
        /// The limit, counts.
        limit: f64,
    },
    /// The mean moved between the period's halves.
    #[error(
        "not still: gyro {axis} drifted by {drift_counts:.2} counts between the halves (limit {limit:.2}); the board started or stopped turning; keep it still"
    )]
    Drifting {
        /// The worst axis.
        axis: char,
        /// The drift, counts.
        drift_counts: f64,
        /// The limit, counts.
        limit: f64,
    },
}

/// The zero rate from raw gyro counts of a still period, with the default limits.
pub fn fit(gyro_counts: &[Vector3<f64>]) -> Result<GyroZeroRate, GyroFitError> {
    fit_with(gyro_counts, &GyroStillLimits::default())
}

/// The zero rate from raw gyro counts of a still period, refused unless still within
/// `limits`.
pub fn fit_with(
    gyro_counts: &[Vector3<f64>],
    limits: &GyroStillLimits,
) -> Result<GyroZeroRate, GyroFitError> {
    let need = limits.min_samples.max(2);
    if gyro_counts.len() < need {
        return Err(GyroFitError::TooFewSamples {
            got: gyro_counts.len(),
            need,
        });
    }
    if let Some(index) = first_non_finite(gyro_counts) {
        return Err(GyroFitError::NotFinite { index });
    }
    const AXES: [char; 3] = ['x', 'y', 'z'];
    let (zero_counts, sd_counts) = mean_and_sd(gyro_counts);
    let worst = sd_counts.imax();
    if sd_counts[worst] > limits.max_sd_counts {
        return Err(GyroFitError::Moving {
            axis: AXES[worst],
            sd_counts: sd_counts[worst],
            limit: limits.max_sd_counts,
        });
    }
    let half = gyro_counts.len() / 2;
    let (first, _) = mean_and_sd(&gyro_counts[..half]);
    let (second, _) = mean_and_sd(&gyro_counts[half..]);
    let drift = (second - first).abs();
    let worst = drift.imax();
    if drift[worst] > limits.max_drift_counts {
        return Err(GyroFitError::Drifting {
            axis: AXES[worst],
            drift_counts: drift[worst],
            limit: limits.max_drift_counts,
        });
    }
    Ok(GyroZeroRate {
        zero_counts,
        sd_counts,
        samples: gyro_counts.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use ubk_sim::rng::SimRng;
    use ubk_sim::sensors::{ErrorLevel, Lpy5150al};

    fn counts(c: [u16; 3]) -> Vector3<f64> {
        Vector3::new(f64::from(c[0]), f64::from(c[1]), f64::from(c[2]))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]

        #[test]
        fn a_still_period_gives_the_zero_rate_to_a_fraction_of_a_count(
            zero in prop::array::uniform3(1400.0..1650.0_f64),
            seed in 0u64..1000,
        ) {
            let mut rng = SimRng::new(seed);
            let zero = Vector3::from(zero);
            // Two seconds at 200 Hz; noise of half a count dithers the rounding.
            let samples: Vec<_> = (0..400).map(|_| (zero + rng.normal3(0.5)).map(f64::round)).collect();
            let fit = fit(&samples).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((fit.zero_counts - zero).amax() < 0.12, "{} vs {zero}", fit.zero_counts);
        }
    }

    #[test]
    fn a_simulated_gyro_at_rest_gives_its_zero_rate_within_a_tenth_of_a_count() {
        for seed in 0..8 {
            let mut gyro = Lpy5150al::new(ErrorLevel::Uncalibrated, SimRng::new(seed));
            let bias = gyro.errors.bias;
            let lsb = Lpy5150al::lsb_rad_s();
            let zero_volts_counts = Lpy5150al::ZERO_RATE_VOLTS / Lpy5150al::ADC_REF_VOLTS
                * (Lpy5150al::ADC_MAX_COUNT as f64 + 1.0);
            let truth = Vector3::repeat(zero_volts_counts) + bias / lsb;
            let samples: Vec<_> = (0..600)
                .map(|_| counts(gyro.sample_counts(Vector3::zeros())))
                .collect();
            let fit = fit(&samples).unwrap();
            assert!(
                (fit.zero_counts - truth).amax() < 0.1,
                "seed {seed}: {} vs {truth}",
                fit.zero_counts
            );
        }
    }

    #[test]
    fn a_moving_board_is_refused() {
        let mut rng = SimRng::new(4);
        let zero = Vector3::new(1525.3, 1530.8, 1519.5);
        // Waving about: ±5 counts on y.
        let waving: Vec<_> = (0..400)
            .map(|i| {
                zero + Vector3::new(0.0, 5.0 * (f64::from(i) * 0.1).sin(), 0.0) + rng.normal3(0.4)
            })
            .collect();
        let err = fit(&waving).unwrap_err();
        assert!(
            matches!(err, GyroFitError::Moving { axis: 'y', .. }),
            "{err:?}"
        );
        assert!(err.to_string().starts_with("not still"), "{err}");
        // Starting a slow turn half way: 0.8 counts (~1 °/s) on z from then on.
        let starting: Vec<_> = (0..400)
            .map(|i| {
                zero + Vector3::new(0.0, 0.0, if i < 200 { 0.0 } else { 0.8 }) + rng.normal3(0.4)
            })
            .collect();
        assert!(matches!(
            fit(&starting),
            Err(GyroFitError::Drifting { axis: 'z', .. })
        ));
        assert_eq!(
            fit(&waving[..50]),
            Err(GyroFitError::TooFewSamples { got: 50, need: 100 })
        );
    }
}
