//! The board-calibration procedure as a state machine, independent of the port under it.
//!
//! One run per board: ask who it is ([`Action::GetInfo`]), read the calibration it applies
//! now, start its raw stream and tell it a calibration motion starts
//! ([`Action::StartCalibrationMotion`]: the board blinks, a simulated subject tumbles it),
//! collect the raw counts while the person turns it (from the motion's answer to the end of
//! the motion by the board's own clock, so that neither end of it is lost to a link's delay),
//! fit ([`fit_tumble`]), write the result ([`Action::WriteCalibration`]) and read it back.
//! A fit that is refused, a board that refuses the write, or a read-back that differs ends
//! the run as failed with the reason, and the board keeps the calibration it had.
//!
//! Each command's answer is collected by a typed [`Exchange`] (`ubk_proto::request`): the
//! hello, the calibrations read, the acks of the motion and the write, matched by id and
//! type; a nack, or an answer to another command type with the same id, fails the run.
//!
//! The caller feeds every decoded [`Message`] to [`TumbleRun::on_message`], calls
//! [`TumbleRun::poll`] regularly (it returns the frames to write: commands, and the same
//! command again when its answer is late) and reads [`TumbleRun::phase`]. Times are seconds
//! on any monotonic clock, so the run is tested without a port or a clock.

use super::from_raw::{BoardFit, fit_tumble};
use crate::command_id::CommandIds;
use crate::serial::{command_frame, request_frame};
use ubk_proto::calibration::{CalibrationValues, SensorCalibration};
use ubk_proto::request::{
    Exchange, GetInfo, ReadCalibration, ReplyError, Request, StartCalibrationMotion,
    WriteCalibration,
};
use ubk_proto::{Action, Hello, Message, RawSample, Sensors, Streams};

/// How long the person turns the board, seconds, unless told otherwise.
pub const DEFAULT_MOTION_SECS: f64 = 20.0;
/// The stream rate during the tumble, Hz.
pub const TUMBLE_RATE_HZ: u16 = 200;
/// A command without its answer after this long is sent again, seconds.
pub const ANSWER_TIMEOUT_SECS: f64 = 1.0;
/// Sends of one command before the run gives up.
pub const MAX_SENDS: u32 = 5;
/// The oldest protocol version that keeps a calibration.
pub const MIN_PROTOCOL_VERSION: u16 = 2;
/// After the motion's end by the host's clock, how long the run waits for the board's
/// samples of the motion's last moments (they may still be on their way: a link's buffering,
/// a busy host or board) before it fits what came, seconds.
pub const MOTION_END_GRACE_SECS: f64 = 2.0;

/// Where a run is.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    /// Asking the board for its hello.
    Identify,
    /// Reading the calibration the board applies now.
    ReadBefore,
    /// Telling the board the motion starts.
    StartMotion,
    /// The person turns the board; raw samples are collected until the board's clock says
    /// the motion ended (its samples' times against the motion's answer), or, failing that,
    /// [`MOTION_END_GRACE_SECS`] after `until_secs`.
    Collecting {
        /// When the motion ends, by the host's clock.
        until_secs: f64,
    },
    /// Writing the fitted calibration.
    Writing,
    /// Reading it back.
    Verifying,
    /// Stored and read back equal.
    Done(Box<TumbleReport>),
    /// Ended without a new calibration; the board keeps the one it had.
    Failed(String),
}

/// What a finished run found and stored.
#[derive(Debug, Clone, PartialEq)]
pub struct TumbleReport {
    /// The board's hello at the start.
    pub hello: Hello,
    /// The calibration the board applied before.
    pub before: SensorCalibration,
    /// The fit.
    pub fit: BoardFit,
    /// What the board stores and applies now.
    pub written: SensorCalibration,
    /// The board keeps it in RAM only (lost at power-off).
    pub volatile: bool,
}

/// The command whose answer the run waits for, with its typed exchange.
#[derive(Debug, Clone)]
enum Awaiting {
    Hello(Exchange<GetInfo>),
    Before(Exchange<ReadCalibration>),
    Motion(Exchange<StartCalibrationMotion>),
    Write(Exchange<WriteCalibration>),
    ReadBack(Exchange<ReadCalibration>),
}

/// What an [`Awaiting`] yielded.
enum Answer {
    Hello(Hello),
    Before(SensorCalibration),
    MotionStarted,
    Written,
    ReadBack(SensorCalibration),
}

impl Awaiting {
    fn on_message(&mut self, message: &Message) -> Option<Result<Answer, ReplyError>> {
        Some(match self {
            Self::Hello(x) => x.on_message(message)?.map(Answer::Hello),
            Self::Before(x) => x.on_message(message)?.map(Answer::Before),
            Self::Motion(x) => x.on_message(message)?.map(|()| Answer::MotionStarted),
            Self::Write(x) => x.on_message(message)?.map(|()| Answer::Written),
            Self::ReadBack(x) => x.on_message(message)?.map(Answer::ReadBack),
        })
    }
}

#[derive(Debug, Clone)]
struct Pending {
    awaiting: Awaiting,
    /// The command's name, for the messages.
    name: &'static str,
    /// The command's frame, sent again with the same id when the answer is late.
    frame: Vec<u8>,
    sent_at_secs: f64,
    sends: u32,
}

/// One board's calibration run (see the module docs).
#[derive(Debug, Clone)]
pub struct TumbleRun {
    phase: Phase,
    motion_secs: f64,
    ids: CommandIds,
    pending: Option<Pending>,
    /// Frames queued by a transition, handed out by the next [`TumbleRun::poll`].
    outbox: Vec<Vec<u8>>,
    hello: Option<Hello>,
    before: Option<SensorCalibration>,
    samples: Vec<RawSample>,
    /// The board was asked for its raw stream and not yet to stop it.
    raw_streaming: bool,
    /// When the motion ends by the board's clock, µs (its answer's time plus the motion's
    /// length): the samples up to here are the motion's.
    motion_end_micros: Option<u32>,
    fit: Option<BoardFit>,
    written: Option<SensorCalibration>,
}

impl TumbleRun {
    /// A run whose motion lasts `motion_secs` (clamped to 15–60 s).
    pub fn new(motion_secs: f64) -> Self {
        let motion_secs = if motion_secs.is_finite() {
            motion_secs.clamp(15.0, 60.0)
        } else {
            DEFAULT_MOTION_SECS
        };
        Self {
            phase: Phase::Identify,
            motion_secs,
            ids: CommandIds::board_calibration(),
            pending: None,
            outbox: Vec::new(),
            hello: None,
            before: None,
            samples: Vec::new(),
            raw_streaming: false,
            motion_end_micros: None,
            fit: None,
            written: None,
        }
    }

    /// Where the run is.
    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// The run has ended (done or failed).
    pub fn is_finished(&self) -> bool {
        matches!(self.phase, Phase::Done(_) | Phase::Failed(_))
    }

    /// The motion's progress 0–1 (0 before it starts, 1 after).
    pub fn motion_progress(&self, now_secs: f64) -> f64 {
        match self.phase {
            Phase::Identify | Phase::ReadBefore | Phase::StartMotion => 0.0,
            Phase::Collecting { until_secs } => {
                (1.0 - (until_secs - now_secs) / self.motion_secs).clamp(0.0, 1.0)
            }
            _ => 1.0,
        }
    }

    /// Raw samples collected so far.
    pub fn samples_collected(&self) -> usize {
        self.samples.len()
    }

    /// Ends the run as failed (the port closed, the user cancelled). The board keeps the
    /// calibration it had; its raw stream is asked to stop.
    pub fn abort(&mut self, reason: impl Into<String>) {
        if !self.is_finished() {
            self.pending = None;
            self.fail(reason.into());
        }
    }

    /// Ends the run as failed with `reason`, asking the board to stop its raw stream if it
    /// was asked for it.
    fn fail(&mut self, reason: String) {
        self.stop_raw_stream();
        self.phase = Phase::Failed(reason);
    }

    /// Asks the board to stop its raw stream, if it was asked for it.
    fn stop_raw_stream(&mut self) {
        if self.raw_streaming {
            self.queue_untracked(Action::StopStreaming);
            self.raw_streaming = false;
        }
    }

    /// The frames to write now: the next command, or the last one again when its answer is
    /// late. Moves on to the fit when the motion's time is up.
    pub fn poll(&mut self, now_secs: f64) -> Vec<Vec<u8>> {
        if self.phase == Phase::Identify && self.pending.is_none() {
            self.send(GetInfo, Awaiting::Hello, now_secs);
        }
        if let Phase::Collecting { until_secs } = self.phase {
            // With the board's clock to go by, its samples end the motion; this is for a
            // board whose last samples never come.
            let grace = if self.motion_end_micros.is_some() {
                MOTION_END_GRACE_SECS
            } else {
                0.0
            };
            if now_secs >= until_secs + grace {
                self.finish_motion(now_secs);
            }
        }
        if let Some(p) = &mut self.pending
            && now_secs - p.sent_at_secs >= ANSWER_TIMEOUT_SECS
        {
            if p.sends >= MAX_SENDS {
                let what = p.name;
                self.pending = None;
                self.fail(format!(
                    "no answer to {what} after {MAX_SENDS} tries: is the board connected and powered?"
                ));
            } else {
                p.sends += 1;
                p.sent_at_secs = now_secs;
                self.outbox.push(p.frame.clone());
            }
        }
        std::mem::take(&mut self.outbox)
    }

    /// Takes one message from the board.
    pub fn on_message(&mut self, message: &Message, now_secs: f64) {
        if let (Phase::Collecting { .. }, Message::RawSample(s)) = (&self.phase, message) {
            let ended = self.motion_end_micros.is_some_and(|end| {
                // Board times wrap at 2³² µs: compared by their difference.
                (s.t_micros.wrapping_sub(end) as i32) >= 0
            });
            if ended {
                self.finish_motion(now_secs);
            } else {
                self.samples.push(*s);
            }
            return;
        }
        let acked_at_micros = match message {
            Message::Ack(a) => Some(a.t_micros),
            _ => None,
        };
        let Some(pending) = &mut self.pending else {
            return;
        };
        let what = pending.name;
        let Some(answer) = pending.awaiting.on_message(message) else {
            return;
        };
        self.pending = None;
        match answer {
            Ok(Answer::Hello(hello)) => self.on_hello(hello, now_secs),
            Ok(Answer::Before(cal)) => {
                self.before = Some(cal);
                self.phase = Phase::StartMotion;
                // The raw stream first, so that it runs when the motion starts: the person's
                // first still moment (the board held flat before it is turned) is recorded
                // whole, however long the motion's answer and a command after it would take
                // to go round. Asked for after the answer, it began that much into the
                // motion: on a loaded host the first pause came out too short to count and
                // the accelerometer had five still orientations of the six it needs.
                self.queue_untracked(Action::StartStreaming {
                    rate_hz: TUMBLE_RATE_HZ,
                    streams: Streams::RAW,
                });
                self.raw_streaming = true;
                let duration_ms = (self.motion_secs * 1000.0).round() as u16;
                self.send(
                    StartCalibrationMotion { duration_ms },
                    Awaiting::Motion,
                    now_secs,
                );
            }
            Ok(Answer::MotionStarted) => {
                // What streamed before the motion's answer is not of the motion.
                self.samples.clear();
                // The board started the motion when it answered; it lasts what was asked.
                let duration_micros = (self.motion_secs * 1e6).round() as u32;
                self.motion_end_micros = acked_at_micros.map(|t| t.wrapping_add(duration_micros));
                self.phase = Phase::Collecting {
                    until_secs: now_secs + self.motion_secs,
                };
            }
            Ok(Answer::Written) => {
                self.phase = Phase::Verifying;
                self.send(ReadCalibration, Awaiting::ReadBack, now_secs);
            }
            Ok(Answer::ReadBack(cal)) => self.verify(&cal),
            Err(ReplyError::Nacked(reason)) => {
                self.fail(format!(
                    "the board refused {what}: {reason}; its calibration is unchanged"
                ));
            }
            Err(e) => {
                self.fail(format!(
                    "{what}: {e}; run again (the board's calibration is unchanged)"
                ));
            }
        }
    }

    fn on_hello(&mut self, hello: Hello, now_secs: f64) {
        if hello.protocol_version < MIN_PROTOCOL_VERSION {
            self.fail(format!(
                "the board speaks protocol {} and cannot keep a calibration: flash firmware of protocol {MIN_PROTOCOL_VERSION} or later (see firmware/README.md)",
                hello.protocol_version
            ));
            return;
        }
        if !hello.sensors.contains(Sensors::MAG) || !hello.sensors.contains(Sensors::ACCEL) {
            self.fail(
                "the board's magnetometer or accelerometer did not answer at start-up: power-cycle it and check its hello (`ubk record` shows the sensors)".into(),
            );
            return;
        }
        self.hello = Some(hello);
        self.phase = Phase::ReadBefore;
        self.send(ReadCalibration, Awaiting::Before, now_secs);
    }

    /// Sends `request` with a new id and waits for its answer in `awaiting`.
    fn send<R: Request>(
        &mut self,
        request: R,
        awaiting: fn(Exchange<R>) -> Awaiting,
        now_secs: f64,
    ) {
        let id = self.ids.take();
        let frame = request_frame(id, request);
        self.outbox.push(frame.clone());
        self.pending = Some(Pending {
            awaiting: awaiting(Exchange::new(id)),
            name: action_name(&request.action()),
            frame,
            sent_at_secs: now_secs,
            sends: 1,
        });
    }

    /// A command whose answer nothing waits for (a lost one is harmless or resent by the
    /// next step).
    fn queue_untracked(&mut self, action: Action) {
        let id = self.ids.take();
        self.outbox.push(command_frame(id, action));
    }

    fn finish_motion(&mut self, now_secs: f64) {
        self.stop_raw_stream();
        let Some(hello) = self.hello else {
            self.fail("no hello from the board".into());
            return;
        };
        let fit = match fit_tumble(&self.samples, &hello.scales, f64::from(TUMBLE_RATE_HZ)) {
            Ok(fit) => fit,
            Err(e) => {
                self.fail(format!("{e}; the board's calibration is unchanged"));
                return;
            }
        };
        let before = self.before.unwrap_or(SensorCalibration::NONE);
        let zero = hello.scales.gyro_zero_counts;
        let f32s = |v: &nalgebra::Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32];
        let m = fit.mag.soft_iron;
        let values = CalibrationValues {
            // Without a quiet enough still moment the board keeps the zero rate it had.
            gyro_zero_counts: fit
                .gyro
                .map(|g| f32s(&g.zero_counts))
                .or(before.values(zero).gyro_zero_counts),
            accel: Some((f32s(&fit.accel.offset_counts), f32s(&fit.accel.scale))),
            mag: Some((
                f32s(&fit.mag.offset_counts),
                [0, 1, 2].map(|r| [0, 1, 2].map(|c| m[(r, c)] as f32)),
            )),
        };
        match SensorCalibration::from_values(&values, zero) {
            Ok(cal) => {
                self.fit = Some(fit);
                self.written = Some(cal);
                self.phase = Phase::Writing;
                self.send(WriteCalibration(cal), Awaiting::Write, now_secs);
            }
            Err(e) => {
                self.fail(format!(
                    "the fitted calibration cannot be stored ({e}): the sensors are far outside their specification; the board's calibration is unchanged"
                ));
            }
        }
    }

    fn verify(&mut self, read_back: &SensorCalibration) {
        let (Some(hello), Some(fit), Some(written)) = (self.hello, self.fit, self.written) else {
            self.fail("internal: verify without a write".into());
            return;
        };
        if *read_back != written {
            self.fail(
                "the calibration read back differs from the one written: the board's storage may be failing; run again".into(),
            );
            return;
        }
        self.phase = Phase::Done(Box::new(TumbleReport {
            hello,
            before: self.before.unwrap_or(SensorCalibration::NONE),
            fit,
            written,
            // The hello at the start tells whether this board has persistent storage.
            volatile: hello.sensors.contains(Sensors::CALIBRATION_VOLATILE),
        }));
    }
}

fn action_name(action: &Action) -> &'static str {
    match action {
        Action::GetInfo => "GetInfo",
        Action::ReadCalibration => "ReadCalibration",
        Action::WriteCalibration(_) => "WriteCalibration",
        Action::StartCalibrationMotion { .. } => "StartCalibrationMotion",
        _ => "a command",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_proto::{Ack, BoardId, Command, Decoder, FirmwareVersion, Nack, NackReason, Name};
    use ubk_proto::{RawScales, msg_type};

    /// The commands in `frames`.
    fn commands(frames: &[Vec<u8>]) -> Vec<Command> {
        let mut decoder = Decoder::new();
        let mut out = Vec::new();
        for frame in frames {
            let mut input = frame.as_slice();
            while let Some(result) = decoder.feed(&mut input) {
                if let Ok(Message::Command(c)) = result {
                    out.push(c);
                }
            }
        }
        out
    }

    fn hello() -> Hello {
        Hello {
            protocol_version: ubk_proto::PROTOCOL_VERSION,
            firmware: FirmwareVersion::default(),
            board_id: BoardId([1; 12]),
            sensors: Sensors::PRESENT,
            rate_hz: 0,
            max_rate_hz: 400,
            streams: Streams::EMPTY,
            scales: RawScales::default(),
            name: Name::default(),
        }
    }

    fn ack(command: &Command) -> Message {
        Message::Ack(Ack {
            command_id: command.id,
            command_type: command.action.msg_type(),
            t_micros: 0,
        })
    }

    fn gyro(zero: i16) -> SensorCalibration {
        SensorCalibration {
            parts: ubk_proto::CalibrationParts::GYRO,
            gyro_zero_q8: [zero; 3],
            ..SensorCalibration::NONE
        }
    }

    /// A run that got the board's hello and asked for its calibration; the read command.
    fn reading() -> (TumbleRun, Command) {
        let mut run = TumbleRun::new(20.0);
        let [get_info] = commands(&run.poll(0.0))[..] else {
            panic!("not one GetInfo");
        };
        assert_eq!(get_info.action, Action::GetInfo);
        // As the node sends them: the hello, then the ack.
        run.on_message(&Message::Hello(hello()), 0.1);
        assert_eq!(
            *run.phase(),
            Phase::Identify,
            "a hello alone is not GetInfo's answer"
        );
        run.on_message(&ack(&get_info), 0.1);
        assert_eq!(*run.phase(), Phase::ReadBefore);
        let [read] = commands(&run.poll(0.2))[..] else {
            panic!("not one ReadCalibration");
        };
        assert_eq!(read.action, Action::ReadCalibration);
        (run, read)
    }

    #[test]
    fn the_calibration_read_is_the_one_after_the_reads_ack() {
        let (mut run, read) = reading();
        // A Calibration that arrives before the read is acked answers an earlier command
        // (the recorder's read, a gyro bias): not the one the board applies now.
        run.on_message(&Message::Calibration(gyro(-5)), 0.3);
        assert_eq!(*run.phase(), Phase::ReadBefore);
        run.on_message(&ack(&read), 0.3);
        run.on_message(&Message::Calibration(gyro(300)), 0.3);
        assert_eq!(*run.phase(), Phase::StartMotion);
        assert_eq!(run.before, Some(gyro(300)));
        // The raw stream is asked for before the motion, so that it runs from the motion's
        // first moment (the board held still before it is turned).
        let [stream, motion] = commands(&run.poll(0.4))[..] else {
            panic!("not StartStreaming, then StartCalibrationMotion");
        };
        assert_eq!(
            stream.action,
            Action::StartStreaming {
                rate_hz: TUMBLE_RATE_HZ,
                streams: Streams::RAW
            }
        );
        assert_eq!(
            motion.action,
            Action::StartCalibrationMotion {
                duration_ms: 20_000
            }
        );
        // Refused: the run fails with the board's reason.
        run.on_message(
            &Message::Nack(Nack {
                command_id: motion.id,
                command_type: msg_type::START_CALIBRATION_MOTION,
                reason: NackReason::Busy,
            }),
            0.5,
        );
        assert_eq!(
            *run.phase(),
            Phase::Failed(
                "the board refused StartCalibrationMotion: busy with another command; its calibration is unchanged".into()
            )
        );
        // The stream asked for is stopped again.
        let stop: Vec<Action> = commands(&run.poll(0.6)).iter().map(|c| c.action).collect();
        assert_eq!(stop, vec![Action::StopStreaming]);
    }

    /// A raw sample at board time `t_micros`.
    fn raw(t_micros: u32) -> Message {
        Message::RawSample(RawSample {
            seq: 0,
            t_micros,
            accel: [0, 0, 256],
            gyro: [1500; 3],
            mag: [100; 3],
        })
    }

    #[test]
    fn the_motion_is_collected_until_the_board_says_it_ended() {
        let (mut run, read) = reading();
        run.on_message(&ack(&read), 0.3);
        run.on_message(&Message::Calibration(gyro(0)), 0.3);
        let [_, motion] = commands(&run.poll(0.4))[..] else {
            panic!("not StartStreaming, then StartCalibrationMotion");
        };
        // The board starts the 20 s motion at its time 5 s; the host hears of it at 0.5 s.
        let start = 5_000_000u32;
        run.on_message(
            &Message::Ack(Ack {
                command_id: motion.id,
                command_type: motion.action.msg_type(),
                t_micros: start,
            }),
            0.5,
        );
        for k in 0..3_900u32 {
            run.on_message(&raw(start + 5_000 * k), 0.5 + 0.005 * f64::from(k));
        }
        // 20 s after the answer by the host's clock, the motion's last 0.5 s (the board
        // held still in its last orientation) are still on their way: the run waits.
        run.poll(20.6);
        assert!(
            matches!(run.phase(), Phase::Collecting { .. }),
            "{:?}",
            run.phase()
        );
        for k in 3_900..4_000u32 {
            run.on_message(&raw(start + 5_000 * k), 20.7);
        }
        assert!(matches!(run.phase(), Phase::Collecting { .. }));
        // The first sample past the motion's end ends it, with all of the motion's samples.
        run.on_message(&raw(start + 20_000_000), 20.7);
        assert_eq!(run.samples_collected(), 4_000);
        assert!(!matches!(run.phase(), Phase::Collecting { .. }));
    }

    #[test]
    fn a_board_whose_last_samples_never_come_is_fitted_after_the_grace() {
        let (mut run, read) = reading();
        run.on_message(&ack(&read), 0.3);
        run.on_message(&Message::Calibration(gyro(0)), 0.3);
        let [_, motion] = commands(&run.poll(0.4))[..] else {
            panic!("not StartStreaming, then StartCalibrationMotion");
        };
        run.on_message(&ack(&motion), 0.5);
        run.on_message(&raw(10), 0.6);
        run.poll(20.5 + MOTION_END_GRACE_SECS - 0.01);
        assert!(matches!(run.phase(), Phase::Collecting { .. }));
        run.poll(20.5 + MOTION_END_GRACE_SECS);
        assert!(!matches!(run.phase(), Phase::Collecting { .. }));
    }

    #[test]
    fn the_samples_of_the_motion_are_those_after_its_answer() {
        let (mut run, read) = reading();
        run.on_message(&ack(&read), 0.3);
        run.on_message(&Message::Calibration(gyro(0)), 0.3);
        let [_, motion] = commands(&run.poll(0.4))[..] else {
            panic!("not StartStreaming, then StartCalibrationMotion");
        };
        // Streamed before the motion began: not part of it.
        run.on_message(&raw(1), 0.45);
        run.on_message(&ack(&motion), 0.5);
        run.on_message(&raw(2), 0.55);
        run.on_message(&raw(3), 0.56);
        assert!(matches!(run.phase(), Phase::Collecting { .. }));
        assert_eq!(run.samples_collected(), 2);
        assert_eq!(run.samples[0].t_micros, 2);
    }

    #[test]
    fn an_answer_with_the_reads_id_to_another_command_fails_the_run() {
        let (mut run, read) = reading();
        run.on_message(
            &Message::Ack(Ack {
                command_id: read.id,
                command_type: msg_type::SET_TIME,
                t_micros: 0,
            }),
            0.3,
        );
        let Phase::Failed(reason) = run.phase() else {
            panic!("not failed: {:?}", run.phase());
        };
        assert!(
            reason.starts_with(
                "ReadCalibration: the answer with this command's id is for command type 0x86"
            ),
            "{reason}"
        );
    }
}
