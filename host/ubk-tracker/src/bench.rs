//! `--bench-frames N`: frame times on the simulator with continuous repaint, then the
//! process's CPU use live (six simulated boards, the normal repaint policy) and idle (a
//! replay that has ended, no input).

use std::time::{Duration, Instant};

/// How long the live CPU use is measured, seconds.
pub const LIVE_SECS: f64 = 5.0;
/// How long the idle CPU use is measured, seconds.
pub const IDLE_SECS: f64 = 10.0;
/// Time allowed after the replay ends before idle is measured (the last status and
/// repaints settle), seconds.
pub const IDLE_SETTLE_SECS: f64 = 1.5;

/// Where a benchmark run is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BenchPhase {
    /// Measuring frame times with continuous repaint.
    Frames,
    /// Measuring CPU use live; a recording for the idle phase is being made.
    Live {
        /// When the phase began.
        since: Instant,
        /// Process CPU time then, seconds.
        cpu_secs: f64,
    },
    /// The recording is being finished and replayed to its end.
    Replaying,
    /// The replay has ended; waiting [`IDLE_SETTLE_SECS`] before measuring.
    Settling {
        /// When the replay was seen finished.
        since: Instant,
    },
    /// Measuring CPU use with nothing arriving and no input.
    Idle {
        /// When the phase began.
        since: Instant,
        /// Process CPU time then, seconds.
        cpu_secs: f64,
    },
    /// The results have been printed.
    Done,
}

/// Frame-time samples and CPU figures of a `--bench-frames` run.
#[derive(Debug, Clone)]
pub struct Bench {
    /// Frames wanted.
    pub target: u32,
    /// Frames that had data, skipped before measuring (warm-up).
    pub warmup_left: u32,
    /// Measured frame times, ms.
    pub frame_ms: Vec<f64>,
    /// Time spent in the tracker's own code per frame (poll, layout, scene), ms.
    pub ui_ms: Vec<f64>,
    /// Wall-clock time from one frame's start to the next one's, ms: the whole frame,
    /// including the buffer swap (where a software rasteriser does its pixel work).
    pub interval_ms: Vec<f64>,
    /// When the previous frame started.
    pub last_frame_start: Option<Instant>,
    /// Solved body frames received while measuring frame times.
    pub body_frames: u64,
    /// UI clock when measuring frame times began.
    pub started_secs: Option<f64>,
    /// The phase.
    pub phase: BenchPhase,
    /// The frame-time summary line (JSON fields without braces), once measured.
    pub frames_json: Option<String>,
    /// Process CPU use while live, percent of one core.
    pub live_cpu_percent: Option<f64>,
    /// Frames drawn during the live measurement.
    pub live_frames: u64,
    /// Frames drawn during the idle measurement.
    pub idle_frames: u64,
}

impl Bench {
    /// A run of `target` measured frames.
    pub fn new(target: u32) -> Self {
        Self {
            target,
            warmup_left: 30,
            frame_ms: Vec::new(),
            ui_ms: Vec::new(),
            interval_ms: Vec::new(),
            last_frame_start: None,
            body_frames: 0,
            started_secs: None,
            phase: BenchPhase::Frames,
            frames_json: None,
            live_cpu_percent: None,
            live_frames: 0,
            idle_frames: 0,
        }
    }

    /// `(median, p99)` of the measured frame times, ms.
    pub fn summary(&self) -> (f64, f64) {
        median_p99(&self.frame_ms)
    }

    /// True while frame times are measured (the window repaints continuously).
    pub fn continuous(&self) -> bool {
        self.phase == BenchPhase::Frames
    }
}

/// `(median, p99)` of `values` (NaN when empty).
pub fn median_p99(values: &[f64]) -> (f64, f64) {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let pick = |q: f64| {
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
            .unwrap_or(f64::NAN)
    };
    (pick(0.5), pick(0.99))
}

/// CPU time used by this process so far (every thread, user and system), seconds; `None`
/// where `/proc/self/stat` cannot be read.
pub fn process_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count from after it.
    let rest = stat.get(stat.rfind(')')? + 1..)?;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the whole line, 12 and 13 after the name.
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    // Linux reports them in USER_HZ, 100 on every architecture it supports.
    Some((utime + stime) / 100.0)
}

/// CPU use between `(since, cpu_secs)` and now, percent of one core.
pub fn cpu_percent_since(since: Instant, cpu_secs: f64) -> Option<f64> {
    let wall = since.elapsed().as_secs_f64();
    let used = process_cpu_secs()? - cpu_secs;
    (wall > 0.0).then(|| 100.0 * used / wall)
}

/// Wakes the window once after `secs` (an idle window draws no frame by itself, so the
/// benchmark would never see its idle time end).
pub fn wake_after(ctx: &egui::Context, secs: f64) {
    let ctx = ctx.clone();
    let _ = std::thread::Builder::new()
        .name("ubk-bench-wake".into())
        .spawn(move || {
            std::thread::sleep(Duration::from_secs_f64(secs));
            ctx.request_repaint();
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bench_summary_takes_median_and_p99() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        let (m, p) = median_p99(&v);
        assert!(
            (m - 50.0).abs() <= 1.0 && (p - 99.0).abs() <= 1.0,
            "{m} {p}"
        );
        assert!(median_p99(&[]).0.is_nan());
    }

    #[test]
    fn the_process_cpu_time_is_read_and_grows() {
        let before = process_cpu_secs().unwrap();
        let start = Instant::now();
        let mut x = 0u64;
        // Spin until the process has used 50 ms of CPU (on a loaded machine that takes longer
        // than 50 ms of wall clock), or 10 s have passed, which would mean it is not counted.
        let mut after = before;
        while after - before < 0.05 && start.elapsed() < Duration::from_secs(10) {
            for _ in 0..100_000 {
                x = x.wrapping_add(std::hint::black_box(1));
            }
            after = process_cpu_secs().unwrap();
        }
        assert!(x > 0);
        assert!(after - before >= 0.05, "{before} {after}");
    }
}

/// What the window does after a benchmark frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BenchAction {
    /// Draw the next frame at once (frame times are measured with continuous repaint).
    RepaintNow,
    /// Repaint by the normal policy (on data or input only).
    Normal,
    /// The run is complete: close the window.
    Close,
}

impl crate::app::TrackerApp {
    /// Advances `--bench-frames` by one drawn frame whose eframe frame time was `cpu_secs`.
    pub fn bench_frame(&mut self, cpu_secs: Option<f32>) -> BenchAction {
        let has_data = self.latest.is_some();
        let now = self.now_secs;
        let Some(b) = self.bench.as_mut() else {
            return BenchAction::Normal;
        };
        match b.phase {
            BenchPhase::Frames => {
                if !has_data {
                    return BenchAction::RepaintNow;
                }
                if b.warmup_left > 0 {
                    b.warmup_left -= 1;
                    return BenchAction::RepaintNow;
                }
                if b.started_secs.is_none() {
                    b.started_secs = Some(now);
                    return BenchAction::RepaintNow;
                }
                if let Some(s) = cpu_secs {
                    b.frame_ms.push(f64::from(s) * 1000.0);
                }
                if (b.frame_ms.len() as u32) < b.target {
                    return BenchAction::RepaintNow;
                }
                b.frames_json = Some(print_frame_times(b, now));
                b.phase = BenchPhase::Live {
                    since: Instant::now(),
                    cpu_secs: process_cpu_secs().unwrap_or(f64::NAN),
                };
                // The idle phase replays this recording to its end.
                self.settings.record_dir = std::env::temp_dir()
                    .join(format!("ubk-tracker-bench-{}", std::process::id()))
                    .display()
                    .to_string();
                self.settings.record_name = "bench.ubkrec".into();
                self.start_recording();
                wake_after(&self.ctx(), LIVE_SECS);
                BenchAction::Normal
            }
            BenchPhase::Live { since, cpu_secs } => {
                b.live_frames += 1;
                if since.elapsed().as_secs_f64() < LIVE_SECS {
                    return BenchAction::Normal;
                }
                b.live_cpu_percent = cpu_percent_since(since, cpu_secs);
                b.phase = BenchPhase::Replaying;
                self.stop_recording();
                BenchAction::Normal
            }
            BenchPhase::Replaying => {
                let ended = self
                    .sessions
                    .session()
                    .and_then(|s| s.replay())
                    .is_some_and(|r| r.finished);
                if ended {
                    b.phase = BenchPhase::Settling {
                        since: Instant::now(),
                    };
                    wake_after(&self.ctx(), IDLE_SETTLE_SECS);
                } else if self.settings.source != crate::settings::SourceKind::Replay
                    && let Some(path) = self.last_recording.clone()
                {
                    self.settings.replay_speed = 4.0;
                    self.replay(path);
                }
                BenchAction::Normal
            }
            BenchPhase::Settling { since } => {
                if since.elapsed().as_secs_f64() >= IDLE_SETTLE_SECS {
                    b.phase = BenchPhase::Idle {
                        since: Instant::now(),
                        cpu_secs: process_cpu_secs().unwrap_or(f64::NAN),
                    };
                    wake_after(&self.ctx(), IDLE_SECS);
                }
                BenchAction::Normal
            }
            BenchPhase::Idle { since, cpu_secs } => {
                b.idle_frames += 1;
                if since.elapsed().as_secs_f64() < IDLE_SECS {
                    return BenchAction::Normal;
                }
                let idle = cpu_percent_since(since, cpu_secs).unwrap_or(f64::NAN);
                let live = b.live_cpu_percent.unwrap_or(f64::NAN);
                let hz = self
                    .options
                    .live_repaint_hz
                    .unwrap_or(crate::repaint::LIVE_REPAINT_HZ);
                println!(
                    "CPU, whole process: live (six simulated boards at 200 Hz, drawn at up to {hz} Hz, {} frames in {LIVE_SECS} s) {live:.1} %, idle (replay ended, no input, {} frames in {IDLE_SECS} s) {idle:.1} %",
                    b.live_frames,
                    b.idle_frames.saturating_sub(1)
                );
                println!(
                    "{{{},\"live_cpu_percent\":{live:.1},\"live_repaint_hz\":{hz},\"idle_cpu_percent\":{idle:.1}}}",
                    b.frames_json.clone().unwrap_or_default()
                );
                b.phase = BenchPhase::Done;
                let dir = std::path::PathBuf::from(&self.settings.record_dir);
                let _ = std::fs::remove_dir_all(dir);
                BenchAction::Close
            }
            BenchPhase::Done => BenchAction::Close,
        }
    }
}

/// Prints the frame-time lines; returns the JSON fields (without braces).
fn print_frame_times(b: &Bench, now: f64) -> String {
    let (median, p99) = b.summary();
    let (ui_median, ui_p99) = median_p99(&b.ui_ms);
    let (interval_median, interval_p99) = median_p99(&b.interval_ms);
    let elapsed = now - b.started_secs.unwrap_or(now);
    let per_sec = |n: f64| if elapsed > 0.0 { n / elapsed } else { 0.0 };
    let fps = per_sec(b.frame_ms.len() as f64);
    let body_hz = per_sec(b.body_frames as f64);
    println!(
        "frames measured: {}, display fps {fps:.1}, body frames/s {body_hz:.1}",
        b.frame_ms.len()
    );
    println!("tracker code per frame: median {ui_median:.3} ms, p99 {ui_p99:.3} ms");
    println!("frame (eframe cpu_usage, all but the swap): median {median:.3} ms, p99 {p99:.3} ms");
    println!(
        "frame interval (wall clock, with the swap): median {interval_median:.3} ms, p99 {interval_p99:.3} ms"
    );
    format!(
        "\"frames\":{},\"frame_ms_median\":{median:.3},\"frame_ms_p99\":{p99:.3},\"frame_interval_ms_median\":{interval_median:.3},\"frame_interval_ms_p99\":{interval_p99:.3},\"ui_ms_median\":{ui_median:.3},\"fps\":{fps:.1},\"body_frames_per_s\":{body_hz:.1}",
        b.frame_ms.len()
    )
}
