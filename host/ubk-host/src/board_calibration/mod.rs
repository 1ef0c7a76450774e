//! Fitting a board's own sensor calibration on the host, from raw counts.
//!
//! The boards' largest remaining error is their sensors' calibration: the magnetometer's
//! hard and soft iron and the accelerometer's offsets bend each board's heading by degrees,
//! and a pose calibration cannot tell that from the mount. These fits take the raw counts a
//! board streams while a person tumbles it (or holds it still) and return the parameters the
//! board applies, in its own counts:
//!
//! - [`mag`]: hard-iron offset and symmetric soft-iron matrix, `M·(counts − offset)`, from a
//!   slow tumble (an ellipsoid fit), with its coverage and residual checked.
//! - [`accel`]: per-axis offset and scale, `(counts − offset)·scale`, from still moments in
//!   at least six orientations.
//! - [`gyro`]: the zero rate in fractional counts, from a still period.
//!
//! Every fit refuses poor data with a reason a person can act on ("turn the board upside
//! down", "a magnetic disturbance nearby?") instead of returning a calibration that would make
//! things worse. The module is pure math: no I/O, no clock, no protocol types.

pub mod accel;
pub mod from_raw;
pub mod gyro;
pub mod mag;
pub mod on_port;
#[cfg(feature = "simulator")]
pub mod simulated;
pub mod tumble_run;

use nalgebra::Vector3;

/// Index of the first sample that is not finite, if any.
fn first_non_finite(samples: &[Vector3<f64>]) -> Option<usize> {
    samples
        .iter()
        .position(|s| !s.iter().all(|v| v.is_finite()))
}

/// Mean and per-axis standard deviation of `samples` (zeros for none).
fn mean_and_sd(samples: &[Vector3<f64>]) -> (Vector3<f64>, Vector3<f64>) {
    if samples.is_empty() {
        return (Vector3::zeros(), Vector3::zeros());
    }
    let n = samples.len() as f64;
    let mean = samples.iter().sum::<Vector3<f64>>() / n;
    let var = samples
        .iter()
        .map(|s| (s - mean).component_mul(&(s - mean)))
        .sum::<Vector3<f64>>()
        / n;
    (mean, var.map(f64::sqrt))
}
