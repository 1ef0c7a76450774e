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
use ubk_host::serial::{DEFAULT_STREAMS, PortEvent, spawn_reader};
use ubk_sim::link::LinkFaultConfig;
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{OfflineRun, PtyRig, RigConfig};

/// Timed passes of the offline solve (the median is reported).
const PASSES: usize = 5;

/// The boards' frame rate, Hz: the live figure's expected frame count.
const RATE_HZ: f64 = 200.0;

/// Seconds streamed before the live measurement starts (ports opening, the clock mapping
/// settling).
const WARMUP_SECS: f64 = 1.0;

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

/// Refuses durations that are not positive, finite seconds.
fn check_args(args: &Args) -> anyhow::Result<()> {
    for (name, secs) in [("--secs", args.secs), ("--offline-secs", args.offline_secs)] {
        if !(secs.is_finite() && secs > 0.0) {
            anyhow::bail!("{name} must be a positive number of seconds, not {secs}");
        }
    }
    Ok(())
}

/// What the live measurement saw.
#[derive(Debug, Default)]
struct Live {
    /// Each measured frame's latency from its last byte's arrival to the frame, µs, sorted.
    latencies_us: Vec<f64>,
    /// Frames solved after the warm-up.
    measured_frames: u64,
    /// Of those, frames with a gap (a board's sample missing).
    gap_frames: u64,
    /// Samples the boards' sequence numbers say were missed.
    missed_samples: u32,
}

/// Streams six virtual boards at 200 Hz through ptys into the ingest for [`WARMUP_SECS`]
/// then `secs`, measuring the frames after the warm-up.
fn measure_live(secs: f64, model: &BodyModel) -> anyhow::Result<Live> {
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
    let mut ingest = Ingest::new(ports, *model, IngestConfig::default());
    let epoch = Instant::now();
    let mut frames = Vec::new();
    let mut live = Live::default();
    let end = WARMUP_SECS + secs;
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
                if now > WARMUP_SECS {
                    for f in frames.iter() {
                        live.measured_frames += 1;
                        if f.any_gap() {
                            live.gap_frames += 1;
                        }
                        live.latencies_us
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
    live.missed_samples = ingest
        .ports()
        .iter()
        .map(|p| p.total_stats().missed_samples)
        .sum();
    rig.stop();
    live.latencies_us.sort_by(f64::total_cmp);
    Ok(live)
}

/// The live figures.
#[derive(Debug, PartialEq)]
struct LiveFigures {
    latency_us_p50: f64,
    latency_us_p99: f64,
    latency_us_max: f64,
    /// Frames missing from the [`RATE_HZ`] × `secs` expected, plus frames with a gap.
    frames_lost: u64,
}

impl LiveFigures {
    /// The figures of `secs` of streaming; refused when no frame arrived (there would be no
    /// latency to print).
    fn new(live: &Live, secs: f64) -> anyhow::Result<Self> {
        let Some(&latency_us_max) = live.latencies_us.last() else {
            anyhow::bail!(
                "no solved frame in {secs} s of streaming from the virtual boards: \
                 nothing to measure (is the machine overloaded?)"
            );
        };
        let expected = (secs * RATE_HZ) as u64;
        Ok(Self {
            latency_us_p50: percentile(&live.latencies_us, 0.5),
            latency_us_p99: percentile(&live.latencies_us, 0.99),
            latency_us_max,
            frames_lost: expected.saturating_sub(live.measured_frames) + live.gap_frames,
        })
    }
}

/// A simulated capture of `secs`, through a recording file and back, as `ubk record` +
/// `ubk solve` would see it.
fn offline_capture(secs: f64) -> anyhow::Result<Capture> {
    let run = OfflineRun::generate(
        &RigConfig::realistic(MotionScript::Random { seed: 9 }, 9),
        Some(secs),
    )
    .ok_or_else(|| anyhow::anyhow!("could not build the simulated rig"))?;
    let capture = Capture::from_simulation(&run);
    let path = std::env::temp_dir().join(format!("ubk-bench-{}.ubkrec", std::process::id()));
    let _ = std::fs::remove_file(&path);
    capture.write(&path)?;
    let capture = Capture::read(&path);
    let _ = std::fs::remove_file(&path);
    Ok(capture?)
}

/// The median of `values` (the upper one of an even count); NaN when empty.
fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(f64::total_cmp);
    values.get(values.len() / 2).copied().unwrap_or(f64::NAN)
}

/// Solves `capture` [`PASSES`] times on `threads` threads: the body frames solved and the
/// median rate, frames/s (the machine is shared: one pass can be slowed by others).
fn median_rate(capture: &Capture, model: &BodyModel, threads: usize) -> (usize, f64) {
    let mut rates = Vec::new();
    let mut n = 0;
    for _ in 0..PASSES {
        let t0 = Instant::now();
        let (solved, _) = if threads == 1 {
            solve_capture(capture, model, None, &mut |_| {})
        } else {
            solve_capture_parallel(capture, model, None, threads)
        };
        n = solved.len();
        rates.push(n as f64 / t0.elapsed().as_secs_f64().max(1e-9));
    }
    (n, median(rates))
}

/// The offline figures: frames and median rate on one thread and on `threads`.
struct Offline {
    serial_frames: usize,
    serial_rate: f64,
    threads: usize,
    parallel_frames: usize,
    parallel_rate: f64,
}

/// The last line: one JSON object with every figure.
fn json(measured_frames: u64, live: &LiveFigures, offline: &Offline) -> serde_json::Value {
    serde_json::json!({
        "latency_us_p50": live.latency_us_p50,
        "latency_us_p99": live.latency_us_p99,
        "frames": measured_frames,
        "frames_lost": live.frames_lost,
        "solve_frames_per_s": offline.parallel_rate,
        "solve_threads": offline.threads,
        "solve_frames_per_s_one_thread": offline.serial_rate,
    })
}

/// Runs both measurements and prints them.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_args(&args)?;
    let model = BodyModel::from_height(1.75).map_err(|e| anyhow::anyhow!("{e}"))?;
    let live = measure_live(args.secs, &model)?;
    let live_figures = LiveFigures::new(&live, args.secs)?;

    let capture = offline_capture(args.offline_secs)?;
    let (serial_frames, serial_rate) = median_rate(&capture, &model, 1);
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(4);
    let (parallel_frames, parallel_rate) = median_rate(&capture, &model, threads);
    let offline = Offline {
        serial_frames,
        serial_rate,
        threads,
        parallel_frames,
        parallel_rate,
    };
    println!(
        "live: {} frames in {:.1} s, latency p50 {:.0} µs, p99 {:.0} µs, max {:.0} µs; frames lost {} (sequence gaps {})",
        live.measured_frames,
        args.secs,
        live_figures.latency_us_p50,
        live_figures.latency_us_p99,
        live_figures.latency_us_max,
        live_figures.frames_lost,
        live.missed_samples,
    );
    println!(
        "offline (median of {PASSES}): one thread {serial_frames} body frames at {serial_rate:.0} frames/s; {threads} threads (time pieces, cold start each) {parallel_frames} frames at {parallel_rate:.0} frames/s",
        serial_frames = offline.serial_frames,
        serial_rate = offline.serial_rate,
        threads = offline.threads,
        parallel_frames = offline.parallel_frames,
        parallel_rate = offline.parallel_rate,
    );
    println!("{}", json(live.measured_frames, &live_figures, &offline));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_must_be_positive_seconds() {
        let args = |secs, offline_secs| Args { secs, offline_secs };
        assert!(check_args(&args(10.0, 60.0)).is_ok());
        for (secs, offline) in [(0.0, 60.0), (-1.0, 60.0), (f64::NAN, 60.0), (10.0, 0.0)] {
            let e = check_args(&args(secs, offline)).unwrap_err().to_string();
            assert!(e.contains("positive number of seconds"), "{e}");
        }
        let e = check_args(&args(10.0, f64::INFINITY))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("--offline-secs"), "{e}");
    }

    #[test]
    fn live_figures_count_missing_and_gap_frames_as_lost() {
        let live = Live {
            latencies_us: (1..=100).map(f64::from).collect(),
            measured_frames: 1990,
            gap_frames: 3,
            missed_samples: 0,
        };
        let f = LiveFigures::new(&live, 10.0).unwrap();
        assert_eq!(f.frames_lost, 2000 - 1990 + 3);
        assert_eq!(f.latency_us_p50, 51.0);
        assert_eq!(f.latency_us_p99, 99.0);
        assert_eq!(f.latency_us_max, 100.0);
    }

    #[test]
    fn no_live_frame_is_an_error_not_nan_figures() {
        let e = LiveFigures::new(&Live::default(), 10.0).unwrap_err();
        assert!(e.to_string().contains("no solved frame in 10 s"), "{e}");
    }

    #[test]
    fn the_median_rate_is_the_middle_pass() {
        assert_eq!(median(vec![5.0, 1.0, 3.0, 2.0, 4.0]), 3.0);
        assert!(median(Vec::new()).is_nan());
    }

    #[test]
    fn the_json_has_the_documented_keys() {
        let live = LiveFigures {
            latency_us_p50: 1.0,
            latency_us_p99: 2.0,
            latency_us_max: 3.0,
            frames_lost: 4,
        };
        let offline = Offline {
            serial_frames: 10,
            serial_rate: 100.0,
            threads: 2,
            parallel_frames: 10,
            parallel_rate: 180.0,
        };
        let json = json(2000, &live, &offline);
        let object = json.as_object().unwrap();
        let mut keys: Vec<&str> = object.keys().map(String::as_str).collect();
        keys.sort_unstable();
        assert_eq!(
            keys,
            [
                "frames",
                "frames_lost",
                "latency_us_p50",
                "latency_us_p99",
                "solve_frames_per_s",
                "solve_frames_per_s_one_thread",
                "solve_threads",
            ]
        );
        assert_eq!(json["solve_frames_per_s"], 180.0);
        assert_eq!(json["frames_lost"], 4);
    }
}
