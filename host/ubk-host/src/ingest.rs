//! The synchronous heart of the host pipeline: bytes from each port in, solved frames out.
//!
//! Per port: the streaming decoder (ubk-proto), board identification by hello, the board
//! clock mapped to host time ([`crate::clock_sync`]). Per segment: a [`Timeline`] channel.
//! Frames are solved on a fixed grid of host instants (the stream rate): a tick is solved as
//! soon as every live channel has a sample at or after it — so the latency from the last
//! needed byte to the solved frame is just decode + interpolate + IK — or after
//! [`IngestConfig::max_wait_secs`] at the latest, with the missing channels flagged as gaps.
//!
//! The same code runs live (threads feed it), offline over a recording, and in the
//! evaluations; it never looks at a clock itself — the caller passes `now_secs`.

use crate::calibration::{CalibrationCollector, CalibrationOutcome};
use crate::clock_sync::{ClockSync, ClockSyncConfig, MicrosUnwrapper};
use crate::pipeline::{BodyFrame, FrameSolver, SensorStates};
use crate::port_event::PortEventKind;
use crate::sample_loss::SampleLoss;
use crate::timeline::{TimedOrientation, Timeline, TimelineConfig};
use ubk_core::calib::StaticPose;
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::Quat;
use ubk_proto::{Decoder, DecoderStats, Hello, Message, SampleFlags, Status};

/// Tuning of [`Ingest`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IngestConfig {
    /// Rate of the solved frames, Hz.
    pub rate_hz: f64,
    /// Longest wait for a late channel before a tick is solved without it, seconds.
    pub max_wait_secs: f64,
    /// A channel with no arrival for this long is not waited for, seconds.
    pub silent_after_secs: f64,
    /// Timeline tuning.
    pub timeline: TimelineConfig,
    /// Clock-sync tuning.
    pub clock: ClockSyncConfig,
}

impl Default for IngestConfig {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            max_wait_secs: 0.1,
            silent_after_secs: 0.05,
            timeline: TimelineConfig::default(),
            clock: ClockSyncConfig::default(),
        }
    }
}

/// Most command answers kept for [`Ingest::take_answers`] (older ones are dropped: a
/// caller that never takes them, such as an offline solve, does not grow the queue).
const ANSWER_QUEUE_CAP: usize = 64;

/// Most notices kept for [`Ingest::take_notices`] (bounded for the same reason).
const NOTICE_QUEUE_CAP: usize = 64;

/// A board clock that steps back by more than this restarted (a reboot, or its clock was
/// set), seconds. Smaller backward steps are reordering and are left to the timeline.
pub const CLOCK_RESTART_SECS: f64 = 0.5;

/// Something the pipeline decided that whoever runs it may want to record or show.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IngestNotice {
    /// The port's samples are now used for `segment` (from the board's hello).
    Assigned {
        /// Port index.
        port: usize,
        /// The segment.
        segment: Segment,
    },
    /// The board's clock stepped back: it rebooted. Its clock mapping and its segment's
    /// history started over.
    ClockRestarted {
        /// Port index.
        port: usize,
    },
}

/// A board's answer to a command, from one port: an [`Ack`](ubk_proto::Ack), a
/// [`Nack`](ubk_proto::Nack), or a [`Message::Calibration`] (the data that follows the ack of
/// a calibration read or a gyro-bias capture). Whoever sent the command matches it with the
/// command's typed [`ubk_proto::request::Exchange`], which combines ack and data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandAnswer {
    /// The port it came from.
    pub port: usize,
    /// The message.
    pub message: Message,
}

/// What the pipeline knows about one port.
#[derive(Debug, Clone)]
pub struct PortState {
    /// The port's name (path).
    pub name: String,
    /// The last hello.
    pub hello: Option<Hello>,
    /// The segment its samples are used for.
    pub segment: Option<Segment>,
    /// Segment fixed by the user (not overridden by the hello's name).
    pub segment_fixed: bool,
    /// The port is open.
    pub open: bool,
    /// Times the port was (re)opened.
    pub opens: u32,
    /// Host time of the last sample.
    pub last_sample_secs: Option<f64>,
    /// Samples decoded.
    pub samples: u64,
    /// Last status message.
    pub status: Option<Status>,
    /// Last sample's flags.
    pub flags: SampleFlags,
    /// Decoder counters accumulated over reconnects.
    pub stats: DecoderStats,
    /// Samples received and lost (from the board clock), across reconnects.
    pub loss: SampleLoss,
    /// Times the board's clock restarted (reboots seen in its timestamps).
    pub clock_restarts: u32,
    /// The clock mapping.
    pub clock: ClockSync,
    decoder: Decoder,
    unwrap: MicrosUnwrapper,
    recent: std::collections::VecDeque<f64>,
}

impl PortState {
    fn new(name: String, segment: Option<Segment>, clock: ClockSyncConfig) -> Self {
        Self {
            name,
            hello: None,
            segment,
            segment_fixed: segment.is_some(),
            open: false,
            opens: 0,
            last_sample_secs: None,
            samples: 0,
            status: None,
            flags: SampleFlags::EMPTY,
            stats: DecoderStats::default(),
            loss: SampleLoss::default(),
            clock_restarts: 0,
            clock: ClockSync::new(clock),
            decoder: Decoder::new(),
            unwrap: MicrosUnwrapper::default(),
            recent: std::collections::VecDeque::new(),
        }
    }

    /// Decoder counters, including the current connection's.
    pub fn total_stats(&self) -> DecoderStats {
        let c = self.decoder.stats();
        let mut s = self.stats;
        s.bytes += c.bytes;
        s.messages = s.messages.saturating_add(c.messages);
        s.crc_errors = s.crc_errors.saturating_add(c.crc_errors);
        s.oversize_frames = s.oversize_frames.saturating_add(c.oversize_frames);
        s.malformed_frames = s.malformed_frames.saturating_add(c.malformed_frames);
        s.bad_messages = s.bad_messages.saturating_add(c.bad_messages);
        s.missed_samples = s.missed_samples.saturating_add(c.missed_samples);
        s.duplicate_samples = s.duplicate_samples.saturating_add(c.duplicate_samples);
        s
    }

    /// Samples received in the last second before `now_secs` (the measured rate, Hz).
    pub fn rate_hz(&self, now_secs: f64) -> f64 {
        self.recent.iter().filter(|t| **t >= now_secs - 1.0).count() as f64
    }
}

/// What the IK was given at one solved tick: every sensor's orientation as the timeline
/// interpolated it (before a two-pose heading alignment, which the solver applies), and
/// which of them were not genuine interpolations. Kept only when asked
/// ([`Ingest::keep_sensor_frames`]): a calibration step that needs the readings themselves
/// (the solved pose has already been bent onto the model's hinges) takes them from here,
/// so that it sees exactly what the solve saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorFrame {
    /// The tick's time, seconds (the [`BodyFrame::t_secs`] of the frame solved from it).
    pub t_secs: f64,
    /// Every sensor's `world_from_sensor` at `t_secs`.
    pub world_from_sensor: SegmentMap<Quat>,
    /// Per sensor: not a genuine interpolation (as [`BodyFrame::gaps`]).
    pub gaps: SegmentMap<bool>,
}

/// The pipeline state. See the module docs.
#[derive(Debug, Clone)]
pub struct Ingest {
    config: IngestConfig,
    ports: Vec<PortState>,
    timeline: Timeline,
    solver: FrameSolver,
    next_tick: Option<f64>,
    first_data_secs: Option<f64>,
    last_arrival: SegmentMap<Option<f64>>,
    mag_disturbed: SegmentMap<bool>,
    /// Per segment: the last sample's rest flag.
    rest: SegmentMap<bool>,
    calibration: Option<CalibrationCollector>,
    calibration_outcome: Option<CalibrationOutcome>,
    frames_solved: u64,
    answers: std::collections::VecDeque<CommandAnswer>,
    notices: std::collections::VecDeque<IngestNotice>,
    /// The IK's inputs per solved tick, while [`Ingest::keep_sensor_frames`] is on.
    sensor_frames: Option<Vec<SensorFrame>>,
}

impl Ingest {
    /// A pipeline for `ports` (names and optional fixed segments) and `model`.
    pub fn new(
        ports: Vec<(String, Option<Segment>)>,
        model: BodyModel,
        config: IngestConfig,
    ) -> Self {
        Self {
            ports: ports
                .into_iter()
                .map(|(n, s)| PortState::new(n, s, config.clock))
                .collect(),
            timeline: Timeline::new(Segment::COUNT, config.timeline),
            solver: FrameSolver::new(model),
            next_tick: None,
            first_data_secs: None,
            last_arrival: SegmentMap::splat(None),
            mag_disturbed: SegmentMap::splat(false),
            rest: SegmentMap::splat(false),
            calibration: None,
            calibration_outcome: None,
            frames_solved: 0,
            answers: std::collections::VecDeque::new(),
            notices: std::collections::VecDeque::new(),
            sensor_frames: None,
            config,
        }
    }

    /// Keeps (or stops keeping) every solved tick's input ([`SensorFrame`]) until taken.
    pub fn keep_sensor_frames(&mut self, keep: bool) {
        self.sensor_frames = keep.then(|| self.sensor_frames.take().unwrap_or_default());
    }

    /// The inputs kept since the last call, in tick order (empty unless kept).
    pub fn take_sensor_frames(&mut self) -> Vec<SensorFrame> {
        self.sensor_frames
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default()
    }

    /// The ports.
    pub fn ports(&self) -> &[PortState] {
        &self.ports
    }

    /// The body model in use.
    pub fn model(&self) -> &BodyModel {
        self.solver.model()
    }

    /// Replaces the body model (keeps everything else).
    pub fn set_model(&mut self, model: BodyModel) {
        self.solver.set_model(model);
    }

    /// Frames solved so far.
    pub fn frames_solved(&self) -> u64 {
        self.frames_solved
    }

    /// Assigns `segment` to `port` (and takes it from any other port).
    pub fn assign_segment(&mut self, port: usize, segment: Segment) {
        for (i, p) in self.ports.iter_mut().enumerate() {
            if i != port && p.segment == Some(segment) {
                p.segment = None;
                p.segment_fixed = false;
            }
        }
        if let Some(p) = self.ports.get_mut(port) {
            p.segment = Some(segment);
            p.segment_fixed = true;
        }
        self.timeline.clear(segment.index());
    }

    /// The port was opened (again): the board may have rebooted, so its decoder and clock
    /// mapping start over.
    pub fn port_opened(&mut self, port: usize) {
        let Some(p) = self.ports.get_mut(port) else {
            return;
        };
        let stats = p.total_stats();
        p.stats = stats;
        p.decoder = Decoder::new();
        p.unwrap.reset();
        p.clock.reset();
        p.open = true;
        p.opens += 1;
        if let Some(s) = p.segment {
            self.timeline.clear(s.index());
        }
    }

    /// The port closed or vanished.
    pub fn port_closed(&mut self, port: usize) {
        if let Some(p) = self.ports.get_mut(port) {
            p.open = false;
        }
    }

    /// Applies a port event at host time `arrival_secs`: the live session calls this for
    /// what its serial threads report, and a recording's events are replayed through it
    /// ([`crate::capture::Capture::feed`]), so both go through the same state changes.
    pub fn apply_event(&mut self, port: usize, _arrival_secs: f64, event: &PortEventKind) {
        match event {
            PortEventKind::Connected => self.port_opened(port),
            PortEventKind::Disconnected(_) => self.port_closed(port),
            PortEventKind::Assigned(segment) => {
                if self
                    .ports
                    .get(port)
                    .is_some_and(|p| p.segment != Some(*segment))
                {
                    self.assign_segment(port, *segment);
                }
            }
            PortEventKind::Note(_) => {}
        }
    }

    /// The open ports whose board has not said who it is (no hello yet).
    pub fn unidentified_ports(&self) -> Vec<usize> {
        self.ports
            .iter()
            .enumerate()
            .filter(|(_, p)| p.open && p.hello.is_none())
            .map(|(i, _)| i)
            .collect()
    }

    /// What the pipeline decided since the last call (assignments, clock restarts), oldest
    /// first.
    pub fn take_notices(&mut self) -> Vec<IngestNotice> {
        self.notices.drain(..).collect()
    }

    fn notice(&mut self, notice: IngestNotice) {
        if self.notices.len() >= NOTICE_QUEUE_CAP {
            self.notices.pop_front();
        }
        self.notices.push_back(notice);
    }

    fn segment_free(&self, segment: Segment) -> bool {
        self.ports.iter().all(|p| p.segment != Some(segment))
    }

    fn on_hello(&mut self, port: usize, hello: Hello) {
        let by_name = Segment::ALL
            .into_iter()
            .find(|s| s.name() == hello.name.as_str());
        let fixed = self.ports.get(port).is_some_and(|p| p.segment_fixed);
        let current = self.ports.get(port).and_then(|p| p.segment);
        if !fixed && current.is_none() {
            let choice = by_name
                .filter(|s| self.segment_free(*s))
                .or_else(|| Segment::ALL.into_iter().find(|s| self.segment_free(*s)));
            if let Some(p) = self.ports.get_mut(port) {
                p.segment = choice;
            }
            if let Some(segment) = choice {
                self.notice(IngestNotice::Assigned { port, segment });
            }
        }
        if let Some(p) = self.ports.get_mut(port) {
            p.hello = Some(hello);
        }
    }

    /// Bytes from `port` that arrived at host time `arrival_secs`.
    pub fn push_bytes(&mut self, port: usize, arrival_secs: f64, mut bytes: &[u8]) {
        if port >= self.ports.len() {
            return;
        }
        loop {
            let next = self.ports[port].decoder.feed(&mut bytes);
            let Some(result) = next else { break };
            let Ok(message) = result else { continue };
            match message {
                Message::Hello(h) => self.on_hello(port, h),
                Message::Status(s) => self.ports[port].status = Some(s),
                Message::Sample(s) => self.on_sample(port, arrival_secs, &s),
                Message::Ack(_) | Message::Nack(_) | Message::Calibration(_) => {
                    self.on_answer(port, message);
                }
                _ => {}
            }
        }
    }

    fn on_answer(&mut self, port: usize, message: Message) {
        if self.answers.len() >= ANSWER_QUEUE_CAP {
            self.answers.pop_front();
        }
        self.answers.push_back(CommandAnswer { port, message });
    }

    /// The acks, nacks and calibrations decoded since the last call, oldest first.
    pub fn take_answers(&mut self) -> Vec<CommandAnswer> {
        self.answers.drain(..).collect()
    }

    /// The board on `port` restarted its clock: its mapping and its segment's history (in
    /// the old clock) start over, as after a reconnect.
    fn clock_restarted(&mut self, port: usize) {
        let Some(p) = self.ports.get_mut(port) else {
            return;
        };
        p.unwrap.reset();
        p.clock.reset();
        p.loss.restart();
        p.clock_restarts += 1;
        if let Some(s) = p.segment {
            self.timeline.clear(s.index());
        }
        self.notice(IngestNotice::ClockRestarted { port });
    }

    fn on_sample(&mut self, port: usize, arrival_secs: f64, s: &ubk_proto::Sample) {
        let mut board_secs = self.ports[port].unwrap.unwrap(s.t_micros) as f64 * 1e-6;
        if self.ports[port]
            .loss
            .last_board_secs()
            .is_some_and(|last| board_secs < last - CLOCK_RESTART_SECS)
        {
            self.clock_restarted(port);
            board_secs = self.ports[port].unwrap.unwrap(s.t_micros) as f64 * 1e-6;
        }
        let p = &mut self.ports[port];
        p.loss.observe(board_secs);
        p.clock.observe(board_secs, arrival_secs);
        let Some(t_secs) = p.clock.host_secs(board_secs) else {
            return;
        };
        p.samples += 1;
        p.last_sample_secs = Some(arrival_secs);
        p.flags = s.flags;
        p.recent.push_back(arrival_secs);
        while p.recent.front().is_some_and(|t| *t < arrival_secs - 1.0) {
            p.recent.pop_front();
        }
        let wire = s.world_from_sensor.unpack().to_wxyz();
        let q = nalgebra::Quaternion::new(
            f64::from(wire[0]),
            f64::from(wire[1]),
            f64::from(wire[2]),
            f64::from(wire[3]),
        );
        let norm = q.norm();
        if !(norm.is_finite() && norm > 0.5) {
            return;
        }
        let world_from_sensor = Quat::new_unchecked(q / norm);
        let Some(segment) = p.segment else { return };
        self.mag_disturbed[segment] = s.flags.contains(SampleFlags::MAG_DISTURBED);
        self.rest[segment] = s.flags.contains(SampleFlags::REST);
        self.last_arrival[segment] = Some(arrival_secs);
        self.first_data_secs.get_or_insert(arrival_secs);
        self.timeline.push(
            segment.index(),
            TimedOrientation {
                t_secs,
                world_from_sensor,
            },
        );
    }

    /// Sets the per-sensor heading alignment of a two-pose calibration
    /// (`calibration::two_pose_outcome`), applied to every reading before the IK.
    pub fn set_alignment(&mut self, alignment: SegmentMap<Quat>) {
        self.solver.set_alignment(alignment);
    }

    /// Starts collecting a static-pose calibration over `hold_secs` of frames, with the
    /// subject holding `pose`.
    pub fn start_calibration(&mut self, hold_secs: f64, pose: StaticPose) {
        self.calibration = Some(CalibrationCollector::new(hold_secs, pose));
        self.calibration_outcome = None;
    }

    /// The calibration in progress (progress 0–1 and stillness so far).
    pub fn calibration_progress(&self) -> Option<(f64, bool)> {
        self.calibration.as_ref().map(|c| (c.progress(), c.still()))
    }

    /// Takes the outcome of a finished calibration (its mounts are already in use).
    pub fn take_calibration_outcome(&mut self) -> Option<CalibrationOutcome> {
        self.calibration_outcome.take()
    }

    fn channel_live(&self, s: Segment, now_secs: f64) -> bool {
        self.last_arrival[s].is_some_and(|t| now_secs - t <= self.config.silent_after_secs)
    }

    /// Solves every tick that is ready at host time `now_secs`, appending the frames.
    pub fn poll(&mut self, now_secs: f64, out: &mut Vec<BodyFrame>) {
        let period = 1.0 / self.config.rate_hz.max(1.0);
        if self.next_tick.is_none() {
            let Some(first) = self.first_data_secs else {
                return;
            };
            let have = Segment::ALL
                .iter()
                .filter(|s| self.timeline.newest_secs(s.index()).is_some())
                .count();
            if have < Segment::COUNT && now_secs - first < 0.5 {
                return;
            }
            // Start where every channel present has data.
            let start = Segment::ALL
                .iter()
                .filter_map(|s| self.timeline.oldest_secs(s.index()))
                .fold(f64::NEG_INFINITY, f64::max);
            self.next_tick = Some(start);
        }
        while let Some(t) = self.next_tick {
            let waiting = Segment::ALL.iter().any(|s| {
                self.channel_live(*s, now_secs)
                    && self.timeline.newest_secs(s.index()).is_some_and(|n| n < t)
            });
            if waiting && now_secs < t + self.config.max_wait_secs {
                break;
            }
            if !waiting
                && !Segment::ALL.iter().any(|s| self.channel_live(*s, now_secs))
                && now_secs < t + self.config.max_wait_secs
            {
                break;
            }
            out.push(self.solve_at(t));
            let mut next = t + period;
            if now_secs - next > 1.0 {
                // Far behind (a pause, a long silence): skip ahead instead of flooding, by
                // whole periods, so that every frame stays on one grid (exports rely on it).
                let behind = now_secs - self.config.max_wait_secs - next;
                next += (behind / period).floor() * period;
            }
            self.next_tick = Some(next);
            self.timeline.trim_before(t - 0.2);
        }
    }

    fn solve_at(&mut self, t: f64) -> BodyFrame {
        let mut world_from_sensor = SegmentMap::splat(Quat::identity());
        let mut gaps = SegmentMap::splat(false);
        let model = *self.solver.model();
        for s in Segment::ALL {
            match self.timeline.sample_at(s.index(), t) {
                Some(i) => {
                    world_from_sensor[s] = i.world_from_sensor;
                    gaps[s] = i.gap;
                }
                None => {
                    // Never seen: hold the joint at neutral (the parent's orientation).
                    let parent = s.parent().map_or(Quat::identity(), |p| {
                        model.world_from_segment(p, &world_from_sensor[p])
                    });
                    world_from_sensor[s] = model.world_from_sensor(s, &parent);
                    gaps[s] = true;
                }
            }
        }
        if let Some(c) = &mut self.calibration {
            c.push(t, &world_from_sensor);
            if c.done() {
                let outcome = c.finish(&model);
                if let Some(new_model) = outcome.model {
                    self.solver.set_model(new_model);
                    self.solver.set_alignment(outcome.alignment);
                    self.solver.reset();
                }
                self.calibration_outcome = Some(outcome);
                self.calibration = None;
            }
        }
        self.frames_solved += 1;
        if let Some(kept) = &mut self.sensor_frames {
            kept.push(SensorFrame {
                t_secs: t,
                world_from_sensor,
                gaps,
            });
        }
        self.solver.solve(
            t,
            &world_from_sensor,
            SensorStates {
                gaps,
                mag_disturbed: self.mag_disturbed,
                rest: self.rest,
            },
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_proto::{Ack, MAX_FRAME_LEN, Nack, NackReason, SensorCalibration, encode_frame};

    fn frame(message: &Message) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(message, &mut buf).unwrap_or(0);
        buf[..n].to_vec()
    }

    #[test]
    fn answers_are_handed_out_once_and_the_queue_is_bounded() {
        let model = BodyModel::from_height(1.75).unwrap();
        let mut ingest = Ingest::new(
            vec![("a".into(), None), ("b".into(), None)],
            model,
            IngestConfig::default(),
        );
        let ack = Ack {
            command_id: 16,
            command_type: 0x85,
            t_micros: 5,
        };
        let nack = Nack {
            command_id: 17,
            command_type: 0x85,
            reason: NackReason::NotAtRest,
        };
        let calibration = Message::Calibration(SensorCalibration::NONE);
        ingest.push_bytes(0, 0.0, &frame(&Message::Ack(ack)));
        ingest.push_bytes(0, 0.0, &frame(&calibration));
        ingest.push_bytes(1, 0.0, &frame(&Message::Nack(nack)));
        let answers = ingest.take_answers();
        assert_eq!(
            answers,
            vec![
                CommandAnswer {
                    port: 0,
                    message: Message::Ack(ack)
                },
                // The gyro bias's data, which its typed exchange combines with the ack.
                CommandAnswer {
                    port: 0,
                    message: calibration
                },
                CommandAnswer {
                    port: 1,
                    message: Message::Nack(nack)
                },
            ]
        );
        assert!(ingest.take_answers().is_empty());
        for _ in 0..3 * ANSWER_QUEUE_CAP {
            ingest.push_bytes(0, 0.0, &frame(&Message::Ack(ack)));
        }
        assert_eq!(ingest.take_answers().len(), ANSWER_QUEUE_CAP);
    }
}
