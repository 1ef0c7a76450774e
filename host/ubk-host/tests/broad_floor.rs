//! Accuracy floor of the orientation filter on the real BROAD trials.
//!
//! Reads `<repo>/../shared/data/broad` (never copied into the repository) and checks that
//! the default filter, with the magnetometer lag measured from the trials' IMU readings as
//! `ubk eval fusion` does, keeps the mean errors below floors that leave margin to the
//! figures that command prints (9D total 2.10°, 6D inclination 0.77° when written): the
//! issue's 2.30° for the total, and 0.80° for the 6D inclination (VQF: 2.58° and 0.77°).

use std::path::PathBuf;

use ubk_core::fusion::FusionConfig;
use ubk_host::broad;

/// Mean 9D total error must stay below this (degrees).
const FLOOR_TOTAL_DEG_9D: f64 = 2.30;
/// Mean 6D inclination error must stay below this (degrees).
const FLOOR_INCLINATION_DEG_6D: f64 = 0.80;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/broad")
}

#[test]
fn default_filter_beats_floor_on_broad() {
    let dir = data_dir();
    let paths = match broad::trial_paths(&dir) {
        Ok(p) if !p.is_empty() => p,
        Ok(_) => panic!("no BROAD trials (*.csv.gz) in {}", dir.display()),
        Err(e) => panic!(
            "BROAD data missing: {e}. The test reads the shared trials from {} \
             (the repository's sibling `shared/data/broad`).",
            dir.display()
        ),
    };
    let trials: Vec<broad::BroadTrial> = paths
        .iter()
        .map(|p| match broad::read_trial(p) {
            Ok(t) => t,
            Err(e) => panic!("{e}"),
        })
        .collect();
    let lags = match broad::estimate_lags_pooled(&trials) {
        Ok((pooled, _)) => pooled,
        Err(e) => panic!("{e}"),
    };
    let mag_lag_secs = match lags.mag_lag_secs {
        Some(l) => l,
        None => panic!("no magnetometer lag estimate"),
    };
    // The magnetometer of BROAD's hardware lags its gyro by about three samples.
    assert!(
        (0.008..0.013).contains(&mag_lag_secs),
        "magnetometer lag {mag_lag_secs} s"
    );
    let config = FusionConfig {
        mag_lag_secs: mag_lag_secs as f32,
        ..FusionConfig::default()
    };
    // Two workers: the trials are independent.
    let (a, b) = trials.split_at(trials.len() / 2);
    let score_all = |part: &[broad::BroadTrial]| -> Vec<broad::TrialScore> {
        part.iter()
            .map(|trial| match broad::score_trial(trial, config) {
                Ok(s) => s,
                Err(e) => panic!("{e}"),
            })
            .collect()
    };
    let scores = std::thread::scope(|s| {
        let h = s.spawn(|| score_all(b));
        let mut first = score_all(a);
        match h.join() {
            Ok(second) => first.extend(second),
            Err(_) => panic!("worker panicked"),
        }
        first
    });
    let n = scores.len() as f64;
    let total = scores.iter().map(|s| s.errors_9d.total_deg).sum::<f64>() / n;
    let incl_6d = scores
        .iter()
        .map(|s| s.errors_6d.inclination_deg)
        .sum::<f64>()
        / n;
    assert!(scores.iter().all(|s| s.errors_9d.total_deg.is_finite()));
    assert!(
        total < FLOOR_TOTAL_DEG_9D,
        "mean 9D total error {total:.3}° over {} trials (floor {FLOOR_TOTAL_DEG_9D}°)",
        scores.len()
    );
    assert!(
        incl_6d < FLOOR_INCLINATION_DEG_6D,
        "mean 6D inclination error {incl_6d:.3}° (floor {FLOOR_INCLINATION_DEG_6D}°)"
    );
}
