//! Typed commands: each command declares the reply it gets, and an [`Exchange`] turns what
//! the board sends back into that reply.
//!
//! On the wire every command is answered by one [`Ack`] or [`Nack`](crate::Nack) echoing its id
//! (`PROTOCOL.md` §3.6); three commands' answers carry more in a message that goes with the
//! ack: GetInfo a [`Hello`], ReadCalibration and CalibrateGyroBias a
//! [`Message::Calibration`]. This module changes nothing on the wire. It gives each command
//! a type ([`StartStreaming`], [`ReadCalibration`], …) implementing [`Request`], whose
//! [`Request::Reply`] is what the caller wants from the answer — `()` for a plain action,
//! [`BoardTime`] for SetTime, the [`Hello`] for GetInfo, the [`SensorCalibration`] for the
//! calibration reads and the gyro-bias capture — and an [`Exchange`] that matches the ack
//! by id and type, combines it with its data message, and gives a Nack as a
//! [`ReplyError`].
//!
//! ```
//! use ubk_proto::request::{Exchange, ReadCalibration, Request};
//! use ubk_proto::{Ack, Message, SensorCalibration};
//! let command = ReadCalibration.command(7); // what goes on the wire: a `Command`
//! let mut exchange = Exchange::<ReadCalibration>::new(command.id);
//! let ack = Ack { command_id: 7, command_type: ReadCalibration::MSG_TYPE, t_micros: 0 };
//! assert_eq!(exchange.on_message(&Message::Ack(ack)), None); // the data is still to come
//! let reply = exchange.on_message(&Message::Calibration(SensorCalibration::NONE));
//! assert_eq!(reply, Some(Ok(SensorCalibration::NONE)));
//! ```

use core::fmt;
use core::marker::PhantomData;

use crate::calibration::{SENSOR_CALIBRATION_LEN, SensorCalibration};
use crate::message::{
    Ack, Action, COMMAND_ID_LEN, Command, Hello, Message, NackReason, Name, Streams, msg_type,
};

/// A command type: its wire type code, its body length, and the reply it gets.
pub trait Request: Copy {
    /// What a successful answer yields.
    type Reply: Reply;
    /// The command's type byte.
    const MSG_TYPE: u8;
    /// The command's body length on the wire, command id included, summed from its fields.
    const BODY_LEN: usize;

    /// The command as the generic [`Action`] that the encoder writes.
    fn action(self) -> Action;

    /// The command with id `id`, ready to encode.
    fn command(self, id: u8) -> Command {
        Command {
            id,
            action: self.action(),
        }
    }
}

/// Which message completes a reply after its [`Ack`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Follow {
    /// The ack alone.
    Nothing,
    /// A [`Hello`]. The board sends it just before the ack (`PROTOCOL.md` §3.6); a Hello
    /// from either side of the ack counts (one arriving after the command went out
    /// describes the board as it is now), so a board that sends them the other way round
    /// is understood too.
    Hello,
    /// A [`Message::Calibration`], the first after the ack (the board sends the two
    /// together; one before the ack answers an earlier command).
    Calibration,
}

/// A typed reply, built from the ack and the message that [`Reply::FOLLOW`] names.
pub trait Reply: Sized {
    /// The message that completes the reply after its ack.
    const FOLLOW: Follow;

    /// The reply from the `ack` and the `data` message (`None` when [`Reply::FOLLOW`] is
    /// [`Follow::Nothing`]). `None` if `data` is not the message [`Reply::FOLLOW`] names.
    fn assemble(ack: &Ack, data: Option<&Message>) -> Option<Self>;
}

impl Reply for () {
    const FOLLOW: Follow = Follow::Nothing;

    fn assemble(_: &Ack, _: Option<&Message>) -> Option<Self> {
        Some(())
    }
}

/// The board's clock after a [`SetTime`]: the ack's time (`PROTOCOL.md` §4, clock sync).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct BoardTime {
    /// Board time when the command was handled, µs (the new clock).
    pub t_micros: u32,
}

impl Reply for BoardTime {
    const FOLLOW: Follow = Follow::Nothing;

    fn assemble(ack: &Ack, _: Option<&Message>) -> Option<Self> {
        Some(Self {
            t_micros: ack.t_micros,
        })
    }
}

impl Reply for Hello {
    const FOLLOW: Follow = Follow::Hello;

    fn assemble(_: &Ack, data: Option<&Message>) -> Option<Self> {
        match data {
            Some(Message::Hello(hello)) => Some(*hello),
            _ => None,
        }
    }
}

impl Reply for SensorCalibration {
    const FOLLOW: Follow = Follow::Calibration;

    fn assemble(_: &Ack, data: Option<&Message>) -> Option<Self> {
        match data {
            Some(Message::Calibration(calibration)) => Some(*calibration),
            _ => None,
        }
    }
}

/// Why a command did not get its reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum ReplyError {
    /// The board refused the command.
    Nacked(NackReason),
    /// An ack or nack with this command's id answered another command type: two commands
    /// in flight share an id, and this answer says nothing about this one.
    WrongCommand {
        /// This command's type byte.
        expected: u8,
        /// The type byte the answer echoes.
        answered: u8,
    },
}

impl fmt::Display for ReplyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Nacked(reason) => write!(f, "the board refused: {reason}"),
            Self::WrongCommand { expected, answered } => write!(
                f,
                "the answer with this command's id is for command type 0x{answered:02x}, not 0x{expected:02x} (two commands share an id)"
            ),
        }
    }
}

impl core::error::Error for ReplyError {}

/// One command's answer being collected: feed it every message from the board after the
/// command went out; it yields the typed reply once, or the error.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exchange<R: Request> {
    id: u8,
    ack: Option<Ack>,
    /// The data message that completes the reply ([`Reply::FOLLOW`]).
    data: Option<Message>,
    settled: bool,
    request: PhantomData<R>,
}

impl<R: Request> Exchange<R> {
    /// Waits for the answer to the command of type `R` sent with id `id`.
    pub const fn new(id: u8) -> Self {
        Self {
            id,
            ack: None,
            data: None,
            settled: false,
            request: PhantomData,
        }
    }

    /// The command id answers must carry.
    pub const fn id(&self) -> u8 {
        self.id
    }

    /// The reply or the error has been returned: the exchange ignores further messages.
    pub const fn is_settled(&self) -> bool {
        self.settled
    }

    /// Takes one message from the board; returns the reply (or the error) when this message
    /// completes it, `None` while it is incomplete, for messages that are not part of it
    /// and after it settled.
    pub fn on_message(&mut self, message: &Message) -> Option<Result<R::Reply, ReplyError>> {
        if self.settled {
            return None;
        }
        match message {
            Message::Ack(ack) if ack.command_id == self.id => {
                if ack.command_type != R::MSG_TYPE {
                    return self.settle(Err(self.wrong(ack.command_type)));
                }
                self.ack = Some(*ack);
            }
            Message::Nack(nack) if nack.command_id == self.id => {
                let error = if nack.command_type == R::MSG_TYPE {
                    ReplyError::Nacked(nack.reason)
                } else {
                    self.wrong(nack.command_type)
                };
                return self.settle(Err(error));
            }
            Message::Hello(_) if R::Reply::FOLLOW == Follow::Hello => {
                self.data = Some(*message);
            }
            Message::Calibration(_)
                if R::Reply::FOLLOW == Follow::Calibration
                    && self.ack.is_some()
                    && self.data.is_none() =>
            {
                self.data = Some(*message);
            }
            _ => return None,
        }
        let ack = self.ack?;
        let data = match R::Reply::FOLLOW {
            Follow::Nothing => None,
            Follow::Hello | Follow::Calibration => Some(self.data?),
        };
        let reply = R::Reply::assemble(&ack, data.as_ref())?;
        self.settle(Ok(reply))
    }

    fn wrong(&self, answered: u8) -> ReplyError {
        ReplyError::WrongCommand {
            expected: R::MSG_TYPE,
            answered,
        }
    }

    fn settle(
        &mut self,
        result: Result<R::Reply, ReplyError>,
    ) -> Option<Result<R::Reply, ReplyError>> {
        self.settled = true;
        Some(result)
    }
}

/// Implements [`Request`] for a command type: its code, reply, argument bytes and action.
macro_rules! request {
    ($name:ident, $code:expr, $reply:ty, $args_len:expr, |$this:ident| $action:expr) => {
        impl Request for $name {
            type Reply = $reply;
            const MSG_TYPE: u8 = $code;
            const BODY_LEN: usize = COMMAND_ID_LEN + $args_len;

            fn action(self) -> Action {
                let $this = self;
                $action
            }
        }
    };
}

/// 0x81 ([`Action::StartStreaming`]): stream `streams` at `rate_hz`. Reply: `()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StartStreaming {
    /// Sample rate in Hz (1..=max_rate_hz).
    pub rate_hz: u16,
    /// Streams to send.
    pub streams: Streams,
}
request!(
    StartStreaming,
    msg_type::START_STREAMING,
    (),
    size_of::<u16>() + size_of::<u8>(),
    |r| Action::StartStreaming {
        rate_hz: r.rate_hz,
        streams: r.streams
    }
);

/// 0x82 ([`Action::StopStreaming`]): stop all streams. Reply: `()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StopStreaming;
request!(StopStreaming, msg_type::STOP_STREAMING, (), 0, |_r| {
    Action::StopStreaming
});

/// 0x83 ([`Action::Identify`]): blink the LED for `duration_ms`. Reply: `()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Identify {
    /// Blink time in ms.
    pub duration_ms: u16,
}
request!(Identify, msg_type::IDENTIFY, (), size_of::<u16>(), |r| {
    Action::Identify {
        duration_ms: r.duration_ms,
    }
});

/// 0x84 ([`Action::SetName`]): store a new name. Reply: `()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SetName(pub Name);
request!(SetName, msg_type::SET_NAME, (), Name::MAX_LEN, |r| {
    Action::SetName(r.0)
});

/// 0x85 ([`Action::CalibrateGyroBias`]): measure the gyro's zero rate at rest over
/// `duration_ms`. Reply: the board's [`SensorCalibration`] with the new zero rate (its
/// `gyro_zero_q8`), which follows the ack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct CalibrateGyroBias {
    /// Averaging time in ms.
    pub duration_ms: u16,
}
request!(
    CalibrateGyroBias,
    msg_type::CALIBRATE_GYRO_BIAS,
    SensorCalibration,
    size_of::<u16>(),
    |r| Action::CalibrateGyroBias {
        duration_ms: r.duration_ms
    }
);

/// 0x86 ([`Action::SetTime`]): set the board clock to `t_micros`. Reply: the
/// [`BoardTime`] in the ack.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SetTime {
    /// New board time, µs.
    pub t_micros: u32,
}
request!(
    SetTime,
    msg_type::SET_TIME,
    BoardTime,
    size_of::<u32>(),
    |r| {
        Action::SetTime {
            t_micros: r.t_micros,
        }
    }
);

/// 0x87 ([`Action::GetInfo`]): say who you are. Reply: the [`Hello`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct GetInfo;
request!(GetInfo, msg_type::GET_INFO, Hello, 0, |_r| Action::GetInfo);

/// 0x88 ([`Action::Reboot`]): stop, ack, reset. Reply: `()` (the hello after the restart is
/// not part of the answer: it comes from the new boot).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Reboot;
request!(Reboot, msg_type::REBOOT, (), 0, |_r| Action::Reboot);

/// 0x89 ([`Action::ReadCalibration`]): send the calibration the board applies. Reply: that
/// [`SensorCalibration`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ReadCalibration;
request!(
    ReadCalibration,
    msg_type::READ_CALIBRATION,
    SensorCalibration,
    0,
    |_r| Action::ReadCalibration
);

/// 0x8A ([`Action::WriteCalibration`]): check, store and apply a calibration. Reply: `()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct WriteCalibration(pub SensorCalibration);
request!(
    WriteCalibration,
    msg_type::WRITE_CALIBRATION,
    (),
    SENSOR_CALIBRATION_LEN,
    |r| Action::WriteCalibration(r.0)
);

/// 0x8B ([`Action::ClearCalibration`]): erase the stored calibration. Reply: `()`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ClearCalibration;
request!(ClearCalibration, msg_type::CLEAR_CALIBRATION, (), 0, |_r| {
    Action::ClearCalibration
});

/// 0x8C ([`Action::StartCalibrationMotion`]): blink for `duration_ms` while the person turns
/// the board. Reply: `()` (the ack comes at the start of the motion).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct StartCalibrationMotion {
    /// Motion time in ms.
    pub duration_ms: u16,
}
request!(
    StartCalibrationMotion,
    msg_type::START_CALIBRATION_MOTION,
    (),
    size_of::<u16>(),
    |r| Action::StartCalibrationMotion {
        duration_ms: r.duration_ms
    }
);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::message::Nack;

    fn ack(id: u8, command_type: u8) -> Message {
        Message::Ack(Ack {
            command_id: id,
            command_type,
            t_micros: 77,
        })
    }

    fn calibration(zero: i16) -> Message {
        Message::Calibration(SensorCalibration {
            parts: crate::CalibrationParts::GYRO,
            gyro_zero_q8: [zero; 3],
            ..SensorCalibration::NONE
        })
    }

    #[test]
    fn each_request_is_its_action() {
        let name = Name::new("x").unwrap();
        let cal = SensorCalibration::NONE;
        let codes = [
            (
                StartStreaming {
                    rate_hz: 1,
                    streams: Streams::RAW,
                }
                .command(1),
                StartStreaming::MSG_TYPE,
            ),
            (StopStreaming.command(1), StopStreaming::MSG_TYPE),
            (Identify { duration_ms: 1 }.command(1), Identify::MSG_TYPE),
            (SetName(name).command(1), SetName::MSG_TYPE),
            (
                CalibrateGyroBias { duration_ms: 1 }.command(1),
                CalibrateGyroBias::MSG_TYPE,
            ),
            (SetTime { t_micros: 1 }.command(1), SetTime::MSG_TYPE),
            (GetInfo.command(1), GetInfo::MSG_TYPE),
            (Reboot.command(1), Reboot::MSG_TYPE),
            (ReadCalibration.command(1), ReadCalibration::MSG_TYPE),
            (WriteCalibration(cal).command(1), WriteCalibration::MSG_TYPE),
            (ClearCalibration.command(1), ClearCalibration::MSG_TYPE),
            (
                StartCalibrationMotion { duration_ms: 1 }.command(1),
                StartCalibrationMotion::MSG_TYPE,
            ),
        ];
        for (command, code) in codes {
            assert_eq!(command.action.msg_type(), code, "{command:?}");
            let len = crate::message::body_len(code);
            assert_eq!(len, Some(Message::Command(command).payload_len() - 1));
        }
    }

    #[test]
    fn a_plain_action_is_done_at_its_ack() {
        let mut x = Exchange::<StopStreaming>::new(5);
        // Another command's answer, a sample stream's messages: not part of it.
        assert_eq!(x.on_message(&ack(6, StopStreaming::MSG_TYPE)), None);
        assert_eq!(x.on_message(&calibration(1)), None);
        assert_eq!(x.on_message(&ack(5, StopStreaming::MSG_TYPE)), Some(Ok(())));
        // Once settled, a repeated ack (the command was resent) yields nothing more.
        assert_eq!(x.on_message(&ack(5, StopStreaming::MSG_TYPE)), None);
    }

    #[test]
    fn a_gyro_bias_yields_the_calibration_after_its_ack() {
        let mut x = Exchange::<CalibrateGyroBias>::new(9);
        // A Calibration before the ack answers an earlier command: not this bias.
        assert_eq!(x.on_message(&calibration(-3)), None);
        assert_eq!(x.on_message(&ack(9, CalibrateGyroBias::MSG_TYPE)), None);
        let reply = x.on_message(&calibration(128));
        let Some(Ok(cal)) = reply else {
            panic!("no bias: {reply:?}");
        };
        assert_eq!(cal.gyro_zero_q8, [128; 3]);
    }

    #[test]
    fn a_nack_is_the_typed_error() {
        let mut x = Exchange::<WriteCalibration>::new(2);
        let nack = Message::Nack(Nack {
            command_id: 2,
            command_type: WriteCalibration::MSG_TYPE,
            reason: NackReason::StorageFailed,
        });
        assert_eq!(
            x.on_message(&nack),
            Some(Err(ReplyError::Nacked(NackReason::StorageFailed)))
        );
        // Settled: a late ack (of a resend) does not turn the refusal into a success.
        assert_eq!(x.on_message(&ack(2, WriteCalibration::MSG_TYPE)), None);
    }
}
