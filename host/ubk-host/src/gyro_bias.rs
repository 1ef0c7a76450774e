//! The boards' own gyro-bias capture, run alongside a live static-pose calibration.
//!
//! While the subject holds the calibration pose the boards are at rest, which is exactly what
//! the protocol's `CalibrateGyroBias` needs (`PROTOCOL.md` §3, type 0x85): each board averages
//! its gyro over the hold and subtracts the mean from then on, or refuses with
//! [`NackReason::NotAtRest`] if it saw motion. A [`GyroBiasRound`] tracks one such request to
//! every connected board: each port's typed [`Exchange`] (which matches the answer by id and
//! type and yields the board's new calibration, sent after the ack), and the deadline after
//! which a silent board counts as [`GyroBiasOutcome::NoAnswer`].
//!
//! The round is synchronous and never looks at a clock (the caller passes `now_secs`); the
//! live session sends its commands through the serial threads and feeds the answers back.
//! A refusal or a silence never fails the pose calibration: the board's fusion keeps its own
//! running bias estimate, and the outcome is only reported.

use std::fmt;
use ubk_proto::request::{CalibrateGyroBias, Exchange, ReplyError};
use ubk_proto::{Message, NackReason, SensorCalibration};

/// Extra time after the capture's duration for the answer to arrive before the board counts
/// as silent, seconds (a Bluetooth link's latency and the serial threads' polling, with a
/// wide margin).
pub const ANSWER_MARGIN_SECS: f64 = 1.5;

/// Shortest and longest capture asked for, ms (the firmware refuses more than a minute,
/// its `MAX_COMMAND_DURATION_MS`).
const DURATION_MS_RANGE: (u16, u16) = (100, 60_000);

/// What became of one board's gyro-bias request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GyroBiasOutcome {
    /// Sent; the board is measuring (no answer yet, deadline not passed).
    Measuring,
    /// The board acked and sent its calibration: it measured its gyro offset at rest and
    /// applies it from now on ([`GyroBiasRound::calibration`]).
    Acked,
    /// The board refused ([`NackReason::NotAtRest`]: it moved during the hold; or busy, or
    /// any other reason it gave). Its previous offset stays in use. An answer with the
    /// request's id to another command type is reported as [`NackReason::Other`]`(0)`:
    /// nothing says what the board did.
    Refused(NackReason),
    /// No answer before the deadline (link lost, old firmware…).
    NoAnswer,
    /// The board's port was not open when the calibration started: nothing was sent.
    NotConnected,
}

impl GyroBiasOutcome {
    /// True once the outcome cannot change any more.
    pub fn is_final(self) -> bool {
        !matches!(self, Self::Measuring)
    }
}

impl fmt::Display for GyroBiasOutcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Measuring => f.write_str("measuring"),
            Self::Acked => f.write_str("acked"),
            Self::Refused(NackReason::NotAtRest) => f.write_str("refused (board moved)"),
            Self::Refused(reason) => write!(f, "refused ({reason})"),
            Self::NoAnswer => f.write_str("no answer"),
            Self::NotConnected => f.write_str("not connected"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct PortRequest {
    /// The answer being collected (`None` when nothing was sent).
    exchange: Option<Exchange<CalibrateGyroBias>>,
    outcome: GyroBiasOutcome,
    /// The board's calibration with the new zero rate, once acked.
    calibration: Option<SensorCalibration>,
}

/// One request of `CalibrateGyroBias` to every board. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct GyroBiasRound {
    duration_ms: u16,
    deadline_secs: f64,
    ports: Vec<Option<PortRequest>>,
}

impl GyroBiasRound {
    /// A round over `port_count` ports started at `now_secs`, capturing for about
    /// `hold_secs` (clamped to what a board accepts, 0.1–60 s). Nothing is requested
    /// yet: call [`GyroBiasRound::requested`] or [`GyroBiasRound::not_connected`] per port.
    pub fn new(port_count: usize, hold_secs: f64, now_secs: f64) -> Self {
        let duration_ms = if hold_secs.is_finite() {
            (hold_secs * 1000.0).round().clamp(
                f64::from(DURATION_MS_RANGE.0),
                f64::from(DURATION_MS_RANGE.1),
            ) as u16
        } else {
            DURATION_MS_RANGE.0
        };
        Self {
            duration_ms,
            deadline_secs: now_secs + f64::from(duration_ms) * 1e-3 + ANSWER_MARGIN_SECS,
            ports: vec![None; port_count],
        }
    }

    /// The request to send to every board.
    pub fn request(&self) -> CalibrateGyroBias {
        CalibrateGyroBias {
            duration_ms: self.duration_ms,
        }
    }

    /// The request went to `port`; its answer is collected by `exchange`.
    pub fn requested(&mut self, port: usize, exchange: Exchange<CalibrateGyroBias>) {
        if let Some(slot) = self.ports.get_mut(port) {
            *slot = Some(PortRequest {
                exchange: Some(exchange),
                outcome: GyroBiasOutcome::Measuring,
                calibration: None,
            });
        }
    }

    /// `port` was not open, or its command could not be queued: nothing will answer.
    pub fn not_connected(&mut self, port: usize) {
        if let Some(slot) = self.ports.get_mut(port) {
            *slot = Some(PortRequest {
                exchange: None,
                outcome: GyroBiasOutcome::NotConnected,
                calibration: None,
            });
        }
    }

    /// A message from `port`'s board (an ack, a nack, a calibration). What is not the
    /// answer to this round's request (or comes after the deadline) is ignored.
    pub fn on_message(&mut self, port: usize, message: &Message) {
        let Some(Some(request)) = self.ports.get_mut(port) else {
            return;
        };
        if request.outcome != GyroBiasOutcome::Measuring {
            return;
        }
        let Some(answer) = request
            .exchange
            .as_mut()
            .and_then(|x| x.on_message(message))
        else {
            return;
        };
        request.outcome = match answer {
            Ok(calibration) => {
                request.calibration = Some(calibration);
                GyroBiasOutcome::Acked
            }
            Err(ReplyError::Nacked(reason)) => GyroBiasOutcome::Refused(reason),
            Err(_) => GyroBiasOutcome::Refused(NackReason::Other(0)),
        };
    }

    /// The calibration `port`'s board applies after it acked, with the measured zero rate
    /// (its `gyro_zero_q8`).
    pub fn calibration(&self, port: usize) -> Option<SensorCalibration> {
        self.ports.get(port).copied().flatten()?.calibration
    }

    /// Marks the boards still measuring after the deadline as silent.
    pub fn poll(&mut self, now_secs: f64) {
        if now_secs < self.deadline_secs {
            return;
        }
        for request in self.ports.iter_mut().flatten() {
            if request.outcome == GyroBiasOutcome::Measuring {
                request.outcome = GyroBiasOutcome::NoAnswer;
            }
        }
    }

    /// The outcome for `port` (`None` if the port is not part of the round).
    pub fn outcome(&self, port: usize) -> Option<GyroBiasOutcome> {
        self.ports.get(port).copied().flatten().map(|r| r.outcome)
    }

    /// Every port has a final outcome.
    pub fn is_finished(&self) -> bool {
        self.ports.iter().flatten().all(|r| r.outcome.is_final())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ubk_proto::request::Request;
    use ubk_proto::{Ack, CalibrationParts, Nack};

    const TYPE: u8 = CalibrateGyroBias::MSG_TYPE;

    fn ack(id: u8, command_type: u8) -> Message {
        Message::Ack(Ack {
            command_id: id,
            command_type,
            t_micros: 0,
        })
    }

    fn bias(zero: i16) -> SensorCalibration {
        SensorCalibration {
            parts: CalibrationParts::GYRO,
            gyro_zero_q8: [zero; 3],
            ..SensorCalibration::NONE
        }
    }

    #[test]
    fn acks_nacks_and_silence_are_told_apart() {
        let mut round = GyroBiasRound::new(4, 2.0, 10.0);
        assert_eq!(round.request(), CalibrateGyroBias { duration_ms: 2000 });
        for (port, id) in [(0, 5), (1, 6), (2, 7)] {
            round.requested(port, Exchange::new(id));
        }
        round.not_connected(3);
        assert!(!round.is_finished());
        round.on_message(0, &ack(5, TYPE));
        // Acked only with its calibration, which follows the ack.
        assert_eq!(round.outcome(0), Some(GyroBiasOutcome::Measuring));
        round.on_message(0, &Message::Calibration(bias(300)));
        round.on_message(
            1,
            &Message::Nack(Nack {
                command_id: 6,
                command_type: TYPE,
                reason: NackReason::NotAtRest,
            }),
        );
        // An answer with another id, a calibration without its ack: nothing changes.
        round.on_message(2, &ack(99, TYPE));
        round.on_message(2, &Message::Calibration(bias(1)));
        round.poll(13.0);
        assert_eq!(round.outcome(2), Some(GyroBiasOutcome::Measuring));
        round.poll(13.5);
        assert_eq!(round.outcome(0), Some(GyroBiasOutcome::Acked));
        assert_eq!(round.calibration(0), Some(bias(300)));
        assert_eq!(
            round.outcome(1),
            Some(GyroBiasOutcome::Refused(NackReason::NotAtRest))
        );
        assert_eq!(round.calibration(1), None);
        assert_eq!(round.outcome(2), Some(GyroBiasOutcome::NoAnswer));
        assert_eq!(round.outcome(3), Some(GyroBiasOutcome::NotConnected));
        assert_eq!(round.outcome(4), None);
        assert!(round.is_finished());
        // A late answer does not overturn the timeout.
        round.on_message(2, &ack(7, TYPE));
        round.on_message(2, &Message::Calibration(bias(1)));
        assert_eq!(round.outcome(2), Some(GyroBiasOutcome::NoAnswer));
    }

    #[test]
    fn an_answer_with_the_id_to_another_command_is_not_an_ack() {
        let mut round = GyroBiasRound::new(1, 2.0, 0.0);
        round.requested(0, Exchange::new(5));
        round.on_message(0, &ack(5, 0x86));
        round.on_message(0, &Message::Calibration(bias(300)));
        assert_eq!(
            round.outcome(0),
            Some(GyroBiasOutcome::Refused(NackReason::Other(0)))
        );
        assert_eq!(round.calibration(0), None);
    }

    #[test]
    fn the_duration_is_one_a_board_accepts() {
        let long = GyroBiasRound::new(1, 1e9, 0.0);
        assert_eq!(
            long.request(),
            CalibrateGyroBias {
                duration_ms: 60_000
            }
        );
        let nan = GyroBiasRound::new(1, f64::NAN, 0.0);
        assert_eq!(nan.request(), CalibrateGyroBias { duration_ms: 100 });
        let short = GyroBiasRound::new(1, 0.0, 0.0);
        assert_eq!(short.request(), CalibrateGyroBias { duration_ms: 100 });
    }

    #[test]
    fn outcomes_read_plainly() {
        assert_eq!(
            GyroBiasOutcome::Refused(NackReason::NotAtRest).to_string(),
            "refused (board moved)"
        );
        assert_eq!(GyroBiasOutcome::Acked.to_string(), "acked");
    }
}
