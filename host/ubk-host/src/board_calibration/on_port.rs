//! The board-calibration procedure over a serial port.
//!
//! One reader thread for the port (the session's own, [`crate::serial`]), a [`Decoder`], and
//! a [`TumbleRun`] fed with what arrives; the caller's thread waits on the reader's channel
//! and never blocks on the port itself.

use super::tumble_run::{Phase, TumbleReport, TumbleRun};
use crate::serial::{PortEvent, spawn_reader_with_commands};
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{RecvTimeoutError, sync_channel};
use std::time::{Duration, Instant};
use ubk_proto::{Decoder, Streams};

/// How long the port may take to open and the board to say hello, seconds.
pub const CONNECT_TIMEOUT_SECS: f64 = 5.0;

/// Runs the procedure on the board at `path`. `progress` sees the phase, the seconds since
/// the start and the raw samples collected, whenever something arrives (at least every
/// 100 ms). Returns the report, or one line saying what went wrong and what to do.
pub fn calibrate_on_port(
    path: &Path,
    baud: u32,
    motion_secs: f64,
    progress: &mut dyn FnMut(&Phase, f64, usize),
) -> Result<TumbleReport, String> {
    let (tx, rx) = sync_channel(1024);
    let (command_tx, command_rx) = sync_channel::<Vec<u8>>(64);
    let stop = Arc::new(AtomicBool::new(false));
    // The reader's opening StartStreaming asks for the raw stream; the run collects only
    // what arrives during the motion.
    let reader = spawn_reader_with_commands(
        0,
        path.to_path_buf(),
        baud,
        Streams::RAW,
        tx,
        stop.clone(),
        command_rx,
    )
    .map_err(|e| format!("cannot start the port's reader thread: {e}"))?;
    let start = Instant::now();
    let secs = || start.elapsed().as_secs_f64();
    let mut run = TumbleRun::new(motion_secs);
    let mut decoder = Decoder::new();
    let mut opened = false;
    let mut open_failure: Option<String> = None;
    while !run.is_finished() {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(PortEvent::Opened { .. }) => opened = true,
            Ok(PortEvent::OpenFailed { reason, .. }) => open_failure = Some(reason),
            Ok(PortEvent::Closed { reason, .. }) => {
                run.abort(format!("the port closed ({reason}); run again"));
            }
            Ok(PortEvent::Bytes { bytes, .. }) => {
                let mut rest = bytes.as_slice();
                while !rest.is_empty() {
                    if let Some(Ok(message)) = decoder.feed(&mut rest) {
                        run.on_message(&message, secs());
                    }
                }
            }
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                run.abort("the port's reader thread stopped; run again");
            }
        }
        if !opened && secs() > CONNECT_TIMEOUT_SECS {
            let why = open_failure
                .take()
                .unwrap_or_else(|| "it did not open".to_string());
            run.abort(format!(
                "{why}; check the path (`ubk ports`, or the paths `ubk simulate` prints)"
            ));
        }
        if opened && *run.phase() == Phase::Identify && secs() > CONNECT_TIMEOUT_SECS {
            run.abort("no hello from the board: is it powered and paired?");
        }
        for frame in run.poll(secs()) {
            // A full queue means the reader is stuck on the port: the run's retries cover it.
            let _ = command_tx.try_send(frame);
        }
        progress(run.phase(), secs(), run.samples_collected());
    }
    // Let the reader write the last commands (the stop of the raw stream) before it ends.
    std::thread::sleep(Duration::from_millis(60));
    stop.store(true, Ordering::Relaxed);
    let _ = reader.join();
    match run.phase() {
        Phase::Done(report) => Ok((**report).clone()),
        Phase::Failed(reason) => Err(reason.clone()),
        _ => Err("the run ended unfinished".into()),
    }
}
