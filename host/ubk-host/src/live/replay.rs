//! The replay clock: a recording fed to the pipeline as if live, with pause, speed and seek.

use super::ReplayStatus;
use crate::capture::Capture;
use crate::ingest::{Ingest, IngestConfig};
use std::ops::ControlFlow;

/// Replay speeds are kept within these bounds.
const SPEED_RANGE: std::ops::RangeInclusive<f64> = 0.05..=20.0;
/// A seek restarts the pipeline this long before the target, so that the clock sync and the
/// timeline have history, seconds.
const PREROLL_SECS: f64 = 2.0;

/// The replay clock stops this long after the recording's end, seconds: long enough for
/// the pipeline to solve and flag every frame the last records reach, after which an ended
/// replay produces nothing more (an idle tracker stays idle; before this the pipeline went
/// on solving held frames at the full rate for as long as the window stayed open).
pub(super) const END_HOLD_SECS: f64 = 1.0;

/// A recording being replayed.
pub(super) struct ReplayState {
    capture: Capture,
    /// The next chunk to feed.
    index: usize,
    position_secs: f64,
    speed: f64,
    paused: bool,
}

impl ReplayState {
    pub(super) fn new(capture: Capture, speed: f64, paused: bool) -> Self {
        Self {
            capture,
            index: 0,
            position_secs: 0.0,
            speed: clamp_speed(speed),
            paused,
        }
    }

    /// Moves the clock on by `wall_secs` of wall time and feeds what it passed to `ingest`,
    /// and each chunk to `tap` (port, arrival, bytes) after; returns the position, seconds
    /// of the recording.
    pub(super) fn advance(
        &mut self,
        wall_secs: f64,
        ingest: &mut Ingest,
        mut tap: impl FnMut(&Ingest, usize, f64, &[u8]),
    ) -> f64 {
        if !self.paused {
            self.position_secs = (self.position_secs + wall_secs * self.speed)
                .min(self.capture.duration_secs() + END_HOLD_SECS);
        }
        let position = self.position_secs;
        let from = self.index.min(self.capture.chunks.len());
        let end =
            from + self.capture.chunks[from..].partition_point(|c| c.arrival_secs <= position);
        self.capture
            .feed(from..end, ingest, |_, _, _| ControlFlow::Continue(()));
        for c in self.capture.chunks.get(from..end).unwrap_or_default() {
            tap(ingest, c.port, c.arrival_secs, &c.bytes);
        }
        self.index = end;
        position
    }

    pub(super) fn set_paused(&mut self, paused: bool) {
        self.paused = paused;
    }

    pub(super) fn set_speed(&mut self, speed: f64) {
        self.speed = clamp_speed(speed);
    }

    /// Moves to `position_secs`: returns a new pipeline for the ingest's model that starts
    /// [`PREROLL_SECS`] before it, with the assignments made before that start.
    pub(super) fn seek(&mut self, position_secs: f64, ingest: &Ingest) -> Ingest {
        let pos = position_secs.clamp(0.0, self.capture.duration_secs());
        let from = (pos - PREROLL_SECS).max(0.0);
        let mut fresh = Ingest::new(
            self.capture.ingest_ports(),
            *ingest.model(),
            IngestConfig::default(),
        );
        self.index = self
            .capture
            .chunks
            .partition_point(|c| c.arrival_secs < from);
        self.capture
            .apply_assignments_before(self.index, &mut fresh);
        self.position_secs = pos;
        fresh
    }

    /// True once the clock has stopped at [`END_HOLD_SECS`] past the end.
    pub(super) fn clock_stopped(&self) -> bool {
        self.position_secs >= self.capture.duration_secs() + END_HOLD_SECS
    }

    pub(super) fn status(&self) -> ReplayStatus {
        ReplayStatus {
            position_secs: self.position_secs.min(self.capture.duration_secs()),
            duration_secs: self.capture.duration_secs(),
            paused: self.paused,
            speed: self.speed,
            finished: self.index >= self.capture.chunks.len(),
        }
    }
}

/// A replay speed within [`SPEED_RANGE`].
fn clamp_speed(speed: f64) -> f64 {
    speed.clamp(*SPEED_RANGE.start(), *SPEED_RANGE.end())
}
