//! `ubk bench pipeline`: six virtual boards at 200 Hz through ptys into solved frames, and
//! the offline solve rate of a capture.

use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::sync::mpsc::sync_channel;
use std::time::{Duration, Instant};
use ubk_core::model::{BodyModel, Segment};
use ubk_host::capture::Capture;
use ubk_host::ingest::{Ingest, IngestConfig};
use ubk_host::offline::{solve_capture, solve_capture_parallel};

/// Timed passes of the offline solve (the median is reported).
const PASSES: usize = 5;
use ubk_host::serial::{DEFAULT_STREAMS, PortEvent, spawn_reader};
use ubk_sim::link::LinkFaultConfig;
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{OfflineRun, PtyRig, RigConfig};

/// Arguments of `ubk bench pipeline`.
#[derive(clap::Args)]
pub struct Args {
    /// Seconds of live streaming measured (after one second of warm-up).
    #[arg(long, default_value_t = 10.0)]
    pub secs: f64,
    /// Seconds of simulated capture for the offline rate.
    #[arg(long, default_value_t = 60.0)]
    pub offline_secs: f64,
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Runs both measurements and prints them.
pub fn run(args: Args) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("ubk-bench-{}", std::process::id()));
    let mut config = RigConfig::realistic(MotionScript::Random { seed: 4 }, 4);
    config.link = LinkFaultConfig::PERFECT;
    let rig = PtyRig::spawn(config, &dir)?;
    let (tx, rx) = sync_channel(4096);
    let stop = Arc::new(AtomicBool::new(false));
    let mut readers = Vec::new();
    for (i, p) in rig.paths().iter().enumerate() {
        readers.push(spawn_reader(
            i,
            p.clone(),
            115_200,
            DEFAULT_STREAMS,
            tx.clone(),
            stop.clone(),
        )?);
    }
    drop(tx);
    let ports = rig
        .paths()
        .iter()
        .zip(Segment::ALL)
        .map(|(p, s)| (p.to_string_lossy().into_owned(), Some(s)))
        .collect();
    let model = BodyModel::from_height(1.75).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut ingest = Ingest::new(ports, model, IngestConfig::default());
    let epoch = Instant::now();
    let mut frames = Vec::new();
    let mut latencies_us = Vec::new();
    let (mut measured_frames, mut gap_frames) = (0u64, 0u64);
    let warmup = 1.0;
    let end = warmup + args.secs;
    eprintln!("streaming six boards through ptys for {:.0} s…", end);
    while epoch.elapsed().as_secs_f64() < end {
        let Ok(ev) = rx.recv_timeout(Duration::from_millis(20)) else {
            continue;
        };
        let now = epoch.elapsed().as_secs_f64();
        match ev {
            PortEvent::Opened { port, .. } => ingest.port_opened(port),
            PortEvent::Closed { port, .. } => ingest.port_closed(port),
            PortEvent::OpenFailed { port, reason } => {
                eprintln!("board {port}: {reason}");
            }
            PortEvent::Bytes {
                port,
                arrival,
                bytes,
            } => {
                let t = arrival.saturating_duration_since(epoch).as_secs_f64();
                ingest.push_bytes(port, t, &bytes);
                ingest.poll(now, &mut frames);
                let done = Instant::now();
                if now > warmup {
                    for f in frames.iter() {
                        measured_frames += 1;
                        if f.any_gap() {
                            gap_frames += 1;
                        }
                        latencies_us
                            .push(done.saturating_duration_since(arrival).as_secs_f64() * 1e6);
                    }
                }
                frames.clear();
            }
        }
    }
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    drop(rx);
    for r in readers {
        let _ = r.join();
    }
    let missed: u32 = ingest
        .ports()
        .iter()
        .map(|p| p.total_stats().missed_samples)
        .sum();
    rig.stop();
    latencies_us.sort_by(f64::total_cmp);
    let expected = (args.secs * 200.0) as u64;
    let frames_lost = expected.saturating_sub(measured_frames) + gap_frames;

    // Offline: a simulated capture through the same pipeline.
    let run = OfflineRun::generate(
        &RigConfig::realistic(MotionScript::Random { seed: 9 }, 9),
        Some(args.offline_secs),
    )
    .ok_or_else(|| anyhow::anyhow!("could not build the simulated rig"))?;
    let capture = Capture::from_simulation(&run);
    // Through a recording file and back, as `ubk record` + `ubk solve` would.
    let path = std::env::temp_dir().join(format!("ubk-bench-{}.ubkrec", std::process::id()));
    let _ = std::fs::remove_file(&path);
    capture.write(&path)?;
    let capture = Capture::read(&path);
    let _ = std::fs::remove_file(&path);
    let capture = capture?;
    // The machine is shared: time a few passes and keep the median.
    let median_rate = |threads: usize| -> (usize, f64) {
        let mut rates = Vec::new();
        let mut n = 0;
        for _ in 0..PASSES {
            let t0 = Instant::now();
            let (solved, _) = if threads == 1 {
                solve_capture(&capture, &model, None, &mut |_| {})
            } else {
                solve_capture_parallel(&capture, &model, None, threads)
            };
            n = solved.len();
            rates.push(n as f64 / t0.elapsed().as_secs_f64().max(1e-9));
        }
        rates.sort_by(f64::total_cmp);
        (n, rates[rates.len() / 2])
    };
    let (n_serial, serial_rate) = median_rate(1);
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(4);
    let (n_parallel, rate) = median_rate(threads);
    println!(
        "live: {measured_frames} frames in {:.1} s, latency p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; frames lost {frames_lost} (sequence gaps {missed})",
        args.secs,
        percentile(&latencies_us, 0.5),
        percentile(&latencies_us, 0.99),
        latencies_us.last().copied().unwrap_or(f64::NAN),
    );
    println!(
        "offline (median of {PASSES}): one thread {n_serial} body frames at {serial_rate:.0} frames/s; {threads} threads (time pieces, cold start each) {n_parallel} frames at {rate:.0} frames/s"
    );
    println!(
        "{}",
        serde_json::json!({
            "latency_us_p50": percentile(&latencies_us, 0.5),
            "latency_us_p99": percentile(&latencies_us, 0.99),
            "frames": measured_frames,
            "frames_lost": frames_lost,
            "solve_frames_per_s": rate,
            "solve_threads": threads,
            "solve_frames_per_s_one_thread": serial_rate,
        })
    );
    Ok(())
}
