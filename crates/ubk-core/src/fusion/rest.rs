//! Rest detection: the sensor is still when gyro and accelerometer stay close to their
//! low-pass values (and the rotation rate is small) for long enough.
//!
//! Runs at the decimated correction rate on window means, which are already less noisy than
//! single samples; at rest the low-passed gyro is the bias measurement.

use super::quat::V3;

/// State of the rest detector.
#[derive(Debug, Clone, Copy)]
pub(crate) struct RestDetector {
    /// Low-passed gyro (rad/s): at rest, the bias.
    pub gyro_lp: V3,
    /// Low-passed accelerometer in the sensor frame (m/s²).
    accel_lp: V3,
    /// Seconds the rest conditions have held without interruption.
    still_secs: f32,
    /// False until the filters have seen their first window.
    primed: bool,
}

impl RestDetector {
    pub const fn new() -> Self {
        Self {
            gyro_lp: [0.0; 3],
            accel_lp: [0.0; 3],
            still_secs: 0.0,
            primed: false,
        }
    }

    /// Feeds one window mean; `k` is the low-pass gain per window, `window_secs` its length.
    /// Returns true while the sensor counts as at rest.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        gyro: &V3,
        accel: &V3,
        k: f32,
        window_secs: f32,
        gyro_th_sq: f32,
        accel_th_sq: f32,
        min_secs: f32,
    ) -> bool {
        if !self.primed {
            self.gyro_lp = *gyro;
            self.accel_lp = *accel;
            self.primed = true;
        }
        let mut gyro_dev = 0.0;
        let mut accel_dev = 0.0;
        let mut gyro_lp_sq = 0.0;
        for i in 0..3 {
            self.gyro_lp[i] += k * (gyro[i] - self.gyro_lp[i]);
            self.accel_lp[i] += k * (accel[i] - self.accel_lp[i]);
            let dg = gyro[i] - self.gyro_lp[i];
            let da = accel[i] - self.accel_lp[i];
            gyro_dev += dg * dg;
            accel_dev += da * da;
            gyro_lp_sq += self.gyro_lp[i] * self.gyro_lp[i];
        }
        if gyro_dev < gyro_th_sq && accel_dev < accel_th_sq && gyro_lp_sq < gyro_th_sq {
            self.still_secs += window_secs;
        } else {
            self.still_secs = 0.0;
        }
        self.still_secs >= min_secs
    }
}
