//! `ubk bench fusion`: host time per 9D filter update (gyro, accelerometer and
//! magnetometer each sample).
//!
//! Feeds a synthetic, deterministic motion (rotation about a slowly turning axis, a tilted
//! field, a small gyro bias) at 200 Hz, times batches of updates and prints the median
//! nanoseconds per update; the last line is one JSON object with `update_ns_median`.

use std::hint::black_box;
use std::time::Instant;

use ubk_core::fusion::{Fusion, FusionConfig};

/// Arguments of this subcommand.
#[derive(clap::Args)]
pub struct Args {
    /// Batches to time (the median is reported).
    #[arg(long, default_value_t = 51)]
    pub batches: usize,
    /// Updates per batch.
    #[arg(long, default_value_t = 20_000)]
    pub batch_len: usize,
}

/// One synthetic sample `i` at 200 Hz: gyro (rad/s), accel (m/s²), mag (µT).
fn sample(i: usize) -> ([f32; 3], [f32; 3], [f32; 3]) {
    let t = i as f32 * 0.005;
    let (s, c) = (motion_sin(t * 0.7), motion_sin(t * 0.7 + 1.570_796_4));
    let gyro = [0.8 * s + 0.01, 0.5 * c - 0.02, 0.3 + 0.005];
    let accel = [9.81 * 0.1 * s, 9.81 * 0.1 * c, 9.76];
    let mag = [2.0 * c, 20.0 + s, -40.0];
    (gyro, accel, mag)
}

/// The synthetic motion's sine (std, in f64: only the benchmark input, not the filter).
fn motion_sin(x: f32) -> f32 {
    f64::from(x).sin() as f32
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.batches > 0 && args.batch_len > 0, "empty benchmark");
    let samples: Vec<_> = (0..args.batch_len).map(sample).collect();
    let mut fusion = Fusion::new(FusionConfig::default(), 0.005)?;
    let mut per_update_ns = Vec::with_capacity(args.batches);
    for _ in 0..args.batches {
        let start = Instant::now();
        for (g, a, m) in &samples {
            fusion.update_imu(black_box(*g), black_box(*a))?;
            fusion.update_mag(black_box(*m))?;
            black_box(fusion.world_from_sensor());
        }
        per_update_ns.push(start.elapsed().as_nanos() as f64 / args.batch_len as f64);
    }
    per_update_ns.sort_by(f64::total_cmp);
    let median = per_update_ns[per_update_ns.len() / 2];
    let min = per_update_ns[0];
    println!(
        "fusion 9D update (imu + mag + output), {} x {} updates: median {:.1} ns, min {:.1} ns",
        args.batches, args.batch_len, median, min
    );
    println!(
        "{}",
        serde_json::json!({
            "update_ns_median": median,
            "update_ns_min": min,
            "batches": args.batches,
            "batch_len": args.batch_len,
            "mag_every_sample": true,
        })
    );
    Ok(())
}
