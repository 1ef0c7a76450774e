//! `ubk eval fusion`: scores the orientation filter on BROAD trials with BROAD's metric.
//!
//! Runs [`ubk_core::fusion`] with its default parameters (one set for every trial) in 9D and
//! 6D over every `*.csv.gz` trial in the folder, prints a per-trial table and, as the last
//! line, one JSON object with the means and the per-trial figures.
//!
//! Nothing is fitted to the optical reference: the defaults are fixed in
//! [`FusionConfig::DEFAULT`], and the one hardware-specific value, the magnetometer's lag
//! behind the gyro, is measured from the trials' own IMU readings
//! ([`ubk_core::fusion::lag`]) before any trial is scored; so are the gyro's per-axis scale
//! errors ([`ubk_core::fusion::scale`]), a calibration of the one gyro that recorded every
//! trial, from its own readings.
//!
//! Besides the whole trials, it scores cold starts in motion: for each time in
//! `--cold-start-at` (seconds into the trial's first motion phase) the filter starts fresh
//! on the samples from there on, and the RMS error of its first
//! [`COLD_START_SCORED_SECS`] is reported: how fast it finds gravity after a reboot or a
//! reconnect while the sensor already moves. Any steady sample rate works (the filter is
//! built for the rate of each file).

use std::path::PathBuf;

use crate::broad::{self, BroadTrial, OrientationErrors, TrialScore};
use anyhow::Context as _;
use ubk_core::fusion::FusionConfig;
use ubk_core::fusion::lag::SensorLags;
use ubk_core::fusion::scale::GyroScale;
use ubk_host::imu_csv;

/// Arguments of this subcommand.
#[derive(clap::Args)]
pub struct Args {
    /// Folder with the BROAD trials as gzip CSV (`<trial>.csv.gz`).
    #[arg(long, default_value = "../shared/data/broad")]
    pub dir: PathBuf,
    /// Worker threads (each loads and runs one trial at a time).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Sensor lags behind the gyro: `estimate` measures the magnetometer's from the IMU
    /// readings of all trials together (one value for the one kind of hardware; the optical
    /// reference is not read) and keeps the accelerometer's at 0 (its estimate is printed
    /// but cannot be trusted on hand-held motion, see `ubk_core::fusion::lag`); `none` uses
    /// the filter's defaults (both 0); or give `ACCEL_MS,MAG_MS`.
    #[arg(long, default_value = "estimate")]
    pub lags: LagChoice,
    /// Gyro scale calibration: `estimate` measures the gyro's per-axis scale errors from the
    /// IMU readings of all trials together (one gyro recorded them all; the optical
    /// reference is not read, see `ubk_core::fusion::scale`) and corrects every reading with
    /// it; `none` uses the readings as recorded; or give `X%,Y%,Z%` (e.g. `0.1,0.2,0.3`).
    #[arg(long, default_value = "estimate")]
    pub gyro_scale: ScaleChoice,
    /// Cold starts in motion: seconds into each trial's first motion phase at which a fresh
    /// filter starts (comma-separated; each is scored over its first 5 s, and the figures
    /// are the mean over these starts). BROAD's first motion phases last 15 s or more.
    #[arg(long, value_delimiter = ',', default_value = "5,10")]
    pub cold_start_at: Vec<f64>,
}

/// Seconds after a cold start over which it is scored.
pub const COLD_START_SCORED_SECS: f64 = 5.0;

/// `trial`'s samples from `at_secs` into its first motion phase on: what a filter that
/// starts there sees.
fn cut_in_motion(trial: &BroadTrial, at_secs: f64) -> anyhow::Result<BroadTrial> {
    let first = trial
        .samples
        .iter()
        .position(|s| s.moving)
        .with_context(|| {
            format!(
                "trial {}: no sample is marked as moving, so no cold start in motion can be \
                 cut; check its `movement` column",
                trial.name
            )
        })?;
    let t_cut = trial.samples[first].t_secs + at_secs;
    let cut = trial
        .samples
        .iter()
        .position(|s| s.t_secs >= t_cut)
        .with_context(|| {
            format!(
                "trial {}: --cold-start-at {at_secs} lies past its last sample; give a \
                 smaller value",
                trial.name
            )
        })?;
    Ok(BroadTrial {
        name: trial.name.clone(),
        sample_period_secs: trial.sample_period_secs,
        samples: trial.samples[cut..].to_vec(),
    })
}

/// BROAD's errors over the first [`COLD_START_SCORED_SECS`] of a filter started cold
/// `at_secs` into `trial`'s first motion phase.
fn score_cold_start(
    trial: &BroadTrial,
    config: FusionConfig,
    at_secs: f64,
) -> anyhow::Result<(OrientationErrors, OrientationErrors)> {
    let cut = cut_in_motion(trial, at_secs)?;
    let run = broad::run_fusion(&cut, config)?;
    let t_end = cut.samples.first().map_or(0.0, |s| s.t_secs) + COLD_START_SCORED_SECS;
    let scored = BroadTrial {
        samples: cut
            .samples
            .iter()
            .take_while(|s| s.t_secs < t_end)
            .copied()
            .collect(),
        ..cut
    };
    let e9 = broad::orientation_errors(&scored, &run.estimates_9d);
    let e6 = broad::orientation_errors(&scored, &run.estimates_6d);
    anyhow::ensure!(
        e9.total_deg.is_finite() && e6.inclination_deg.is_finite(),
        "trial {}: the first {COLD_START_SCORED_SECS} s after --cold-start-at {at_secs} hold no \
         moving sample with a reference orientation; give a value inside a motion phase",
        scored.name
    );
    Ok((e9, e6))
}

/// Mean cold-start errors of `trial` over the starts `at_secs`: 9D total, 9D inclination
/// and 6D inclination (degrees).
fn cold_start_means(
    trial: &BroadTrial,
    config: FusionConfig,
    at_secs: &[f64],
) -> anyhow::Result<[f64; 3]> {
    let mut sum = [0.0; 3];
    for &at in at_secs {
        let (e9, e6) = score_cold_start(trial, config, at)?;
        sum[0] += e9.total_deg;
        sum[1] += e9.inclination_deg;
        sum[2] += e6.inclination_deg;
    }
    let n = at_secs.len() as f64;
    Ok(sum.map(|s| s / n))
}

/// Where the gyro scale correction comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScaleChoice {
    /// Estimated from the trials' IMU readings.
    Estimate,
    /// No correction.
    None,
    /// Given per axis (relative, e.g. 0.001 for 0.1 %).
    Given([f64; 3]),
}

impl std::str::FromStr for ScaleChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "estimate" => Ok(Self::Estimate),
            "none" => Ok(Self::None),
            _ => {
                let parts: Vec<Option<f64>> = s
                    .split(',')
                    .map(|v| v.trim().parse::<f64>().ok().filter(|p| p.is_finite()))
                    .collect();
                match parts.as_slice() {
                    [Some(x), Some(y), Some(z)] if [x, y, z].iter().all(|p| p.abs() < 5.0) => {
                        Ok(Self::Given([x / 100.0, y / 100.0, z / 100.0]))
                    }
                    _ => Err(format!(
                        "expected `estimate`, `none` or three percentages below 5 as \
                         `X,Y,Z`, got {s:?}"
                    )),
                }
            }
        }
    }
}

/// Where the sensor lags come from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LagChoice {
    /// Estimated from the trials' IMU readings.
    Estimate,
    /// The defaults of [`FusionConfig`].
    Defaults,
    /// Given in milliseconds (accelerometer, magnetometer).
    Given(f32, f32),
}

impl std::str::FromStr for LagChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "estimate" => Ok(Self::Estimate),
            "none" => Ok(Self::Defaults),
            _ => {
                let parse = |v: &str| {
                    v.trim()
                        .parse::<f32>()
                        .ok()
                        .filter(|ms| ms.is_finite() && *ms >= 0.0)
                };
                match s.split_once(',') {
                    Some((a, m)) => match (parse(a), parse(m)) {
                        (Some(a), Some(m)) => Ok(Self::Given(a, m)),
                        _ => Err(format!("lags must be non-negative milliseconds, got {s:?}")),
                    },
                    None => Err(format!(
                        "expected `estimate`, `none` or `ACCEL_MS,MAG_MS`, got {s:?}"
                    )),
                }
            }
        }
    }
}

/// Runs `job` on every item with `threads` workers, results in item order.
fn parallel_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    job: impl Fn(&T) -> anyhow::Result<R> + Sync,
) -> anyhow::Result<Vec<R>> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<Option<anyhow::Result<R>>> = Vec::new();
    results.resize_with(items.len(), || None);
    let results = std::sync::Mutex::new(results);
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, 64) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = job(item);
                    if let Ok(mut all) = results.lock() {
                        all[i] = Some(r);
                    }
                }
            });
        }
    });
    results
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a worker thread panicked"))?
        .into_iter()
        .map(|r| r.context("an item was not processed")?)
        .collect()
}

/// Refuses an empty or negative list of cold starts.
fn check_cold_starts(at_secs: &[f64]) -> anyhow::Result<()> {
    anyhow::ensure!(
        !at_secs.is_empty() && at_secs.iter().all(|s| s.is_finite() && *s >= 0.0),
        "--cold-start-at takes non-negative seconds, e.g. `5,10`"
    );
    Ok(())
}

/// Reads every trial in `dir` with `threads` workers; an error if there is none.
fn read_trials(dir: &std::path::Path, threads: usize) -> anyhow::Result<Vec<BroadTrial>> {
    let paths = broad::trial_paths(dir)
        .with_context(|| format!("listing BROAD trials in {}", dir.display()))?;
    anyhow::ensure!(!paths.is_empty(), "no *.csv.gz trials in {}", dir.display());
    parallel_map(&paths, threads, |path| {
        // The shared IMU-CSV reader (its errors name the file and line).
        Ok(broad::trial_from_imu_log(imu_csv::read(path)?)?)
    })
}

/// The pooled and per-trial lag estimates, when the lags were estimated.
type LagEstimates = Option<(SensorLags, Vec<SensorLags>)>;

/// The filter's configuration for the lags chosen: the defaults, the lags given, or the
/// magnetometer's lag estimated from the trials' IMU readings (with the estimates).
fn lag_config(
    choice: LagChoice,
    trials: &[BroadTrial],
) -> anyhow::Result<(FusionConfig, LagEstimates)> {
    let defaults = FusionConfig::default();
    Ok(match choice {
        LagChoice::Defaults => (defaults, None),
        LagChoice::Given(accel_ms, mag_ms) => (
            FusionConfig {
                accel_lag_secs: accel_ms / 1000.0,
                mag_lag_secs: mag_ms / 1000.0,
                ..defaults
            },
            None,
        ),
        LagChoice::Estimate => {
            let (lags, per_trial) = broad::estimate_lags_pooled(trials)?;
            let config = FusionConfig {
                mag_lag_secs: lags
                    .mag_lag_secs
                    .map_or(defaults.mag_lag_secs, |l| l.max(0.0) as f32),
                ..defaults
            };
            (config, Some((lags, per_trial)))
        }
    })
}

/// The gyro scale correction chosen, and where it came from.
#[derive(Debug, Default)]
struct Scale {
    /// The correction applied to every reading, per axis; `None`: readings as recorded.
    correction: Option<[f64; 3]>,
    /// Each trial's own estimate, when the correction was estimated.
    per_trial: Option<Vec<Option<GyroScale>>>,
    /// The pooled estimate's standard error, per axis, when estimated.
    std_error: Option<[f64; 3]>,
}

/// The gyro scale correction chosen: none, the one given, or estimated from the trials' IMU
/// readings with `config` (the estimate reads the filter's own corrections, so it uses the
/// configuration the trials are then fused with).
fn gyro_scale(
    choice: ScaleChoice,
    trials: &[BroadTrial],
    config: FusionConfig,
) -> anyhow::Result<Scale> {
    Ok(match choice {
        ScaleChoice::None => Scale::default(),
        ScaleChoice::Given(k) => Scale {
            correction: Some(k),
            ..Scale::default()
        },
        ScaleChoice::Estimate => {
            let (pooled, per_trial) = broad::estimate_gyro_scale(trials, config)?;
            let pooled = pooled.context(
                "the trials do not turn enough about every gyro axis to estimate its scale; \
                 pass --gyro-scale none",
            )?;
            Scale {
                correction: Some(pooled.correction),
                per_trial: Some(per_trial),
                std_error: Some(pooled.std_error),
            }
        }
    })
}

/// The means over the trials, degrees.
#[derive(Debug, PartialEq)]
struct Means {
    total_9d: f64,
    heading_9d: f64,
    inclination_9d: f64,
    inclination_6d: f64,
    cold_total_9d: f64,
    cold_inclination_9d: f64,
    cold_inclination_6d: f64,
}

impl Means {
    /// The means of the trials' scores and cold-start figures (one per trial, in order).
    fn new(scores: &[TrialScore], cold: &[[f64; 3]]) -> Self {
        let n = scores.len() as f64;
        let mean = |f: &dyn Fn(&TrialScore) -> f64| scores.iter().map(f).sum::<f64>() / n;
        let cold_mean = |k: usize| cold.iter().map(|c| c[k]).sum::<f64>() / n;
        Self {
            total_9d: mean(&|s| s.errors_9d.total_deg),
            heading_9d: mean(&|s| s.errors_9d.heading_deg),
            inclination_9d: mean(&|s| s.errors_9d.inclination_deg),
            inclination_6d: mean(&|s| s.errors_6d.inclination_deg),
            cold_total_9d: cold_mean(0),
            cold_inclination_9d: cold_mean(1),
            cold_inclination_6d: cold_mean(2),
        }
    }
}

/// A lag in milliseconds with two decimals, `-` when not estimated.
fn ms(lag: Option<f64>) -> String {
    lag.map_or("-".to_string(), |l| format!("{:.2}", l * 1000.0))
}

/// A per-axis scale correction in percent, signed, three decimals.
fn percent(k: &[f64; 3]) -> String {
    format!(
        "{:+.3} {:+.3} {:+.3}",
        100.0 * k[0],
        100.0 * k[1],
        100.0 * k[2]
    )
}

/// What was scored: the trials (after any scale correction), their scores and cold-start
/// means in the same order, with the settings they were scored with.
struct Scored<'a> {
    trials: &'a [BroadTrial],
    scores: &'a [TrialScore],
    cold: &'a [[f64; 3]],
    config: FusionConfig,
    lags: &'a LagEstimates,
    scale: &'a Scale,
}

/// Prints the per-trial table and the line of means.
fn print_table(s: &Scored, means: &Means) {
    println!(
        "{:<48} {:>6} {:>9} {:>11} {:>10} {:>10} {:>11} {:>11} {:>13} {:>11} {:>22}",
        "trial",
        "Hz",
        "total 9D",
        "heading 9D",
        "incl 9D",
        "incl 6D",
        "cold tot 9D",
        "cold inc 6D",
        "accel lag ms",
        "mag lag ms",
        "own gyro scale % x y z"
    );
    for (i, ((score, c), t)) in s.scores.iter().zip(s.cold).zip(s.trials).enumerate() {
        let lags = s.lags.as_ref().and_then(|(_, t)| t.get(i));
        let own_scale = s
            .scale
            .per_trial
            .as_ref()
            .and_then(|t| t.get(i).copied().flatten())
            .map_or("-".to_string(), |k| percent(&k.correction));
        let rate_hz = 1.0 / t.sample_period_secs;
        println!(
            "{:<48} {:>6.1} {:>9.2} {:>11.2} {:>10.2} {:>10.2} {:>11.2} {:>11.2} {:>13} {:>11} {:>22}",
            score.name,
            rate_hz,
            score.errors_9d.total_deg,
            score.errors_9d.heading_deg,
            score.errors_9d.inclination_deg,
            score.errors_6d.inclination_deg,
            c[0],
            c[2],
            ms(lags.and_then(|l| l.accel_lag_secs)),
            ms(lags.and_then(|l| l.mag_lag_secs)),
            own_scale,
        );
    }
    println!(
        "{:<48} {:>6} {:>9.2} {:>11.2} {:>10.2} {:>10.2} {:>11.2} {:>11.2}",
        format!(
            "mean of {} trials (degrees, RMS over motion)",
            s.scores.len()
        ),
        "",
        means.total_9d,
        means.heading_9d,
        means.inclination_9d,
        means.inclination_6d,
        means.cold_total_9d,
        means.cold_inclination_6d
    );
}

/// Prints the cold starts, the lags and the gyro scale the trials were scored with.
fn print_settings(s: &Scored, cold_start_at: &[f64], means: &Means) {
    let config = s.config;
    println!(
        "cold starts in motion: a fresh filter {} s into each trial's first motion phase, \
         scored over its first {COLD_START_SCORED_SECS} s (mean over the starts): 9D total \
         {:.2}, 9D inclination {:.2}, 6D inclination \
         {:.2} degrees",
        cold_start_at
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .join(", "),
        means.cold_total_9d,
        means.cold_inclination_9d,
        means.cold_inclination_6d,
    );
    match s.lags {
        Some((lags, _)) => println!(
            "sensor lags estimated from the IMU readings of all trials: magnetometer {} ms \
             ({} samples), accelerometer {} ms ({} samples, not used: see its per-trial \
             spread); applied: accelerometer {:.2} ms, magnetometer {:.2} ms",
            ms(lags.mag_lag_secs),
            lags.mag_samples,
            ms(lags.accel_lag_secs),
            lags.accel_samples,
            config.accel_lag_secs * 1000.0,
            config.mag_lag_secs * 1000.0
        ),
        None => println!(
            "sensor lags given: accelerometer {:.2} ms, magnetometer {:.2} ms",
            config.accel_lag_secs * 1000.0,
            config.mag_lag_secs * 1000.0
        ),
    }
    match (&s.scale.correction, &s.scale.per_trial) {
        (Some(k), Some(_)) => println!(
            "gyro scale estimated from the IMU readings of all trials and applied to every \
             reading: x y z {} % (standard error {} %)",
            percent(k),
            s.scale
                .std_error
                .as_ref()
                .map_or("-".to_string(), |e| format!(
                    "{:.3} {:.3} {:.3}",
                    100.0 * e[0],
                    100.0 * e[1],
                    100.0 * e[2]
                ))
        ),
        (Some(k), None) => println!("gyro scale given: x y z {} %", percent(k)),
        (None, _) => println!("gyro readings used as recorded (no scale correction)"),
    }
}

/// The last line: one JSON object with the means, the settings and the per-trial figures.
fn json(s: &Scored, cold_start_at: &[f64], means: &Means) -> serde_json::Value {
    let per_trial: Vec<_> = s
        .scores
        .iter()
        .zip(s.cold)
        .zip(s.trials)
        .map(|((score, c), t)| {
            serde_json::json!({
                "trial": score.name,
                "sample_rate_hz": 1.0 / t.sample_period_secs,
                "cold_start_total_deg_9d": c[0],
                "cold_start_inclination_deg_9d": c[1],
                "cold_start_inclination_deg_6d": c[2],
                "total_deg_9d": score.errors_9d.total_deg,
                "heading_deg_9d": score.errors_9d.heading_deg,
                "inclination_deg_9d": score.errors_9d.inclination_deg,
                "inclination_deg_6d": score.errors_6d.inclination_deg,
                "rejected_samples": score.rejected_samples,
            })
        })
        .collect();
    serde_json::json!({
        "trials": s.scores.len(),
        "mean_total_deg_9d": means.total_9d,
        "mean_heading_deg_9d": means.heading_9d,
        "mean_inclination_deg_9d": means.inclination_9d,
        "mean_inclination_deg_6d": means.inclination_6d,
        "cold_start_at_secs": cold_start_at,
        "cold_start_scored_secs": COLD_START_SCORED_SECS,
        "mean_cold_start_total_deg_9d": means.cold_total_9d,
        "mean_cold_start_inclination_deg_9d": means.cold_inclination_9d,
        "mean_cold_start_inclination_deg_6d": means.cold_inclination_6d,
        "accel_lag_secs": s.config.accel_lag_secs,
        "mag_lag_secs": s.config.mag_lag_secs,
        "lags_estimated": s.lags.is_some(),
        "gyro_scale_correction": s.scale.correction,
        "gyro_scale_estimated": s.scale.per_trial.is_some(),
        "gyro_scale_std_error": s.scale.std_error,
        "per_trial": per_trial,
    })
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_cold_starts(&args.cold_start_at)?;
    let trials = read_trials(&args.dir, args.threads)?;
    let (config, lags) = lag_config(args.lags, &trials)?;
    let scale = gyro_scale(args.gyro_scale, &trials, config)?;
    let trials = match &scale.correction {
        Some(k) => trials
            .iter()
            .map(|t| broad::with_gyro_scale(t, k))
            .collect(),
        None => trials,
    };
    let scores = parallel_map(&trials, args.threads, |trial| {
        broad::score_trial(trial, config).with_context(|| format!("trial {}", trial.name))
    })?;
    let cold = parallel_map(&trials, args.threads, |trial| {
        cold_start_means(trial, config, &args.cold_start_at)
    })?;
    let scored = Scored {
        trials: &trials,
        scores: &scores,
        cold: &cold,
        config,
        lags: &lags,
        scale: &scale,
    };
    let means = Means::new(&scores, &cold);
    print_table(&scored, &means);
    print_settings(&scored, &args.cold_start_at, &means);
    println!("{}", json(&scored, &args.cold_start_at, &means));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::broad::BroadSample;

    fn score(name: &str, total: f64, heading: f64, incl_9d: f64, incl_6d: f64) -> TrialScore {
        let e = |total_deg, heading_deg, inclination_deg| OrientationErrors {
            total_deg,
            heading_deg,
            inclination_deg,
        };
        TrialScore {
            name: name.into(),
            errors_9d: e(total, heading, incl_9d),
            errors_6d: e(9.0, 9.0, incl_6d),
            rejected_samples: 0,
        }
    }

    #[test]
    fn cold_starts_must_be_non_negative_seconds() {
        assert!(check_cold_starts(&[5.0, 10.0]).is_ok());
        assert!(check_cold_starts(&[0.0]).is_ok());
        for bad in [&[][..], &[-1.0], &[5.0, f64::NAN], &[f64::INFINITY]] {
            let e = check_cold_starts(bad).unwrap_err().to_string();
            assert!(e.contains("--cold-start-at"), "{e}");
        }
    }

    #[test]
    fn an_empty_folder_is_an_error_naming_it() {
        let dir = std::env::temp_dir().join(format!("ubk-eval-empty-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let e = read_trials(&dir, 1).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).unwrap();
        assert!(e.starts_with("no *.csv.gz trials in "), "{e}");
        assert!(e.contains("ubk-eval-empty-"), "{e}");
    }

    #[test]
    fn given_lags_are_milliseconds_and_none_keeps_the_defaults() {
        let (config, estimates) = lag_config(LagChoice::Given(2.0, 30.0), &[]).unwrap();
        assert!(estimates.is_none());
        assert!((config.accel_lag_secs - 0.002).abs() < 1e-9);
        assert!((config.mag_lag_secs - 0.030).abs() < 1e-9);
        let (config, _) = lag_config(LagChoice::Defaults, &[]).unwrap();
        assert_eq!(config, FusionConfig::default());
    }

    #[test]
    fn a_given_scale_is_applied_without_estimates() {
        let config = FusionConfig::default();
        let given = gyro_scale(ScaleChoice::Given([0.001, 0.0, -0.002]), &[], config).unwrap();
        assert_eq!(given.correction, Some([0.001, 0.0, -0.002]));
        assert!(given.per_trial.is_none() && given.std_error.is_none());
        let none = gyro_scale(ScaleChoice::None, &[], config).unwrap();
        assert!(none.correction.is_none());
    }

    #[test]
    fn means_are_over_the_trials() {
        let scores = [
            score("a", 1.0, 2.0, 0.5, 0.25),
            score("b", 3.0, 4.0, 1.5, 0.75),
        ];
        let cold = [[2.0, 1.0, 0.5], [4.0, 3.0, 1.5]];
        let m = Means::new(&scores, &cold);
        assert_eq!(
            m,
            Means {
                total_9d: 2.0,
                heading_9d: 3.0,
                inclination_9d: 1.0,
                inclination_6d: 0.5,
                cold_total_9d: 3.0,
                cold_inclination_9d: 2.0,
                cold_inclination_6d: 1.0,
            }
        );
    }

    #[test]
    fn the_json_has_the_means_the_settings_and_a_row_per_trial() {
        let trials = [still_trial(1.0, 0.0), still_trial(1.0, 0.0)];
        let scores = [
            score("a", 1.0, 2.0, 0.5, 0.25),
            score("b", 3.0, 4.0, 1.5, 0.75),
        ];
        let cold = [[2.0, 1.0, 0.5], [4.0, 3.0, 1.5]];
        let scale = Scale {
            correction: Some([0.001, 0.0, 0.0]),
            ..Scale::default()
        };
        let scored = Scored {
            trials: &trials,
            scores: &scores,
            cold: &cold,
            config: FusionConfig::default(),
            lags: &None,
            scale: &scale,
        };
        let means = Means::new(&scores, &cold);
        let json = json(&scored, &[5.0, 10.0], &means);
        assert_eq!(json.as_object().unwrap().len(), 17);
        assert_eq!(json["trials"], 2);
        assert_eq!(json["mean_total_deg_9d"], 2.0);
        assert_eq!(json["mean_cold_start_inclination_deg_6d"], 1.0);
        assert_eq!(json["lags_estimated"], false);
        assert_eq!(json["gyro_scale_estimated"], false);
        assert_eq!(json["gyro_scale_correction"][0], 0.001);
        assert!(json["gyro_scale_std_error"].is_null());
        assert_eq!(json["cold_start_at_secs"][1], 10.0);
        let rows = json["per_trial"].as_array().unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1]["trial"], "b");
        assert_eq!(rows[1]["sample_rate_hz"], 200.0);
        assert_eq!(rows[1]["cold_start_inclination_deg_9d"], 3.0);
    }

    #[test]
    fn lags_and_scales_print_as_the_table_shows_them() {
        assert_eq!(ms(Some(0.0123)), "12.30");
        assert_eq!(ms(None), "-");
        assert_eq!(percent(&[0.001, -0.0005, 0.0]), "+0.100 -0.050 +0.000");
    }

    /// A still sensor tilted 90° about y, 200 Hz, `secs` long, moving from `moving_from`.
    fn still_trial(secs: f64, moving_from: f64) -> BroadTrial {
        let h = std::f64::consts::FRAC_PI_4;
        let truth = [h.cos(), 0.0, h.sin(), 0.0];
        // Gravity (up, world +z) in the sensor frame of a 90° turn about y: sensor −x.
        let samples = (0..(secs * 200.0) as usize)
            .map(|i| {
                let t = i as f64 * 0.005;
                BroadSample {
                    t_secs: t,
                    gyro_rad_s: [0.0; 3],
                    accel_m_s2: [-9.81, 0.0, 0.0],
                    mag_ut: [20.0, 0.0, 0.0],
                    truth_wxyz: truth,
                    moving: t >= moving_from,
                }
            })
            .collect();
        BroadTrial {
            name: "still".into(),
            sample_period_secs: 0.005,
            samples,
        }
    }

    #[test]
    fn cold_start_is_cut_from_the_first_motion_phase() -> anyhow::Result<()> {
        let trial = still_trial(20.0, 4.0);
        let cut = cut_in_motion(&trial, 3.0)?;
        let t0 = cut.samples.first().map(|s| s.t_secs).context("empty cut")?;
        assert!((t0 - 7.0).abs() < 1e-9, "cut at {t0} s");
        Ok(())
    }

    #[test]
    fn a_cold_start_past_the_end_is_an_error_naming_the_trial() {
        let trial = still_trial(20.0, 4.0);
        let Err(e) = cut_in_motion(&trial, 30.0) else {
            panic!("a cut past the end was accepted")
        };
        let msg = format!("{e:#}");
        assert!(
            msg.contains("still") && msg.contains("--cold-start-at"),
            "{msg}"
        );
        // Motion from 4 to 10 s only: a start at 12 s scores no moving sample.
        let mut trial = trial;
        for s in &mut trial.samples {
            s.moving = s.moving && s.t_secs < 10.0;
        }
        let Err(e) = score_cold_start(&trial, FusionConfig::default(), 8.0) else {
            panic!("a scored span without motion samples was accepted")
        };
        assert!(format!("{e:#}").contains("no moving sample"), "{e:#}");
    }

    /// The first 5 s of a cold start are scored from its first sample: a filter that is the
    /// identity until its first window ends (5 samples at 90° here) scores about 6°.
    #[test]
    fn cold_start_scores_from_the_first_sample() -> anyhow::Result<()> {
        let trial = still_trial(20.0, 4.0);
        let (e9, e6) = score_cold_start(&trial, FusionConfig::default(), 3.0)?;
        assert!(e6.inclination_deg < 0.1, "6D {}", e6.inclination_deg);
        assert!(e9.inclination_deg < 0.1, "9D {}", e9.inclination_deg);
        let means = cold_start_means(&trial, FusionConfig::default(), &[1.0, 3.0])?;
        assert!(means.iter().all(|m| m.is_finite()), "{means:?}");
        Ok(())
    }
}
