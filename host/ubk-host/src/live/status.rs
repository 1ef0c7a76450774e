//! The pipeline's per-port state as the [`BoardStatus`]es a caller sees, and as the counters
//! a recording ends with.

use super::commands::BoardCommands;
use super::{BoardStatus, LinkState};
use crate::ingest::{Ingest, PortState};

/// A board with no sample for this long is silent, seconds.
const SILENT_AFTER_SECS: f64 = 0.5;

/// Every port's status at session time `now_secs`. A replayed port counts as open.
pub(super) fn board_statuses(
    ingest: &Ingest,
    commands: &BoardCommands,
    port_errors: &[Option<String>],
    replay: bool,
    now_secs: f64,
) -> Vec<BoardStatus> {
    ingest
        .ports()
        .iter()
        .enumerate()
        .map(|(index, port)| {
            let stats = port.total_stats();
            let last = port.last_sample_secs.map(|t| (now_secs - t).max(0.0));
            let link = match (port.open || replay, last) {
                (false, _) if port.opens > 0 => LinkState::Lost,
                (false, _) => LinkState::Connecting,
                (true, Some(ago)) if ago < SILENT_AFTER_SECS => LinkState::Ok,
                (true, _) => LinkState::Silent,
            };
            BoardStatus {
                port: port.name.clone(),
                board_id: port.hello.map(|h| h.board_id),
                name: port.hello.map(|h| h.name.as_str().to_string()),
                segment: port.segment,
                link,
                rate_hz: port.rate_hz(now_secs),
                packet_loss: port.loss.fraction(),
                received_samples: port.loss.received,
                lost_samples: port.loss.lost,
                crc_errors: stats.crc_errors,
                framing_errors: framing_errors(&stats),
                bad_messages: stats.bad_messages,
                reconnects: port.opens.saturating_sub(1),
                clock_restarts: port.clock_restarts,
                error: port_errors.get(index).cloned().flatten(),
                last_seen_secs_ago: last,
                battery_mv: port.status.map(|s| s.battery_mv).filter(|v| *v > 0),
                mag_disturbed: port.flags.contains(ubk_proto::SampleFlags::MAG_DISTURBED),
                clock_offset_secs: port
                    .last_sample_secs
                    .and_then(|_| port.clock.offset_secs(now_secs)),
                clock_drift_ppm: port.clock.drift_ppm(),
                gyro_bias: commands.gyro_bias_outcome(index),
                // Filled in by the worker, which owns the runs.
                sensor_calibration: None,
            }
        })
        .collect()
}

/// Frames lost to broken framing: invalid COBS, too short, or over the size bound (CRC
/// failures are counted apart).
fn framing_errors(stats: &ubk_proto::DecoderStats) -> u32 {
    stats.malformed_frames.saturating_add(stats.oversize_frames)
}

/// A port's counters as the event a recording ends with (RECORDING.md).
pub(super) fn counters_text(port: &PortState) -> String {
    let stats = port.total_stats();
    format!(
        "counters: received {} samples, lost {}, CRC errors {}, framing errors {}, bad messages {}, reconnects {}, clock restarts {}",
        port.loss.received,
        port.loss.lost,
        stats.crc_errors,
        framing_errors(&stats),
        stats.bad_messages,
        port.opens.saturating_sub(1),
        port.clock_restarts
    )
}
