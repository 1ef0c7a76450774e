//! Talking to the boards: every command the session sends goes through here, with ids from
//! one allocator ([`crate::command_id`]), and what may have been lost on the way is asked
//! again — who an unidentified board is (its hello decides its segment), and to stream, of a
//! board that sends nothing. The calibration's gyro-bias round is followed here too.

use crate::command_id::CommandIds;
use crate::gyro_bias::{GyroBiasOutcome, GyroBiasRound};
use crate::ingest::{CommandAnswer, Ingest};
use crate::serial::{STREAM_RATE_HZ, request_frame};
use std::sync::mpsc::SyncSender;
use std::time::{Duration, Instant};
use ubk_proto::Streams;
use ubk_proto::request::{
    Exchange, GetInfo, ReadCalibration, Request, StartStreaming, StopStreaming,
};

/// An open port whose board has not said who it is is asked again this often.
const HELLO_RETRY: Duration = Duration::from_millis(500);
/// An open port that has streamed nothing for this long is asked to stream again (the
/// first `StartStreaming` may have been lost on the way).
const STREAM_RETRY: Duration = Duration::from_secs(1);

/// The command side of every board of a session.
pub(super) struct BoardCommands {
    /// Each port's command queue to its serial thread (empty for a replay).
    queues: Vec<SyncSender<Vec<u8>>>,
    ids: CommandIds,
    /// The streams asked of every board.
    streams: Streams,
    /// Per port, when it last opened.
    opened_at: Vec<Option<Instant>>,
    /// Per port, when it was last asked to stream again.
    last_stream_ask: Vec<Option<Instant>>,
    last_retry: Instant,
    /// The boards' gyro-bias capture of the last calibration.
    gyro_bias: Option<GyroBiasRound>,
    /// Per port, a sensor-calibration run owns the board: nothing else is asked of it (its
    /// answers would be taken for the run's, and a stream request would end its raw
    /// stream).
    busy: Vec<bool>,
}

impl BoardCommands {
    pub(super) fn new(queues: Vec<SyncSender<Vec<u8>>>, streams: Streams) -> Self {
        let n = queues.len();
        Self {
            queues,
            ids: CommandIds::default(),
            streams,
            opened_at: vec![None; n],
            last_stream_ask: vec![None; n],
            last_retry: Instant::now(),
            gyro_bias: None,
            busy: vec![false; n],
        }
    }

    /// Marks `port`'s board as owned by a sensor-calibration run (or free again).
    pub(super) fn set_busy(&mut self, port: usize, busy: bool) {
        if let Some(b) = self.busy.get_mut(port) {
            *b = busy;
        }
    }

    fn is_busy(&self, port: usize) -> bool {
        self.busy.get(port).copied().unwrap_or(false)
    }

    /// Queues a ready frame for `port` (a sensor-calibration run's command); never blocks.
    /// Returns false if the queue was full (the run sends it again when its answer is late).
    pub(super) fn send_frame(&mut self, port: usize, frame: Vec<u8>) -> bool {
        self.queues
            .get(port)
            .is_some_and(|q| q.try_send(frame).is_ok())
    }

    /// The port opened (its serial thread sent the opening commands itself).
    pub(super) fn port_opened(&mut self, port: usize) {
        if let Some(o) = self.opened_at.get_mut(port) {
            *o = Some(Instant::now());
        }
    }

    /// Queues `request` for `port`'s board (never blocks: a full queue drops it, and what
    /// is asked again is asked again later). Returns the exchange that collects its typed
    /// reply from the port's [`CommandAnswer`]s, if queued; a caller that waits for no
    /// answer drops it.
    pub(super) fn send<R: Request>(&mut self, port: usize, request: R) -> Option<Exchange<R>> {
        if self.is_busy(port) {
            return None;
        }
        let queue = self.queues.get(port)?;
        let id = self.ids.take();
        queue
            .try_send(request_frame(id, request))
            .ok()
            .map(|()| Exchange::new(id))
    }

    /// Asks every board to stop streaming (the session ends).
    pub(super) fn stop_streaming(&mut self) {
        for port in 0..self.queues.len() {
            self.send(port, StopStreaming);
        }
    }

    /// Asks every connected board for its hello and its sensor calibration, so that a
    /// recording that starts now holds both per board: the raw stream's scales and the
    /// calibration the board applies to it (offline re-fusion reads them).
    pub(super) fn ask_for_hellos(&mut self, ingest: &Ingest) {
        for port in 0..self.queues.len() {
            if ingest.ports().get(port).is_some_and(|p| p.open) {
                // A full queue only costs this hello or calibration: re-fusion then assumes
                // the default scales, or says that the calibration is missing.
                self.send(port, GetInfo);
                self.send(port, ReadCalibration);
            }
        }
    }

    /// Asks again what may have been lost (see the module docs); at most every
    /// [`HELLO_RETRY`].
    pub(super) fn ask_again(&mut self, ingest: &Ingest, now_secs: f64) {
        if self.queues.is_empty() || self.last_retry.elapsed() < HELLO_RETRY {
            return;
        }
        self.last_retry = Instant::now();
        for port in ingest.unidentified_ports() {
            self.send(port, GetInfo);
        }
        let calibrating = self.gyro_bias.as_ref().is_some_and(|r| !r.is_finished());
        for port in 0..self.queues.len() {
            let Some(state) = ingest.ports().get(port) else {
                continue;
            };
            let quiet = state
                .last_sample_secs
                .is_none_or(|t| now_secs - t > STREAM_RETRY.as_secs_f64());
            let elapsed = |slot: &[Option<Instant>]| slot.get(port).copied().flatten();
            let settled = elapsed(&self.opened_at).is_some_and(|t| t.elapsed() > STREAM_RETRY);
            let asked_lately =
                elapsed(&self.last_stream_ask).is_some_and(|t| t.elapsed() < STREAM_RETRY);
            if state.open && quiet && settled && !asked_lately && !calibrating {
                let streams = self.streams;
                self.send(
                    port,
                    StartStreaming {
                        rate_hz: STREAM_RATE_HZ,
                        streams,
                    },
                );
                if let Some(t) = self.last_stream_ask.get_mut(port) {
                    *t = Some(Instant::now());
                }
            }
        }
    }

    /// Asks every connected board to measure its gyro bias over the calibration's hold. The
    /// frames go to the serial threads' queues (never blocking); the answers are followed in
    /// [`BoardCommands::follow_gyro_bias`]. A replay has no board to ask.
    pub(super) fn start_gyro_bias(&mut self, ingest: &Ingest, hold_secs: f64, now_secs: f64) {
        if self.queues.is_empty() {
            return;
        }
        let mut round = GyroBiasRound::new(self.queues.len(), hold_secs, now_secs);
        let request = round.request();
        for port in 0..self.queues.len() {
            let open = ingest.ports().get(port).is_some_and(|p| p.open);
            match open.then(|| self.send(port, request)).flatten() {
                Some(exchange) => round.requested(port, exchange),
                None => round.not_connected(port),
            }
        }
        self.gyro_bias = Some(round);
    }

    /// Feeds the boards' answers to the gyro-bias round (its typed exchanges) and times out
    /// the silent ones; returns the boards whose answer became final now.
    pub(super) fn follow_gyro_bias(
        &mut self,
        answers: Vec<CommandAnswer>,
        now_secs: f64,
    ) -> Vec<(usize, GyroBiasOutcome)> {
        let ports = self.queues.len();
        let Some(round) = &mut self.gyro_bias else {
            return Vec::new();
        };
        if round.is_finished() {
            return Vec::new();
        }
        let before: Vec<_> = (0..ports).map(|i| round.outcome(i)).collect();
        for a in answers {
            round.on_message(a.port, &a.message);
        }
        round.poll(now_secs);
        before
            .into_iter()
            .enumerate()
            .filter_map(|(port, old)| {
                let new = round.outcome(port)?;
                (Some(new) != old && new.is_final()).then_some((port, new))
            })
            .collect()
    }

    /// A board's answer in the last gyro-bias round.
    pub(super) fn gyro_bias_outcome(&self, port: usize) -> Option<GyroBiasOutcome> {
        self.gyro_bias.as_ref().and_then(|r| r.outcome(port))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ingest::IngestConfig;
    use std::sync::mpsc::sync_channel;
    use ubk_core::model::BodyModel;
    use ubk_proto::{
        Ack, Action, CalibrationParts, Decoder, MAX_FRAME_LEN, Message, SensorCalibration,
        encode_frame,
    };

    fn frame(message: &Message) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(message, &mut buf).unwrap_or(0);
        buf[..n].to_vec()
    }

    #[test]
    fn a_gyro_bias_is_acked_with_the_calibration_that_follows_its_ack() {
        let model = BodyModel::from_height(1.75).unwrap();
        let mut ingest = Ingest::new(vec![("a".into(), None)], model, IngestConfig::default());
        ingest.port_opened(0);
        let (tx, rx) = sync_channel(8);
        let mut commands = BoardCommands::new(vec![tx], Streams::ORIENTATION);
        commands.start_gyro_bias(&ingest, 2.0, 0.0);
        let sent = rx.try_recv().unwrap();
        let mut input = sent.as_slice();
        let Some(Ok(Message::Command(command))) = Decoder::new().feed(&mut input) else {
            panic!("no command");
        };
        assert_eq!(
            command.action,
            Action::CalibrateGyroBias { duration_ms: 2000 }
        );
        // The board's answer as ubk-node sends it: the ack, then its new calibration.
        let calibration = SensorCalibration {
            parts: CalibrationParts::GYRO,
            gyro_zero_q8: [300, -20, 7],
            ..SensorCalibration::NONE
        };
        let ack = Message::Ack(Ack {
            command_id: command.id,
            command_type: command.action.msg_type(),
            t_micros: 0,
        });
        ingest.push_bytes(0, 1.0, &frame(&ack));
        let acked = commands.follow_gyro_bias(ingest.take_answers(), 1.0);
        assert!(acked.is_empty(), "acked before its calibration: {acked:?}");
        ingest.push_bytes(0, 1.0, &frame(&Message::Calibration(calibration)));
        let acked = commands.follow_gyro_bias(ingest.take_answers(), 1.0);
        assert_eq!(acked, [(0, GyroBiasOutcome::Acked)]);
        assert_eq!(
            commands.gyro_bias.as_ref().and_then(|r| r.calibration(0)),
            Some(calibration)
        );
    }
}
