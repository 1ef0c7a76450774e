//! The BROAD dataset (Laidig et al., "BROAD — A Benchmark for Robust Inertial Orientation
//! Estimation", 2021): reader for its gzip CSV trials, its error metric, and a runner that
//! scores [`ubk_core::fusion`] on a trial.
//!
//! # Format
//!
//! One gzip CSV per trial, named `<trial>.csv.gz`, with a header line and the columns
//! `t_s, gyr_x..z (rad/s), acc_x..z (m/s²), mag_x..z (µT), opt_w..opt_z, movement`:
//! IMU readings, the optical ground truth `world_from_sensor` (ENU, scalar first, NaN where the
//! markers were lost) and 1 during the motion phases that are scored.
//!
//! # Metric
//!
//! As in BROAD's `broad_utils.calculateRMSE`: the error quaternion in the world frame
//! `e = q_est ⊗ q_truth⁻¹`; total error `2 acos |e_w|`, heading error `2 atan |e_z / e_w|`,
//! inclination error `2 acos sqrt(e_w² + e_z²)`; each the RMS over the motion samples, in
//! degrees, skipping samples without ground truth. No heading offset is removed: the ground
//! truth is already expressed in the magnetometer's ENU frame. The 6D inclination error does
//! not depend on heading, so the 6D estimate's arbitrary heading does not matter.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};

use ubk_core::fusion::lag::{SensorLagEstimator, SensorLags};
use ubk_core::fusion::scale::{self, GyroScale, GyroScaleEstimator};
use ubk_core::fusion::{Fusion, FusionConfig, FusionError, FusionQuat};
use ubk_host::imu_csv::{ImuCsvError, ImuLog};

/// Errors reading or scoring a BROAD trial.
#[derive(Debug, thiserror::Error)]
pub enum BroadError {
    /// The file or folder could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A line did not have the expected columns.
    #[error("{path}, line {line}: {what}")]
    Format {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What was wrong.
        what: &'static str,
    },
    /// The trial has fewer than two samples or no motion sample with ground truth.
    #[error("{path}: {what}")]
    Empty {
        /// The file.
        path: PathBuf,
        /// What was missing.
        what: &'static str,
    },
    /// The filter refused its configuration.
    #[error("fusion: {0}")]
    Fusion(#[from] FusionError),
}

/// One sample of a trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BroadSample {
    /// Time since the start of the trial (s).
    pub t_secs: f64,
    /// Gyroscope, sensor frame (rad/s).
    pub gyro_rad_s: [f32; 3],
    /// Accelerometer, sensor frame (m/s²).
    pub accel_m_s2: [f32; 3],
    /// Magnetometer, sensor frame (µT).
    pub mag_ut: [f32; 3],
    /// Optical ground truth `world_from_sensor` as `[w, x, y, z]` (NaN where missing).
    pub truth_wxyz: [f64; 4],
    /// The sample belongs to a motion phase (the scored part).
    pub moving: bool,
}

/// One trial, loaded in full.
#[derive(Debug, Clone, PartialEq)]
pub struct BroadTrial {
    /// Trial name (the file name without `.csv.gz`).
    pub name: String,
    /// Sample period (s), from the time column.
    pub sample_period_secs: f64,
    /// The samples in time order.
    pub samples: Vec<BroadSample>,
}

/// RMS orientation errors over the motion phases (degrees).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct OrientationErrors {
    /// Total rotation angle of the error.
    pub total_deg: f64,
    /// Heading part (rotation about world z).
    pub heading_deg: f64,
    /// Inclination part (rotation about a horizontal axis).
    pub inclination_deg: f64,
}

/// The scores of one trial, 9D and 6D.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialScore {
    /// Trial name.
    pub name: String,
    /// Errors of the 9D (magnetometer) estimate.
    pub errors_9d: OrientationErrors,
    /// Errors of the 6D estimate (only the inclination is meaningful).
    pub errors_6d: OrientationErrors,
    /// Samples the filter rejected (9D run).
    pub rejected_samples: usize,
}

/// The trial files (`*.csv.gz`) in `dir`, sorted by name.
pub fn trial_paths(dir: &Path) -> Result<Vec<PathBuf>, BroadError> {
    let io = |source| BroadError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        if path
            .file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.ends_with(".csv.gz"))
        {
            paths.push(path);
        }
    }
    paths.sort();
    Ok(paths)
}

/// Reads one trial file.
pub fn read_trial(path: &Path) -> Result<BroadTrial, BroadError> {
    let file = std::fs::File::open(path).map_err(|source| BroadError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let reader = BufReader::new(flate2::read::GzDecoder::new(file));
    let name = path
        .file_name()
        .and_then(|n| n.to_str())
        .map(|n| n.trim_end_matches(".csv.gz").to_owned())
        .unwrap_or_default();
    let format = |line, what| BroadError::Format {
        path: path.to_path_buf(),
        line,
        what,
    };
    let mut samples = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let line = line.map_err(|source| BroadError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        if i == 0 {
            if !line.starts_with("t_s,") {
                return Err(format(1, "missing header `t_s,...`"));
            }
            continue;
        }
        if line.trim().is_empty() {
            continue;
        }
        let mut v = [0.0f64; 15];
        let mut n = 0;
        for field in line.split(',') {
            if n == v.len() {
                return Err(format(i + 1, "more than 15 columns"));
            }
            v[n] = parse_field(field.trim()).ok_or_else(|| format(i + 1, "not a number"))?;
            n += 1;
        }
        if n != v.len() {
            return Err(format(i + 1, "fewer than 15 columns"));
        }
        let f = |k: usize| v[k] as f32;
        samples.push(BroadSample {
            t_secs: v[0],
            gyro_rad_s: [f(1), f(2), f(3)],
            accel_m_s2: [f(4), f(5), f(6)],
            mag_ut: [f(7), f(8), f(9)],
            truth_wxyz: [v[10], v[11], v[12], v[13]],
            moving: v[14] > 0.5,
        });
    }
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return Err(BroadError::Empty {
            path: path.to_path_buf(),
            what: "no samples",
        });
    };
    let span = last.t_secs - first.t_secs;
    if samples.len() < 2 || span.is_nan() || span <= 0.0 {
        return Err(BroadError::Empty {
            path: path.to_path_buf(),
            what: "fewer than two samples or no time span",
        });
    }
    let sample_period_secs = span / (samples.len() - 1) as f64;
    Ok(BroadTrial {
        name,
        sample_period_secs,
        samples,
    })
}

/// An IMU CSV log ([`ubk_host::imu_csv`]) as a BROAD trial (for `ubk eval fusion` on CSV
/// files); refused unless it has the magnetometer, the optical reference and the `movement`
/// columns.
pub fn trial_from_imu_log(log: ImuLog) -> Result<BroadTrial, ImuCsvError> {
    if !(log.has_mag && log.has_reference) {
        return Err(ImuCsvError::Unusable {
            path: log.path,
            what: "a BROAD trial needs the columns mag_x..z, opt_w..z and movement".into(),
        });
    }
    let samples = log
        .samples
        .iter()
        .map(|s| BroadSample {
            t_secs: s.t_secs,
            gyro_rad_s: s.gyro_rad_s,
            accel_m_s2: s.accel_m_s2,
            mag_ut: s.mag_ut.unwrap_or([f32::NAN; 3]),
            truth_wxyz: s.truth_wxyz,
            moving: s.moving,
        })
        .collect();
    Ok(BroadTrial {
        name: log.name,
        sample_period_secs: log.sample_period_secs,
        samples,
    })
}

/// Parses a CSV number; empty fields and `nan` (any case) are NaN.
fn parse_field(s: &str) -> Option<f64> {
    if s.is_empty() || s.eq_ignore_ascii_case("nan") {
        return Some(f64::NAN);
    }
    s.parse().ok()
}

/// Hamilton product of two `[w, x, y, z]` quaternions.
fn quat_mul(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

fn normalized(q: &[f64; 4]) -> [f64; 4] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// Per-sample errors (rad) of `estimate` against `truth`, both `world_from_sensor`
/// `[w, x, y, z]`: `(total, heading, inclination)`, NaN if the truth is missing.
pub fn sample_errors(estimate: &[f64; 4], truth: &[f64; 4]) -> (f64, f64, f64) {
    let q = normalized(estimate);
    let t = normalized(truth);
    let e = normalized(&quat_mul(&q, &[t[0], -t[1], -t[2], -t[3]]));
    let total = 2.0 * e[0].abs().clamp(0.0, 1.0).acos();
    let heading = 2.0 * e[3].abs().atan2(e[0].abs());
    let inclination = 2.0 * (e[0] * e[0] + e[3] * e[3]).sqrt().clamp(0.0, 1.0).acos();
    (total, heading, inclination)
}

/// BROAD's RMS errors of `estimates` over the samples of `trial` in motion (degrees).
///
/// `estimates[i]` belongs to `trial.samples[i]`; extra entries on either side are ignored.
pub fn orientation_errors(trial: &BroadTrial, estimates: &[[f64; 4]]) -> OrientationErrors {
    let mut sum = [0.0f64; 3];
    let mut count = 0usize;
    for (s, q) in trial.samples.iter().zip(estimates) {
        if !s.moving {
            continue;
        }
        let (t, h, i) = sample_errors(q, &s.truth_wxyz);
        if t.is_nan() || h.is_nan() || i.is_nan() {
            continue;
        }
        sum[0] += t * t;
        sum[1] += h * h;
        sum[2] += i * i;
        count += 1;
    }
    if count == 0 {
        return OrientationErrors {
            total_deg: f64::NAN,
            heading_deg: f64::NAN,
            inclination_deg: f64::NAN,
        };
    }
    let rms = |s: f64| (s / count as f64).sqrt().to_degrees();
    OrientationErrors {
        total_deg: rms(sum[0]),
        heading_deg: rms(sum[1]),
        inclination_deg: rms(sum[2]),
    }
}

fn wxyz(q: FusionQuat) -> [f64; 4] {
    [
        f64::from(q.w),
        f64::from(q.x),
        f64::from(q.y),
        f64::from(q.z),
    ]
}

/// The filter's outputs over a trial, one entry per sample.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FusionRun {
    /// 9D `world_from_sensor` `[w, x, y, z]` after each sample.
    pub estimates_9d: Vec<[f64; 4]>,
    /// 6D `world_from_sensor` `[w, x, y, z]` after each sample.
    pub estimates_6d: Vec<[f64; 4]>,
    /// Updates the filter rejected (IMU and magnetometer counted separately).
    pub rejected_samples: usize,
}

/// Runs the filter over `trial`, the magnetometer at every sample as recorded.
pub fn run_fusion(trial: &BroadTrial, config: FusionConfig) -> Result<FusionRun, BroadError> {
    let mut fusion = Fusion::new(config, trial.sample_period_secs as f32)?;
    let mut run = FusionRun {
        estimates_9d: Vec::with_capacity(trial.samples.len()),
        estimates_6d: Vec::with_capacity(trial.samples.len()),
        rejected_samples: 0,
    };
    for s in &trial.samples {
        if fusion.update_imu(s.gyro_rad_s, s.accel_m_s2).is_err() {
            run.rejected_samples += 1;
        }
        if fusion.update_mag(s.mag_ut).is_err() {
            run.rejected_samples += 1;
        }
        run.estimates_9d.push(wxyz(fusion.world_from_sensor()));
        run.estimates_6d.push(wxyz(fusion.world_from_sensor_6d()));
    }
    Ok(run)
}

/// The sensors' lags behind the gyro estimated from `trial`'s IMU readings alone (the
/// optical reference is not read): see [`ubk_core::fusion::lag`].
pub fn estimate_lags(trial: &BroadTrial) -> Result<SensorLagEstimator, BroadError> {
    let mut estimator = SensorLagEstimator::new(trial.sample_period_secs)?;
    for s in &trial.samples {
        estimator.push(s.gyro_rad_s, s.accel_m_s2, Some(s.mag_ut));
    }
    Ok(estimator)
}

/// The lags of the one kind of hardware that recorded `trials`: the sums of every trial
/// pooled into one estimate, and each trial's own estimate (in order).
pub fn estimate_lags_pooled(
    trials: &[BroadTrial],
) -> Result<(SensorLags, Vec<SensorLags>), BroadError> {
    let mut per_trial = Vec::with_capacity(trials.len());
    let mut pooled: Option<SensorLagEstimator> = None;
    for trial in trials {
        let estimator = estimate_lags(trial)?;
        per_trial.push(estimator.estimate());
        match &mut pooled {
            Some(p) => p.merge(&estimator),
            None => pooled = Some(estimator),
        }
    }
    let lags = match pooled {
        Some(p) => p.estimate(),
        None => SensorLags {
            accel_lag_secs: None,
            mag_lag_secs: None,
            accel_samples: 0,
            mag_samples: 0,
        },
    };
    Ok((lags, per_trial))
}

/// The scale corrections of the one gyroscope that recorded `trials`, estimated from their
/// IMU readings alone (the optical reference is not read) with the filter configured by
/// `config`: see [`ubk_core::fusion::scale`]. Each trial keeps its own residual bias; the
/// scale is pooled. Also each trial's own estimate (in order; `None` where a trial alone
/// does not turn enough about some axis to estimate it within the estimator's bound).
pub fn estimate_gyro_scale(
    trials: &[BroadTrial],
    config: FusionConfig,
) -> Result<(Option<GyroScale>, Vec<Option<GyroScale>>), BroadError> {
    let mut per_trial = Vec::with_capacity(trials.len());
    let mut pooled: Option<GyroScaleEstimator> = None;
    for trial in trials {
        let mut estimator = GyroScaleEstimator::new(config, trial.sample_period_secs as f32)?;
        for s in &trial.samples {
            estimator.push(s.gyro_rad_s, s.accel_m_s2);
        }
        per_trial.push(estimator.estimate());
        match &mut pooled {
            Some(p) => p.merge(&estimator),
            None => pooled = Some(estimator),
        }
    }
    Ok((pooled.and_then(|p| p.estimate()), per_trial))
}

/// `trial` with every gyro reading multiplied by `1 + correction` per axis.
pub fn with_gyro_scale(trial: &BroadTrial, correction: &[f64; 3]) -> BroadTrial {
    let mut out = trial.clone();
    for s in &mut out.samples {
        s.gyro_rad_s = scale::apply_scale(s.gyro_rad_s, correction);
    }
    out
}

/// Runs the filter over `trial` and scores it with BROAD's metric.
pub fn score_trial(trial: &BroadTrial, config: FusionConfig) -> Result<TrialScore, BroadError> {
    let run = run_fusion(trial, config)?;
    Ok(TrialScore {
        name: trial.name.clone(),
        errors_9d: orientation_errors(trial, &run.estimates_9d),
        errors_6d: orientation_errors(trial, &run.estimates_6d),
        rejected_samples: run.rejected_samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn imu_log(has_mag: bool, has_reference: bool) -> ImuLog {
        let sample = ubk_host::imu_csv::ImuSample {
            t_secs: 0.0,
            gyro_rad_s: [0.1, 0.2, 0.3],
            accel_m_s2: [0.0, 0.0, 9.81],
            mag_ut: has_mag.then_some([20.0, 0.0, -40.0]),
            truth_wxyz: [1.0, 0.0, 0.0, 0.0],
            moving: true,
        };
        let later = ubk_host::imu_csv::ImuSample {
            t_secs: 0.01,
            ..sample
        };
        ImuLog {
            path: PathBuf::from("a.csv"),
            name: "a".into(),
            sample_period_secs: 0.01,
            has_mag,
            has_reference,
            samples: vec![sample, later],
        }
    }

    #[test]
    fn an_imu_log_with_every_column_becomes_a_trial_sample_for_sample() {
        let trial = trial_from_imu_log(imu_log(true, true)).unwrap();
        assert_eq!(trial.name, "a");
        assert_eq!(trial.sample_period_secs, 0.01);
        assert_eq!(trial.samples.len(), 2);
        let s = &trial.samples[1];
        assert_eq!(s.t_secs, 0.01);
        assert_eq!(s.gyro_rad_s, [0.1, 0.2, 0.3]);
        assert_eq!(s.mag_ut, [20.0, 0.0, -40.0]);
        assert_eq!(s.truth_wxyz, [1.0, 0.0, 0.0, 0.0]);
        assert!(s.moving);
    }

    #[test]
    fn an_imu_log_without_mag_or_reference_is_refused_naming_the_file() {
        for (mag, reference) in [(false, true), (true, false), (false, false)] {
            let e = trial_from_imu_log(imu_log(mag, reference)).unwrap_err();
            let text = e.to_string();
            assert!(text.starts_with("a.csv: "), "{text}");
            assert!(text.contains("mag_x..z, opt_w..z and movement"), "{text}");
        }
    }

    fn trial_of(truth: [f64; 4], moving: bool) -> BroadTrial {
        BroadTrial {
            name: "t".into(),
            sample_period_secs: 0.01,
            samples: vec![
                BroadSample {
                    t_secs: 0.0,
                    gyro_rad_s: [0.0; 3],
                    accel_m_s2: [0.0, 0.0, 9.81],
                    mag_ut: [0.0, 20.0, -40.0],
                    truth_wxyz: truth,
                    moving,
                };
                4
            ],
        }
    }

    #[test]
    fn heading_error_is_rotation_about_world_z() {
        let a = 10f64.to_radians();
        let truth = [1.0, 0.0, 0.0, 0.0];
        let est = [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()];
        let (t, h, i) = sample_errors(&est, &truth);
        assert!((t - a).abs() < 1e-12 && (h - a).abs() < 1e-12 && i.abs() < 1e-6);
    }

    #[test]
    fn inclination_error_ignores_heading_offset() {
        let tilt = [(0.1f64).cos(), (0.1f64).sin(), 0.0, 0.0];
        let yaw = [(0.7f64).cos(), 0.0, 0.0, (0.7f64).sin()];
        let est = quat_mul(&yaw, &tilt);
        let (_, _, i) = sample_errors(&est, &tilt);
        assert!(i.abs() < 1e-6, "{i}");
        let est2 = quat_mul(&[(0.05f64).cos(), 0.0, (0.05f64).sin(), 0.0], &tilt);
        let (t, _, i) = sample_errors(&est2, &tilt);
        assert!((i - 0.1).abs() < 1e-9 && (t - 0.1).abs() < 1e-9);
    }

    #[test]
    fn only_motion_samples_with_truth_count() {
        let rest = trial_of([1.0, 0.0, 0.0, 0.0], false);
        let e = orientation_errors(&rest, &[[0.0, 1.0, 0.0, 0.0]; 4]);
        assert!(e.total_deg.is_nan());
        let mut moving = trial_of([1.0, 0.0, 0.0, 0.0], true);
        moving.samples[0].truth_wxyz = [f64::NAN; 4];
        let e = orientation_errors(&moving, &[[1.0, 0.0, 0.0, 0.0]; 4]);
        assert!(e.total_deg.abs() < 1e-9);
    }

    #[test]
    fn parses_nan_fields() {
        assert!(parse_field("NaN").is_some_and(f64::is_nan));
        assert!(parse_field("").is_some_and(f64::is_nan));
        assert_eq!(parse_field("1.5"), Some(1.5));
        assert_eq!(parse_field("x"), None);
    }
}
