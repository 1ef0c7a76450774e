//! The boards' own gyro-bias capture, run alongside a live static-pose calibration.
//!
//! While the subject holds the calibration pose the boards are at rest, which is exactly what
//! the protocol's `CalibrateGyroBias` needs (`PROTOCOL.md` §3, type 0x85): each board averages
//! its gyro over the hold and subtracts the mean from then on, or refuses with
//! [`NackReason::NotAtRest`] if it saw motion. A [`GyroBiasRound`] tracks one such request to
//! every connected board: which command id went to which port, the answers, and the deadline
//! after which a silent board counts as [`GyroBiasOutcome::NoAnswer`].
//!
//! The round is synchronous and never looks at a clock (the caller passes `now_secs`); the
//! live session sends its commands through the serial threads and feeds the answers back.
//! A refusal or a silence never fails the pose calibration: the board's fusion keeps its own
//! running bias estimate, and the outcome is only reported.

use std::fmt;
use ubk_proto::{Action, NackReason};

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
    /// The board acked: it measured its gyro offset at rest and applies it from now on.
    Acked,
    /// The board refused ([`NackReason::NotAtRest`]: it moved during the hold; or busy, or
    /// any other reason it gave). Its previous offset stays in use.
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
    command_id: u8,
    outcome: GyroBiasOutcome,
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

    /// The action to send to every board.
    pub fn action(&self) -> Action {
        Action::CalibrateGyroBias {
            duration_ms: self.duration_ms,
        }
    }

    /// The command with id `command_id` was sent to `port`.
    pub fn requested(&mut self, port: usize, command_id: u8) {
        if let Some(slot) = self.ports.get_mut(port) {
            *slot = Some(PortRequest {
                command_id,
                outcome: GyroBiasOutcome::Measuring,
            });
        }
    }

    /// `port` was not open, or its command could not be queued: nothing will answer.
    pub fn not_connected(&mut self, port: usize) {
        if let Some(slot) = self.ports.get_mut(port) {
            *slot = Some(PortRequest {
                command_id: 0,
                outcome: GyroBiasOutcome::NotConnected,
            });
        }
    }

    /// An answer from `port` to command `command_id` of type `command_type`: `Ok(())` for
    /// an ack, `Err(reason)` for a nack. Answers to other commands (or late ones, after
    /// the deadline) are ignored.
    pub fn on_answer(
        &mut self,
        port: usize,
        command_id: u8,
        command_type: u8,
        answer: Result<(), NackReason>,
    ) {
        if command_type != self.action().msg_type() {
            return;
        }
        let Some(Some(request)) = self.ports.get_mut(port) else {
            return;
        };
        if request.command_id != command_id || request.outcome != GyroBiasOutcome::Measuring {
            return;
        }
        request.outcome = match answer {
            Ok(()) => GyroBiasOutcome::Acked,
            Err(reason) => GyroBiasOutcome::Refused(reason),
        };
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

    const TYPE: u8 = 0x85;

    #[test]
    fn acks_nacks_and_silence_are_told_apart() {
        let mut round = GyroBiasRound::new(4, 2.0, 10.0);
        assert_eq!(
            round.action(),
            Action::CalibrateGyroBias { duration_ms: 2000 }
        );
        round.requested(0, 5);
        round.requested(1, 6);
        round.requested(2, 7);
        round.not_connected(3);
        assert!(!round.is_finished());
        round.on_answer(0, 5, TYPE, Ok(()));
        round.on_answer(1, 6, TYPE, Err(NackReason::NotAtRest));
        // An answer to another command, or with another id, changes nothing.
        round.on_answer(2, 7, 0x86, Ok(()));
        round.on_answer(2, 99, TYPE, Ok(()));
        round.poll(13.0);
        assert_eq!(round.outcome(2), Some(GyroBiasOutcome::Measuring));
        round.poll(13.5);
        assert_eq!(round.outcome(0), Some(GyroBiasOutcome::Acked));
        assert_eq!(
            round.outcome(1),
            Some(GyroBiasOutcome::Refused(NackReason::NotAtRest))
        );
        assert_eq!(round.outcome(2), Some(GyroBiasOutcome::NoAnswer));
        assert_eq!(round.outcome(3), Some(GyroBiasOutcome::NotConnected));
        assert_eq!(round.outcome(4), None);
        assert!(round.is_finished());
        // A late answer does not overturn the timeout.
        round.on_answer(2, 7, TYPE, Ok(()));
        assert_eq!(round.outcome(2), Some(GyroBiasOutcome::NoAnswer));
    }

    #[test]
    fn the_duration_is_one_a_board_accepts() {
        let long = GyroBiasRound::new(1, 1e9, 0.0);
        assert_eq!(
            long.action(),
            Action::CalibrateGyroBias {
                duration_ms: 60_000
            }
        );
        let nan = GyroBiasRound::new(1, f64::NAN, 0.0);
        assert_eq!(nan.action(), Action::CalibrateGyroBias { duration_ms: 100 });
        let short = GyroBiasRound::new(1, 0.0, 0.0);
        assert_eq!(
            short.action(),
            Action::CalibrateGyroBias { duration_ms: 100 }
        );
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
