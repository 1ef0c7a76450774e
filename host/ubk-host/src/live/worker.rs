//! The pipeline thread: takes the source's bytes and events, applies the handle's controls,
//! solves, and publishes frames and status.

use super::board_run::BoardRuns;
use super::calibrate::{CalibrationRun, DirectedSubject, Event};
use super::commands::BoardCommands;
use super::raw_tap::RawTap;
use super::recorder::Recorder;
use super::source::{Feed, Opened};
use super::{CalibrationState, Control, FRAME_QUEUE_CAP, Published, Waker, status};
use crate::ingest::{Ingest, IngestConfig, IngestNotice};
use crate::pipeline::BodyFrame;
use crate::port_event::PortEventKind;
use crate::serial::PortEvent;
use crate::smooth::live::LiveSmoother;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use ubk_core::model::BodyModel;
use ubk_proto::Streams;

/// How long the worker waits for the next port event before it polls anyway.
const EVENT_WAIT: Duration = Duration::from_millis(5);
/// A replay's clock ticks this often…
const REPLAY_TICK: Duration = Duration::from_millis(5);
/// …and once it has stopped past the end, only this often (to take controls: a seek or
/// a new speed).
const STOPPED_REPLAY_TICK: Duration = Duration::from_millis(50);
/// Status is published at least this often…
const STATUS_EVERY: Duration = Duration::from_millis(100);
/// …and, with new frames, at most this often.
const STATUS_AT_MOST: Duration = Duration::from_millis(50);

/// What the worker shares with the handle.
pub(super) struct Shared {
    pub(super) published: super::Shared<Published>,
    pub(super) waker: Arc<Mutex<Option<Waker>>>,
    pub(super) control: Receiver<Control>,
    pub(super) stop: Arc<AtomicBool>,
    /// Session time zero.
    pub(super) epoch: Instant,
}

pub(super) struct Worker {
    shared: Shared,
    ingest: Ingest,
    model: BodyModel,
    commands: BoardCommands,
    recorder: Option<Recorder>,
    /// Per port, why it could not be opened or was lost, until it opens again.
    port_errors: Vec<Option<String>>,
    /// The sensors' own readings, for the calibration and the boards' runs.
    tap: RawTap,
    calibration: Option<CalibrationRun>,
    board_runs: BoardRuns,
    /// The simulated subject's director while it follows the calibration.
    director: Option<Arc<dyn DirectedSubject>>,
    /// The simulated subject's director, followed or not.
    sim_director: Option<Arc<dyn DirectedSubject>>,
    /// The live smoother, when on (off: frames are published as solved).
    smoother: Option<LiveSmoother>,
}

impl Worker {
    pub(super) fn new(opened: &Opened, streams: Streams, shared: Shared) -> Self {
        Self {
            ingest: Ingest::new(opened.ports.clone(), opened.model, IngestConfig::default()),
            model: opened.model,
            commands: BoardCommands::new(opened.commands.clone(), streams),
            recorder: None,
            port_errors: vec![None; opened.ports.len()],
            tap: RawTap::new(opened.ports.len()),
            calibration: None,
            board_runs: BoardRuns::new(opened.ports.len()),
            director: opened.director.clone(),
            sim_director: opened.director.clone(),
            smoother: None,
            shared,
        }
    }

    fn now_secs(&self) -> f64 {
        self.shared.epoch.elapsed().as_secs_f64()
    }

    pub(super) fn run(mut self, mut feed: Feed) {
        let mut frames = Vec::new();
        let mut last_status = Instant::now() - STATUS_EVERY;
        let mut last_wall = Instant::now();
        while !self.shared.stop.load(Ordering::Relaxed) {
            self.handle_controls(&mut feed);
            let now_secs = match &mut feed {
                Feed::Serial(rx) => {
                    match rx.recv_timeout(EVENT_WAIT) {
                        Ok(ev) => self.on_event(ev),
                        Err(RecvTimeoutError::Timeout) => {}
                        Err(RecvTimeoutError::Disconnected) => break,
                    }
                    while let Ok(ev) = rx.try_recv() {
                        self.on_event(ev);
                    }
                    self.now_secs()
                }
                Feed::Replay(r) => {
                    let wall = Instant::now();
                    let tap = &mut self.tap;
                    let position = r.advance(
                        (wall - last_wall).as_secs_f64(),
                        &mut self.ingest,
                        |ingest, port, t, bytes| {
                            let segment = ingest.ports().get(port).and_then(|p| p.segment);
                            tap.push_bytes(port, t, bytes, segment, |_| {});
                        },
                    );
                    last_wall = wall;
                    std::thread::sleep(if r.clock_stopped() {
                        STOPPED_REPLAY_TICK
                    } else {
                        REPLAY_TICK
                    });
                    position
                }
            };
            self.follow_notices();
            self.commands.ask_again(&self.ingest, now_secs);
            self.ingest.poll(now_secs, &mut frames);
            self.follow_gyro_bias(now_secs);
            self.follow_board_runs(now_secs);
            self.follow_calibration(now_secs, &frames);
            if let Some(s) = &mut self.smoother {
                s.set_model(self.ingest.model());
                smooth_in_place(s, &mut frames);
            }
            let new_frames = !frames.is_empty();
            self.publish_frames(&mut frames);
            if (last_status.elapsed() >= STATUS_EVERY || new_frames)
                && last_status.elapsed() >= STATUS_AT_MOST
            {
                self.publish_status(now_secs, &feed);
                last_status = Instant::now();
            }
            if new_frames
                && let Ok(w) = self.shared.waker.lock()
                && let Some(w) = w.as_ref()
            {
                w();
            }
        }
        self.finish_recording();
    }

    fn port_name(&self, port: usize) -> String {
        self.ingest
            .ports()
            .get(port)
            .map_or_else(|| format!("port {port}"), |p| p.name.clone())
    }

    fn show_error(&self, text: String) {
        if let Ok(mut p) = self.shared.published.lock() {
            p.push_error(text);
        }
    }

    fn set_port_error(&mut self, port: usize, error: Option<String>) {
        if let Some(e) = self.port_errors.get_mut(port) {
            *e = error;
        }
    }

    fn on_event(&mut self, ev: PortEvent) {
        match ev {
            PortEvent::Opened { port, at } => {
                let segment = self.ingest.ports().get(port).and_then(|p| p.segment);
                self.tap.port_reset(port, segment);
                self.set_port_error(port, None);
                self.commands.port_opened(port);
                let t = self.session_secs(at);
                self.port_event(port, t, PortEventKind::Connected);
            }
            PortEvent::OpenFailed { port, reason } => {
                self.show_error(format!("{}: {reason}", self.port_name(port)));
                self.set_port_error(port, Some(reason));
            }
            PortEvent::Closed { port, reason, at } => {
                let segment = self.ingest.ports().get(port).and_then(|p| p.segment);
                self.tap.port_reset(port, segment);
                self.board_runs.port_closed(port);
                self.show_error(format!("{}: link lost: {reason}", self.port_name(port)));
                self.set_port_error(port, Some(format!("link lost: {reason}")));
                let t = self.session_secs(at);
                self.port_event(port, t, PortEventKind::Disconnected(reason));
            }
            PortEvent::Bytes {
                port,
                arrival,
                bytes,
            } => {
                let t = self.session_secs(arrival);
                if let Some(r) = &mut self.recorder
                    && let Err(e) = r.write_chunk(port, t, &bytes)
                {
                    self.recording_failed(&e);
                }
                self.ingest.push_bytes(port, t, &bytes);
                let segment = self.ingest.ports().get(port).and_then(|p| p.segment);
                let runs = &mut self.board_runs;
                let now_secs = self.shared.epoch.elapsed().as_secs_f64();
                self.tap.push_bytes(port, t, &bytes, segment, |m| {
                    runs.on_message(port, m, now_secs);
                });
                self.follow_notices();
            }
        }
    }

    /// Records `event` at session time `t_secs` and applies it to the pipeline, in that
    /// order, as a replay of the recording will ([`crate::capture::Capture::feed`]).
    fn port_event(&mut self, port: usize, t_secs: f64, event: PortEventKind) {
        self.record_event_at(port, t_secs, &event.to_text());
        self.ingest.apply_event(port, t_secs, &event);
    }

    /// Session time of an instant the serial threads stamped.
    fn session_secs(&self, at: Instant) -> f64 {
        at.saturating_duration_since(self.shared.epoch)
            .as_secs_f64()
    }

    /// What the pipeline decided goes into the recording (an assignment from a hello) and
    /// before the user (a board that rebooted).
    fn follow_notices(&mut self) {
        for notice in self.ingest.take_notices() {
            match notice {
                IngestNotice::Assigned { port, segment } => {
                    self.record_event(port, &PortEventKind::Assigned(segment).to_text());
                }
                IngestNotice::ClockRestarted { port } => {
                    self.record_event(port, "clock restarted");
                    self.show_error(format!(
                        "{}: the board restarted (its clock stepped back); tracking resumed",
                        self.port_name(port)
                    ));
                }
            }
        }
    }

    fn record_event(&mut self, port: usize, text: &str) {
        let now_secs = self.now_secs();
        self.record_event_at(port, now_secs, text);
    }

    fn record_event_at(&mut self, port: usize, t_secs: f64, text: &str) {
        if let Some(r) = &mut self.recorder
            && let Err(e) = r.write_event(port, t_secs, text)
        {
            self.recording_failed(&e);
        }
    }

    /// A write failed: the recording stops at once, keeping what was written, and the error
    /// is published where the caller sees it (the recording status and the errors).
    fn recording_failed(&mut self, error: &crate::capture::CaptureError) {
        let Some(r) = self.recorder.take() else {
            return;
        };
        let status = r.fail(error, self.now_secs());
        self.publish_recording_failure(status);
    }

    fn publish_recording_failure(&self, status: super::RecordingStatus) {
        let text = status.error.clone().unwrap_or_default();
        if let Ok(mut p) = self.shared.published.lock() {
            p.recording = Some(status);
            p.push_error(text);
        }
    }

    /// Ends the recording: every port's counters go in as a last event, then the file is
    /// synced and closed.
    fn finish_recording(&mut self) {
        if self.recorder.is_none() {
            return;
        }
        for port in 0..self.ingest.ports().len() {
            let text = self.ingest.ports().get(port).map(status::counters_text);
            if let Some(text) = text {
                self.record_event(port, &text);
            }
        }
        let now_secs = self.now_secs();
        match self.recorder.take().map(|r| r.finish(now_secs)) {
            Some(Err(status)) => self.publish_recording_failure(status),
            Some(Ok(())) => {
                if let Ok(mut p) = self.shared.published.lock() {
                    p.recording = None;
                }
            }
            // A failed write during the counters already published its failure.
            None => {}
        }
    }

    fn handle_controls(&mut self, feed: &mut Feed) {
        while let Ok(c) = self.shared.control.try_recv() {
            match c {
                Control::Assign(port, segment) => {
                    let now_secs = self.now_secs();
                    self.port_event(port, now_secs, PortEventKind::Assigned(segment));
                }
                Control::StopStreaming => {
                    for port in 0..self.ingest.ports().len() {
                        if self.board_runs.active(port) {
                            self.board_runs.port_closed(port);
                            self.commands.set_busy(port, false);
                        }
                    }
                    let now_secs = self.now_secs();
                    self.follow_board_runs(now_secs);
                    self.commands.stop_streaming();
                }
                Control::Calibrate(plan) => {
                    let now_secs = self.now_secs();
                    self.calibration = Some(CalibrationRun::new(
                        plan,
                        *self.ingest.model(),
                        now_secs,
                        self.director.clone(),
                    ));
                    self.publish_calibration(now_secs);
                }
                Control::SubjectFollows(follows) => {
                    self.director = if follows {
                        self.sim_director.clone()
                    } else {
                        None
                    };
                }
                Control::CalibrateBoard(port, motion_secs) => {
                    if matches!(feed, Feed::Replay(_)) {
                        self.show_error(format!(
                            "{}: a replay has no board to calibrate",
                            self.port_name(port)
                        ));
                    } else if self.board_runs.start(port, motion_secs) {
                        self.commands.set_busy(port, true);
                    }
                }
                Control::StartRecording(w, path, t0_secs) => {
                    self.recorder = Some(Recorder::new(w, path, t0_secs));
                    // The header's segments come from the last published status, which may
                    // be a moment behind: the recording starts with what the pipeline uses.
                    let assigned: Vec<_> = self
                        .ingest
                        .ports()
                        .iter()
                        .enumerate()
                        .filter_map(|(port, p)| p.segment.map(|s| (port, s)))
                        .collect();
                    for (port, segment) in assigned {
                        self.record_event(port, &PortEventKind::Assigned(segment).to_text());
                    }
                    self.commands.ask_for_hellos(&self.ingest);
                }
                Control::StopRecording => self.finish_recording(),
                Control::Paused(paused) => {
                    if let Feed::Replay(r) = feed {
                        r.set_paused(paused);
                    }
                }
                Control::SmoothLag(lag) => {
                    self.smoother = lag.map(|lag| {
                        LiveSmoother::new(
                            lag,
                            IngestConfig::default().rate_hz,
                            *self.ingest.model(),
                        )
                    });
                }
                Control::Speed(speed) => {
                    if let Feed::Replay(r) = feed {
                        r.set_speed(speed);
                    }
                }
                Control::Seek(pos) => {
                    if let Feed::Replay(r) = feed {
                        self.ingest = r.seek(pos, &self.ingest);
                        self.tap = RawTap::new(self.ingest.ports().len());
                    }
                }
            }
        }
    }

    /// Follows the gyro-bias round; a recording keeps each board's final answer next to its
    /// bytes, for whoever replays it.
    fn follow_gyro_bias(&mut self, now_secs: f64) {
        let answers = self.ingest.take_answers();
        for (port, outcome) in self.commands.follow_gyro_bias(answers, now_secs) {
            self.record_event(port, &format!("gyro bias: {outcome}"));
        }
    }

    fn publish_frames(&mut self, frames: &mut Vec<BodyFrame>) {
        if frames.is_empty() {
            return;
        }
        if let Ok(mut p) = self.shared.published.lock() {
            p.latest = frames.last().copied();
            p.frames.extend(frames.drain(..));
            while p.frames.len() > FRAME_QUEUE_CAP {
                p.frames.pop_front();
            }
        }
        frames.clear();
    }

    /// Moves the calibration on: the clock (countdowns), then each new frame with the
    /// sensors' readings at its instant; a finished calibration's model goes into use.
    fn follow_calibration(&mut self, now_secs: f64, frames: &[BodyFrame]) {
        let Some(run) = &mut self.calibration else {
            if let Some(f) = frames.last() {
                self.tap.trim(f.t_secs);
            }
            return;
        };
        let mut events = Vec::new();
        events.extend(run.tick(now_secs));
        for f in frames {
            events.extend(run.push(f.t_secs, self.tap.sample_at(f.t_secs)));
            events.extend(run.tick(now_secs));
        }
        if let Some(f) = frames.last() {
            self.tap.trim(f.t_secs);
        }
        for e in events {
            match e {
                Event::FirstHold(hold_secs) => {
                    self.commands
                        .start_gyro_bias(&self.ingest, hold_secs, now_secs);
                }
                Event::Finished(result) => {
                    self.calibration = None;
                    let state = match result {
                        Ok(applied) => {
                            self.model = applied.model;
                            self.ingest.set_model(applied.model);
                            self.ingest.set_alignment(applied.alignment);
                            CalibrationState::Done(Box::new(applied.report))
                        }
                        Err(why) => CalibrationState::Failed(why),
                    };
                    if let Ok(mut p) = self.shared.published.lock() {
                        p.calibration = state;
                        p.model = Some(self.model);
                    }
                }
            }
        }
        if !frames.is_empty() || self.calibration.is_some() {
            self.publish_calibration(now_secs);
        }
    }

    fn publish_calibration(&self, now_secs: f64) {
        if let Some(run) = &self.calibration
            && let Ok(mut p) = self.shared.published.lock()
        {
            p.calibration = run.state(now_secs);
        }
    }

    /// Writes the boards' runs' frames to their ports; a finished run frees its board.
    fn follow_board_runs(&mut self, now_secs: f64) {
        for (port, out) in self.board_runs.poll(now_secs) {
            for frame in out {
                self.commands.send_frame(port, frame);
            }
        }
        for port in 0..self.ingest.ports().len() {
            if !self.board_runs.active(port) {
                self.commands.set_busy(port, false);
            }
        }
    }

    fn publish_status(&mut self, now_secs: f64, feed: &Feed) {
        let replay = match feed {
            Feed::Replay(r) => Some(r.status()),
            Feed::Serial(_) => None,
        };
        let mut boards = status::board_statuses(
            &self.ingest,
            &self.commands,
            &self.port_errors,
            replay.is_some(),
            now_secs,
        );
        for (port, b) in boards.iter_mut().enumerate() {
            b.sensor_calibration = self.board_runs.status(port, now_secs);
        }
        // Recording time is wall time, also while a replay is recorded.
        let wall_secs = self.now_secs();
        let recording = self.recorder.as_ref().map(|r| r.status(wall_secs, None));
        if let Ok(mut p) = self.shared.published.lock() {
            p.boards = boards;
            if recording.is_some() {
                p.recording = recording;
            }
            p.replay = replay;
        }
    }
}

/// Replaces `frames` by what the smoother gives out for them (`lag` frames later).
fn smooth_in_place(smoother: &mut LiveSmoother, frames: &mut Vec<BodyFrame>) {
    let input = std::mem::take(frames);
    frames.extend(input.into_iter().filter_map(|f| smoother.push(f)));
}
