//! `ubk fuse IMU.csv --out q.csv`: ubk's orientation filter over a raw IMU log from any IMU.
//!
//! Reads the IMU CSV layout ([`ubk_host::imu_csv`], docs/IMU-CSV.md), runs
//! [`ubk_core::fusion::Fusion`] with its defaults at the file's rate and writes one row per
//! input row: `t_s,w,x,y,z`, the fused `world_from_sensor` (world ENU, scalar first). The
//! rows before the filter's first accelerometer window (its identity start, a few rows) are
//! left out.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use ubk_core::fusion::{Fusion, FusionConfig};
use ubk_core::types::Quat;
use ubk_host::imu_csv::{self, ImuLog};

/// Arguments of this subcommand.
#[derive(clap::Args)]
pub struct Args {
    /// The raw IMU log (`t_s, gyr_x..z, acc_x..z, mag_x..z`; `.csv` or `.csv.gz`).
    pub input: PathBuf,
    /// Where to write `t_s,w,x,y,z`.
    #[arg(long)]
    pub out: PathBuf,
    /// 6D: ignore the magnetometer (heading then drifts from an arbitrary start).
    #[arg(long)]
    pub no_mag: bool,
}

/// One log's fused orientations.
pub struct Fused {
    /// `world_from_sensor` after each sample.
    pub world_from_sensor: Vec<Quat>,
    /// The first sample after which the filter had its inclination (and in 9D its heading):
    /// before it the orientation is the filter's identity start, not the sensor's.
    pub first_valid: usize,
    /// Updates the filter rejected (saturated or non-finite readings).
    pub rejected: usize,
}

/// Runs the filter over `log` at its rate; `use_mag` picks 9D (heading from the
/// magnetometer) or 6D. Refuses a 9D run on a log without magnetometer columns.
pub fn fuse_log(log: &ImuLog, use_mag: bool) -> anyhow::Result<Fused> {
    anyhow::ensure!(
        !use_mag || log.has_mag,
        "{}: no magnetometer columns mag_x,mag_y,mag_z: pass --no-mag for 6D fusion",
        log.path.display()
    );
    let mut fusion = Fusion::new(FusionConfig::default(), log.sample_period_secs as f32)
        .with_context(|| {
            format!(
                "{}: the filter refused the sample period {} s",
                log.path.display(),
                log.sample_period_secs
            )
        })?;
    let mut out = Vec::with_capacity(log.samples.len());
    let mut rejected = 0;
    let mut first_valid = None;
    for (k, s) in log.samples.iter().enumerate() {
        if fusion.update_imu(s.gyro_rad_s, s.accel_m_s2).is_err() {
            rejected += 1;
        }
        if use_mag
            && let Some(m) = s.mag_ut
            && fusion.update_mag(m).is_err()
        {
            rejected += 1;
        }
        let q = if use_mag {
            fusion.world_from_sensor()
        } else {
            fusion.world_from_sensor_6d()
        };
        let q = Quat::from(q);
        // Never a NaN out: a filter state gone non-finite is an error, not a row.
        anyhow::ensure!(
            q.coords.iter().all(|c| c.is_finite()),
            "{}: the filter's orientation became non-finite at t = {} s (row {}): check the \
             readings' units (rad/s, m/s², µT)",
            log.path.display(),
            s.t_secs,
            k + 2
        );
        out.push(q);
        let flags = fusion.flags();
        if first_valid.is_none() && flags.initialized && (!use_mag || flags.heading_initialized) {
            first_valid = Some(k);
        }
    }
    let first_valid = first_valid.with_context(|| {
        format!(
            "{}: the filter never got an inclination (no accepted accelerometer window):              check the accelerometer columns' units (m/s²)",
            log.path.display()
        )
    })?;
    Ok(Fused {
        world_from_sensor: out,
        first_valid,
        rejected,
    })
}

/// Writes `lines` to `path` (a header then rows), naming the file on failure.
pub fn write_lines(path: &Path, lines: impl IntoIterator<Item = String>) -> anyhow::Result<()> {
    let io = |e: std::io::Error| anyhow::anyhow!("{}: cannot write: {e}", path.display());
    let file = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(file);
    for line in lines {
        writeln!(w, "{line}").map_err(io)?;
    }
    w.flush().map_err(io)
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    let log = imu_csv::read(&args.input)?;
    let fused = fuse_log(&log, !args.no_mag)?;
    let rows = log
        .samples
        .iter()
        .zip(&fused.world_from_sensor)
        .skip(fused.first_valid)
        .map(|(s, q)| format!("{},{:.7},{:.7},{:.7},{:.7}", s.t_secs, q.w, q.i, q.j, q.k));
    write_lines(
        &args.out,
        std::iter::once("t_s,w,x,y,z".to_string()).chain(rows),
    )?;
    println!(
        "fused {} samples at {:.1} Hz ({}) from {} into {} (the first {} rows, before the \
         filter's first accelerometer window, left out); {} updates rejected",
        log.samples.len() - fused.first_valid,
        1.0 / log.sample_period_secs,
        if args.no_mag {
            "6D, heading arbitrary"
        } else {
            "9D, world ENU"
        },
        args.input.display(),
        args.out.display(),
        fused.first_valid,
        fused.rejected
    );
    Ok(())
}
