//! The error type every driver returns.

use core::fmt;

/// Why a driver call failed. `E` is the bus (I²C, ADC or UART) error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum Error<E> {
    /// The bus reported an error (NACK, arbitration loss, overrun…).
    Bus(E),
    /// The identification register did not hold the part's value: wrong part or no part.
    WrongDevice {
        /// The first identification byte read.
        id: u8,
    },
    /// A bounded wait (data ready, a module's response) ran out.
    Timeout,
    /// The self-test response was outside the datasheet's limits.
    SelfTestFailed,
    /// A reading was at the part's overflow value (HMC5843: −4096) or an ADC rail.
    Overflow,
    /// A module answered a command with something other than `OK` (FB155BC: `ERROR`).
    Rejected,
    /// An argument was outside what the part accepts (a name too long, a baud rate it lacks).
    InvalidArgument,
}

impl<E> From<E> for Error<E> {
    fn from(e: E) -> Self {
        Error::Bus(e)
    }
}

impl<E: fmt::Debug> fmt::Display for Error<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Bus(e) => write!(f, "bus error: {e:?}"),
            Error::WrongDevice { id } => write!(f, "unexpected device id 0x{id:02x}"),
            Error::Timeout => f.write_str("timed out waiting for the device"),
            Error::SelfTestFailed => f.write_str("self-test response outside the datasheet limits"),
            Error::Overflow => f.write_str("reading at the overflow value"),
            Error::Rejected => f.write_str("the module rejected the command"),
            Error::InvalidArgument => f.write_str("argument outside what the part accepts"),
        }
    }
}

impl<E: fmt::Debug> core::error::Error for Error<E> {}
