//! FB155BC Bluetooth SPP module (Firmtech) over a UART: AT set-up and connection state.
//!
//! Firmtech's AT command language (appendix B of the module's manual): a command is ASCII
//! ending in CR (0x0D); every reply is `CR LF <response> CR LF`, with `OK` or `ERROR` as the
//! response. While no peer is connected the module is in command mode and reports
//! connection changes as unsolicited `CONNECT <address>` and `DISCONNECT` lines; once a peer is
//! connected, bytes pass through transparently (AT commands are then data, which is why the
//! firmware sets the module up at boot, before a host connects).
//!
//! Set-up at boot ([`Fb155bc::setup`]): `AT` (is it there?), `AT+BTNAME="…"`, `AT+BTMODE,3`
//! (slave, discoverable and connectable), `AT+UARTCONFIG,<baud>,N,1,0` (8N1, no hardware
//! flow control), then `ATZ` (reset; the new settings apply after it, about 2 s later).

use embedded_hal::delay::DelayNs;
use embedded_hal_nb::nb;
use embedded_hal_nb::serial::{Read, Write};

use crate::Error;

/// Longest device name the module accepts.
pub const MAX_NAME_LEN: usize = 16;
/// Baud rates the module's UART supports.
pub const BAUD_RATES: [u32; 8] = [
    9_600, 19_200, 38_400, 57_600, 115_200, 230_400, 460_800, 921_600,
];
/// Longest response line kept; longer lines are truncated.
const LINE_CAP: usize = 32;
/// Delay between UART polls while waiting for a response.
const POLL_US: u32 = 50;
/// Poll budget for one response: 20 000 × 50 µs = 1 s.
const RESPONSE_POLLS: u32 = 20_000;

/// Connection state as the module last reported it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum LinkState {
    /// No peer (command mode).
    Disconnected,
    /// A peer is connected (transparent data mode).
    Connected,
}

/// An unsolicited event from the module.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Event {
    /// `CONNECT …`: a peer opened the serial port.
    Connected,
    /// `DISCONNECT`: the peer went away.
    Disconnected,
}

/// An FB155BC on a UART.
#[derive(Debug)]
pub struct Fb155bc<U> {
    uart: U,
    line: [u8; LINE_CAP],
    line_len: usize,
    state: LinkState,
}

impl<U: Read<u8> + Write<u8>> Fb155bc<U> {
    /// A driver for the module on `uart` (at the module's current baud rate).
    pub fn new(uart: U) -> Self {
        Self {
            uart,
            line: [0; LINE_CAP],
            line_len: 0,
            state: LinkState::Disconnected,
        }
    }

    /// Gives the UART back.
    pub fn release(self) -> U {
        self.uart
    }

    /// The connection state from the last event seen.
    pub fn state(&self) -> LinkState {
        self.state
    }

    /// Sets the module up: checks it answers, sets its name, slave mode and the UART baud
    /// rate, and resets it so the settings apply. Each step waits at most about 1 s.
    pub fn setup(
        &mut self,
        name: &str,
        baud: u32,
        delay: &mut impl DelayNs,
    ) -> Result<(), Error<U::Error>> {
        if name.is_empty()
            || name.len() > MAX_NAME_LEN
            || !name.bytes().all(|b| b.is_ascii_graphic() && b != b'"')
            || !BAUD_RATES.contains(&baud)
        {
            return Err(Error::InvalidArgument);
        }
        self.command(&[b"AT"], delay)?;
        self.command(&[b"AT+BTNAME=\"", name.as_bytes(), b"\""], delay)?;
        self.command(&[b"AT+BTMODE,3"], delay)?;
        let mut digits = [0u8; 10];
        let baud_text = decimal(baud, &mut digits);
        self.command(&[b"AT+UARTCONFIG,", baud_text, b",N,1,0"], delay)?;
        self.command(&[b"ATZ"], delay)
    }

    /// Sends one command (its parts concatenated, CR appended) and waits for `OK`.
    /// Unsolicited connection lines seen meanwhile update [`state`](Self::state).
    pub fn command(
        &mut self,
        parts: &[&[u8]],
        delay: &mut impl DelayNs,
    ) -> Result<(), Error<U::Error>> {
        for part in parts {
            for &b in *part {
                self.write_byte(b, delay)?;
            }
        }
        self.write_byte(b'\r', delay)?;
        for _ in 0..RESPONSE_POLLS {
            match self.poll_line()? {
                Some(Line::Ok) => return Ok(()),
                Some(Line::Error) => return Err(Error::Rejected),
                _ => delay.delay_us(POLL_US),
            }
        }
        Err(Error::Timeout)
    }

    /// Reads whatever bytes are waiting (never blocks) and returns a connection event if a
    /// complete `CONNECT`/`DISCONNECT` line arrived.
    pub fn poll_event(&mut self) -> Result<Option<Event>, Error<U::Error>> {
        loop {
            match self.poll_line()? {
                Some(Line::Connect) => return Ok(Some(Event::Connected)),
                Some(Line::Disconnect) => return Ok(Some(Event::Disconnected)),
                Some(_) => continue,
                None => return Ok(None),
            }
        }
    }

    fn write_byte(&mut self, b: u8, delay: &mut impl DelayNs) -> Result<(), Error<U::Error>> {
        for _ in 0..RESPONSE_POLLS {
            match self.uart.write(b) {
                Ok(()) => return Ok(()),
                Err(nb::Error::WouldBlock) => delay.delay_us(POLL_US),
                Err(nb::Error::Other(e)) => return Err(Error::Bus(e)),
            }
        }
        Err(Error::Timeout)
    }

    /// Takes bytes until a line ends or none are waiting; classifies a complete line.
    fn poll_line(&mut self) -> Result<Option<Line>, Error<U::Error>> {
        loop {
            let b = match self.uart.read() {
                Ok(b) => b,
                Err(nb::Error::WouldBlock) => return Ok(None),
                Err(nb::Error::Other(e)) => return Err(Error::Bus(e)),
            };
            match b {
                // Lines end in CR LF: CR is dropped, LF ends the line (and the whole
                // reply is consumed before the next command goes out).
                b'\r' => continue,
                b'\n' => {
                    if self.line_len == 0 {
                        continue;
                    }
                    let line = classify(&self.line[..self.line_len]);
                    self.line_len = 0;
                    match line {
                        Line::Connect => self.state = LinkState::Connected,
                        Line::Disconnect => self.state = LinkState::Disconnected,
                        _ => {}
                    }
                    return Ok(Some(line));
                }
                _ => {
                    if self.line_len < LINE_CAP {
                        self.line[self.line_len] = b;
                        self.line_len += 1;
                    }
                }
            }
        }
    }
}

/// A response line, classified.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Line {
    Ok,
    Error,
    Connect,
    Disconnect,
    Other,
}

fn classify(line: &[u8]) -> Line {
    if line == b"OK" {
        Line::Ok
    } else if line == b"ERROR" {
        Line::Error
    } else if line.starts_with(b"DISCONNECT") {
        Line::Disconnect
    } else if line.starts_with(b"CONNECT") {
        Line::Connect
    } else {
        Line::Other
    }
}

/// `value` in decimal ASCII, written at the end of `buf`.
fn decimal(mut value: u32, buf: &mut [u8; 10]) -> &[u8] {
    let mut i = buf.len();
    loop {
        i -= 1;
        buf[i] = b'0' + (value % 10) as u8;
        value /= 10;
        if value == 0 {
            break;
        }
    }
    &buf[i..]
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal_mock::eh1::delay::NoopDelay;
    use embedded_hal_mock::eh1::serial::{Mock, Transaction as T};
    use std::vec::Vec;

    fn cmd(text: &str) -> Vec<T<u8>> {
        let mut bytes = text.as_bytes().to_vec();
        bytes.push(b'\r');
        vec![T::write_many(bytes), T::read_many(b"\r\nOK\r\n")]
    }

    #[test]
    fn setup_sends_name_mode_baud_and_reset() {
        let mut script = Vec::new();
        for c in [
            "AT",
            "AT+BTNAME=\"ubk-3\"",
            "AT+BTMODE,3",
            "AT+UARTCONFIG,115200,N,1,0",
            "ATZ",
        ] {
            script.extend(cmd(c));
        }
        let mut uart = Mock::new(&script);
        let mut bt = Fb155bc::new(uart.clone());
        assert_eq!(bt.setup("ubk-3", 115_200, &mut NoopDelay), Ok(()));
        uart.done();
    }

    #[test]
    fn error_response_is_rejected() {
        let mut uart = Mock::new(&[
            T::write_many(b"AT+BTMODE,3\r"),
            T::read_many(b"\r\nERROR\r\n"),
        ]);
        let mut bt = Fb155bc::new(uart.clone());
        assert_eq!(
            bt.command(&[b"AT+BTMODE,3"], &mut NoopDelay),
            Err(Error::Rejected)
        );
        uart.done();
    }

    #[test]
    fn bad_arguments_send_nothing() {
        let mut uart = Mock::new(&[]);
        let mut bt = Fb155bc::new(uart.clone());
        assert_eq!(
            bt.setup("a name with spaces", 115_200, &mut NoopDelay),
            Err(Error::InvalidArgument)
        );
        assert_eq!(
            bt.setup("ubk", 12_345, &mut NoopDelay),
            Err(Error::InvalidArgument)
        );
        uart.done();
    }

    #[test]
    fn a_silent_module_times_out() {
        let mut script = vec![T::write_many(b"AT\r")];
        for _ in 0..RESPONSE_POLLS {
            script.push(T::read_error(nb::Error::WouldBlock));
        }
        let mut uart = Mock::new(&script);
        let mut bt = Fb155bc::new(uart.clone());
        assert_eq!(bt.command(&[b"AT"], &mut NoopDelay), Err(Error::Timeout));
        uart.done();
    }

    #[test]
    fn connection_events_track_the_state() {
        let mut uart = Mock::new(&[
            T::read_many(b"\r\nCONNECT 0001950A1B2C\r\n"),
            T::read_error(nb::Error::WouldBlock),
            T::read_many(b"\r\nDISCONNECT\r\n"),
            T::read_error(nb::Error::WouldBlock),
        ]);
        let mut bt = Fb155bc::new(uart.clone());
        assert_eq!(bt.poll_event(), Ok(Some(Event::Connected)));
        assert_eq!(bt.state(), LinkState::Connected);
        assert_eq!(bt.poll_event(), Ok(None));
        assert_eq!(bt.poll_event(), Ok(Some(Event::Disconnected)));
        assert_eq!(bt.state(), LinkState::Disconnected);
        assert_eq!(bt.poll_event(), Ok(None));
        uart.done();
    }

    #[test]
    fn decimal_formats_baud_rates() {
        let mut buf = [0u8; 10];
        assert_eq!(decimal(230_400, &mut buf), b"230400");
        assert_eq!(decimal(0, &mut buf), b"0");
    }
}
