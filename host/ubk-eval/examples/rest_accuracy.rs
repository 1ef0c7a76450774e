//! The fusion's orientation error with its rest flag set and clear, over the BROAD trials:
//! the measurement behind the confidence's rest factor (`ubk_host::confidence`).
//!
//! ```text
//! cargo run --release -p ubk-eval --example rest_accuracy [BROAD_DIR]
//! ```
//!
//! Per sample after the first 10 s of each trial (the filter's start-up is scored
//! elsewhere), the 9D estimate's total error against the optical reference, pooled over
//! the 24 trials into RMS figures: with the filter's rest flag set, with it clear, and the
//! ratio of the two.

use std::path::PathBuf;
use ubk_core::fusion::{Fusion, FusionConfig};
use ubk_eval::broad::{read_trial, sample_errors, trial_paths};

/// Samples before this time are left out, seconds.
const SETTLE_SECS: f64 = 10.0;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = std::env::args()
        .nth(1)
        .map_or_else(|| PathBuf::from("../shared/data/broad"), PathBuf::from);
    // (sum of squares, count) with rest set, with rest clear.
    let mut rest = (0.0f64, 0usize);
    let mut moving = (0.0f64, 0usize);
    for path in trial_paths(&dir)? {
        let trial = read_trial(&path)?;
        let mut fusion = Fusion::new(FusionConfig::default(), trial.sample_period_secs as f32)?;
        let mut trial_rest = (0.0f64, 0usize);
        let mut trial_moving = (0.0f64, 0usize);
        for s in &trial.samples {
            // A rejected update leaves the estimate as it was: scored as it is.
            let _ = fusion.update_imu(s.gyro_rad_s, s.accel_m_s2);
            let _ = fusion.update_mag(s.mag_ut);
            if s.t_secs < SETTLE_SECS {
                continue;
            }
            let q = fusion.world_from_sensor();
            let estimate = [q.w, q.x, q.y, q.z].map(f64::from);
            let (total, _, _) = sample_errors(&estimate, &s.truth_wxyz);
            if !total.is_finite() {
                continue;
            }
            let bin = if fusion.flags().rest {
                &mut trial_rest
            } else {
                &mut trial_moving
            };
            bin.0 += total * total;
            bin.1 += 1;
        }
        let rms = |b: (f64, usize)| (b.0 / b.1.max(1) as f64).sqrt().to_degrees();
        println!(
            "{:<40} rest {:>6.2}° ({:>6} samples)  moving {:>6.2}° ({:>6} samples)",
            trial.name,
            rms(trial_rest),
            trial_rest.1,
            rms(trial_moving),
            trial_moving.1
        );
        rest.0 += trial_rest.0;
        rest.1 += trial_rest.1;
        moving.0 += trial_moving.0;
        moving.1 += trial_moving.1;
    }
    let rms = |b: (f64, usize)| (b.0 / b.1.max(1) as f64).sqrt().to_degrees();
    println!(
        "pooled: rest {:.3}° over {} samples, moving {:.3}° over {} samples, rest/moving {:.3}",
        rms(rest),
        rest.1,
        rms(moving),
        moving.1,
        rms(rest) / rms(moving)
    );
    Ok(())
}
