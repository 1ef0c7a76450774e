//! One reader thread per serial port, feeding a bounded channel.
//!
//! The thread opens the port, asks the board who it is and to stream (the protocol's
//! `GetInfo` and `StartStreaming`), then reads whatever arrives and sends it on with the
//! arrival instant. When the port vanishes (read error, device gone) it reports the loss and
//! tries to reopen the same path every [`REOPEN_INTERVAL`], so a board that comes back —
//! a Bluetooth link re-established, a cable re-plugged — is picked up again.
//!
//! On every open the thread first discards whatever the OS buffered for the port: a board
//! that kept streaming while nobody read would otherwise hand the new session seconds of
//! old samples (and their sequence gaps) as if they were live.
//!
//! Commands to a board go through the same thread ([`spawn_reader_with_commands`]): the
//! caller queues encoded frames on a channel and the thread writes them between reads (at
//! most one read timeout, 20 ms, later), so no caller ever blocks on a port. Frames queued
//! while the port is closed are dropped when it reopens: they were meant for the board's
//! previous connection.

use crate::command_id::{OPENING_GET_INFO, OPENING_START_STREAMING};
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, SyncSender};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use ubk_proto::request::{GetInfo, Request, StartStreaming};
use ubk_proto::{Action, Command, MAX_FRAME_LEN, Message, Streams, encode_frame};

/// How often a lost port is retried.
pub const REOPEN_INTERVAL: Duration = Duration::from_millis(100);

/// The sample rate the host asks every board for, Hz.
pub const STREAM_RATE_HZ: u16 = 200;

/// Why `path` could not be opened, in words a user can act on.
fn open_failure(path: &std::path::Path, error: &serialport::Error) -> String {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            "no such device (is the board paired and bound, e.g. `rfcomm bind`?)".to_string()
        }
        Ok(m) if m.is_dir() => "is a directory, not a serial port".to_string(),
        Ok(m) if m.is_file() => "is a regular file, not a serial port".to_string(),
        _ => format!("cannot open: {error}"),
    }
}

/// What a reader reports.
#[derive(Debug, Clone, PartialEq)]
pub enum PortEvent {
    /// The port `port` opened.
    Opened {
        /// Port index.
        port: usize,
        /// When, on the clock of the bytes' arrivals (so that a recording orders the event
        /// and the bytes around it as they happened, however late the worker is).
        at: Instant,
    },
    /// The port could not be opened (it does not exist, is not a serial device, is busy or
    /// not permitted); the reader keeps trying. Sent once per distinct reason.
    OpenFailed {
        /// Port index.
        port: usize,
        /// What the OS said.
        reason: String,
    },
    /// The port closed or vanished.
    Closed {
        /// Port index.
        port: usize,
        /// Why.
        reason: String,
        /// When it was noticed (see [`PortEvent::Opened::at`]).
        at: Instant,
    },
    /// Bytes arrived.
    Bytes {
        /// Port index.
        port: usize,
        /// When the read returned them.
        arrival: Instant,
        /// The bytes.
        bytes: Vec<u8>,
    },
}

/// The streams a session asks for unless told otherwise: orientations and status.
pub const DEFAULT_STREAMS: Streams = Streams::ORIENTATION.with(Streams::STATUS, true);

/// The commands sent when a port opens: identify yourself, then send `streams` at
/// `rate_hz`.
pub fn start_commands(rate_hz: u16, streams: Streams) -> Vec<u8> {
    // Nothing waits for their answers: the hello reaches the session through the ingest,
    // and a board that does not stream is asked again (`live::commands`).
    let mut out = request_frame(OPENING_GET_INFO, GetInfo);
    out.extend(request_frame(
        OPENING_START_STREAMING,
        StartStreaming { rate_hz, streams },
    ));
    out
}

/// One command as a frame ready for the wire (empty if it cannot be encoded, which no
/// command of the protocol's size limits does).
pub fn command_frame(id: u8, action: Action) -> Vec<u8> {
    let mut buf = [0u8; MAX_FRAME_LEN];
    match encode_frame(&Message::Command(Command { id, action }), &mut buf) {
        Ok(n) => buf[..n].to_vec(),
        Err(_) => Vec::new(),
    }
}

/// A typed command ([`Request`]) as a frame ready for the wire: the same bytes as
/// [`command_frame`] of its action. Its answer is collected by a
/// [`ubk_proto::request::Exchange`] of the same id.
pub fn request_frame<R: Request>(id: u8, request: R) -> Vec<u8> {
    command_frame(id, request.action())
}

/// Spawns the reader of port `port` at `path` (it sends only the [`start_commands`], asking
/// for `streams`).
pub fn spawn_reader(
    port: usize,
    path: PathBuf,
    baud: u32,
    streams: Streams,
    tx: SyncSender<PortEvent>,
    stop: Arc<AtomicBool>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("ubk-serial-{port}"))
        .spawn(move || reader_loop(port, path, baud, streams, tx, stop, None))
}

/// Spawns the reader of port `port` at `path`, which also writes every frame that arrives
/// on `commands` to the board (see the module docs).
pub fn spawn_reader_with_commands(
    port: usize,
    path: PathBuf,
    baud: u32,
    streams: Streams,
    tx: SyncSender<PortEvent>,
    stop: Arc<AtomicBool>,
    commands: Receiver<Vec<u8>>,
) -> std::io::Result<JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("ubk-serial-{port}"))
        .spawn(move || reader_loop(port, path, baud, streams, tx, stop, Some(commands)))
}

fn reader_loop(
    port: usize,
    path: PathBuf,
    baud: u32,
    streams: Streams,
    tx: SyncSender<PortEvent>,
    stop: Arc<AtomicBool>,
    commands: Option<Receiver<Vec<u8>>>,
) {
    let mut buf = vec![0u8; 4096];
    let path_str = path.to_string_lossy().into_owned();
    let mut last_failure: Option<String> = None;
    while !stop.load(Ordering::Relaxed) {
        let opened = serialport::new(path_str.as_str(), baud)
            .timeout(Duration::from_millis(20))
            .open();
        let mut serial = match opened {
            Ok(s) => s,
            Err(e) => {
                let reason = open_failure(&path, &e);
                if last_failure.as_deref() != Some(reason.as_str()) {
                    last_failure = Some(reason.clone());
                    if tx.send(PortEvent::OpenFailed { port, reason }).is_err() {
                        return;
                    }
                }
                std::thread::sleep(REOPEN_INTERVAL);
                continue;
            }
        };
        last_failure = None;
        // Bytes the OS kept from before this open are not this session's (see the module
        // docs). A port that cannot clear its buffer still works; the timeline then sorts
        // out old samples by their times.
        let _ = serial.clear(serialport::ClearBuffer::Input);
        // Stale commands, queued for the previous connection, are not replayed to the board.
        if let Some(rx) = &commands {
            while rx.try_recv().is_ok() {}
        }
        let opened = PortEvent::Opened {
            port,
            at: Instant::now(),
        };
        if tx.send(opened).is_err() {
            return;
        }
        let mut written = serial
            .write_all(&start_commands(STREAM_RATE_HZ, streams))
            .and_then(|()| serial.flush());
        let reason = loop {
            if let Err(e) = written {
                break format!("write failed: {e}");
            }
            if let Some(rx) = &commands {
                let mut wrote = false;
                while let Ok(frame) = rx.try_recv() {
                    written = serial.write_all(&frame);
                    wrote = true;
                    if written.is_err() {
                        break;
                    }
                }
                if wrote && written.is_ok() {
                    written = serial.flush();
                }
                if written.is_err() {
                    continue;
                }
            }
            // Checked after the queue is written, so that the last commands (the session's
            // StopStreaming) reach the board before the thread ends.
            if stop.load(Ordering::Relaxed) {
                return;
            }
            match serial.read(&mut buf) {
                Ok(0) => {}
                Ok(n) => {
                    let event = PortEvent::Bytes {
                        port,
                        arrival: Instant::now(),
                        bytes: buf[..n].to_vec(),
                    };
                    if tx.send(event).is_err() {
                        return;
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => break e.to_string(),
            }
        };
        drop(serial);
        let closed = PortEvent::Closed {
            port,
            reason,
            at: Instant::now(),
        };
        if tx.send(closed).is_err() {
            return;
        }
        std::thread::sleep(REOPEN_INTERVAL);
    }
}

/// Serial ports the operating system lists (USB adapters, Bluetooth rfcomm…). Ptys are
/// never listed: pass their paths.
pub fn available_ports() -> Vec<String> {
    serialport::available_ports()
        .map(|ports| ports.into_iter().map(|p| p.port_name).collect())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_typed_opening_commands_are_the_bytes_of_their_actions() {
        let frame = |id, action| {
            let mut buf = [0u8; MAX_FRAME_LEN];
            let n = encode_frame(&Message::Command(Command { id, action }), &mut buf).unwrap();
            buf[..n].to_vec()
        };
        let mut expected = frame(OPENING_GET_INFO, Action::GetInfo);
        expected.extend(frame(
            OPENING_START_STREAMING,
            Action::StartStreaming {
                rate_hz: 200,
                streams: DEFAULT_STREAMS,
            },
        ));
        assert_eq!(start_commands(200, DEFAULT_STREAMS), expected);
        // GetInfo id 1, as PROTOCOL.md frames it: 05 87 01 crc crc 00.
        assert_eq!(&expected[..2], &[0x05, 0x87]);
    }
}
