//! The live repaint policy: what new data asks of the window.
//!
//! Solved frames arrive at 200 Hz, more than a display shows. Each arrival could ask egui
//! for a frame, but every ask wakes the event loop (eframe posts one event per ask) and a
//! fixed "within 16 ms" ask paces frames from the data's arrival times, not from the last
//! frame. [`RepaintPacer`] asks once per drawn frame, for a frame no sooner than
//! [`LIVE_REPAINT_HZ`] after the previous one started. Input is untouched: egui repaints at
//! once on input, and so do the animations that ask for it themselves.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// The most frames per second that new data asks for: a display's refresh; the plots and
/// the 3D view show nothing finer.
pub const LIVE_REPAINT_HZ: f64 = 60.0;

/// The live rate on a software rasteriser (llvmpipe, softpipe, swrast: no GPU, as under
/// Xvfb or in a virtual machine). There every drawn frame costs the CPU the window's pixels
/// (about two thirds of the process's CPU while live, measured with `--bench-frames`), and
/// the frame rate is the one lever: half the rate, half the drawing. 30 frames a second is
/// still smooth for the body and the plots.
pub const SOFTWARE_LIVE_REPAINT_HZ: f64 = 30.0;

/// The live rate for the OpenGL renderer named `renderer` (`GL_RENDERER`):
/// [`SOFTWARE_LIVE_REPAINT_HZ`] for a software rasteriser, else [`LIVE_REPAINT_HZ`] (also
/// when the name is not known).
pub fn live_repaint_hz(renderer: Option<&str>) -> f64 {
    let software = renderer.is_some_and(|r| {
        let r = r.to_ascii_lowercase();
        ["llvmpipe", "softpipe", "swrast", "software rasterizer"]
            .iter()
            .any(|s| r.contains(s))
    });
    if software {
        SOFTWARE_LIVE_REPAINT_HZ
    } else {
        LIVE_REPAINT_HZ
    }
}

/// The shortest wait asked for: egui treats a zero delay as "now, and once more after".
const MIN_DELAY: Duration = Duration::from_millis(1);

/// Paces the frames that new data asks for (shared between the UI and the data threads).
#[derive(Debug)]
pub struct RepaintPacer {
    epoch: Instant,
    interval: Duration,
    /// When the latest frame started, nanoseconds after `epoch`.
    frame_start_ns: AtomicU64,
    /// New data has asked for the next frame since the latest one started.
    asked: AtomicBool,
}

impl Default for RepaintPacer {
    fn default() -> Self {
        Self::new(LIVE_REPAINT_HZ)
    }
}

impl RepaintPacer {
    /// A pacer asking for at most `hz` frames per second (at least one a second).
    pub fn new(hz: f64) -> Self {
        let interval = if hz.is_finite() && hz >= 1.0 {
            Duration::from_secs_f64(1.0 / hz)
        } else {
            Duration::from_secs(1)
        };
        Self {
            epoch: Instant::now(),
            interval,
            frame_start_ns: AtomicU64::new(0),
            asked: AtomicBool::new(false),
        }
    }

    /// A frame starts at `now` (before it takes the new data): the next data may ask again.
    pub fn frame_started(&self, now: Instant) {
        self.frame_start_ns
            .store(self.nanos_since_epoch(now), Ordering::Relaxed);
        self.asked.store(false, Ordering::Release);
    }

    /// New data arrived at `now`: how long until the frame that shows it, or `None` when
    /// that frame has been asked for already (by earlier data since the latest frame
    /// started).
    pub fn on_data(&self, now: Instant) -> Option<Duration> {
        if self.asked.swap(true, Ordering::AcqRel) {
            return None;
        }
        let start = Duration::from_nanos(self.frame_start_ns.load(Ordering::Relaxed));
        let due = self.epoch + start + self.interval;
        Some(due.saturating_duration_since(now).max(MIN_DELAY))
    }

    fn nanos_since_epoch(&self, t: Instant) -> u64 {
        u64::try_from(t.saturating_duration_since(self.epoch).as_nanos()).unwrap_or(u64::MAX)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_software_rasteriser_is_paced_at_the_lower_rate() {
        assert_eq!(
            live_repaint_hz(Some("llvmpipe (LLVM 15.0.6, 256 bits)")),
            SOFTWARE_LIVE_REPAINT_HZ
        );
        assert_eq!(
            live_repaint_hz(Some("Software Rasterizer")),
            SOFTWARE_LIVE_REPAINT_HZ
        );
        assert_eq!(
            live_repaint_hz(Some("Mesa Intel(R) UHD Graphics 620 (KBL GT2)")),
            LIVE_REPAINT_HZ
        );
        assert_eq!(live_repaint_hz(None), LIVE_REPAINT_HZ);
    }

    #[test]
    fn data_asks_once_per_frame_and_never_sooner_than_the_interval() {
        let p = RepaintPacer::new(50.0); // 20 ms
        let t0 = Instant::now();
        p.frame_started(t0);
        // The first arrival after a frame started asks for the frame 20 ms after that start.
        let first = p.on_data(t0 + Duration::from_millis(5)).unwrap();
        assert_eq!(first, Duration::from_millis(15));
        // Later arrivals before the next frame add nothing (no event-loop wake each).
        for ms in [6, 10, 19] {
            assert_eq!(p.on_data(t0 + Duration::from_millis(ms)), None);
        }
        // The next frame starts: it may be asked for again.
        let t1 = t0 + Duration::from_millis(20);
        p.frame_started(t1);
        assert_eq!(
            p.on_data(t1 + Duration::from_millis(1)),
            Some(Duration::from_millis(19))
        );
        // Data long after the last frame (say after a pause) asks for a frame at once, but
        // never with a zero delay (egui would draw it twice).
        let t2 = t1 + Duration::from_secs(3);
        p.frame_started(t1);
        assert_eq!(p.on_data(t2), Some(MIN_DELAY));
    }

    #[test]
    fn a_rate_out_of_range_paces_at_one_frame_a_second() {
        for hz in [0.0, -5.0, f64::NAN, f64::INFINITY] {
            let p = RepaintPacer::new(hz);
            let t0 = Instant::now();
            p.frame_started(t0);
            assert_eq!(p.on_data(t0), Some(Duration::from_secs(1)), "{hz}");
        }
    }
}
