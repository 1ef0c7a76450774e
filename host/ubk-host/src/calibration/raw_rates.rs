//! A recording's raw gyro readings per segment, on the host's time base: what the rate form
//! of the functional elbow step ([`ubk_core::calib::hinge::axes_from_rates`]) needs from a
//! recording made with `ubk record --raw`.
//!
//! Each raw sample's gyro counts are converted as the firmware converts them, with the
//! board's sensor calibration as the recording holds it (its gyro zero is the bias
//! correction): each sample with the last [`Message::Calibration`] before it, the samples
//! before the first with the first if the board's hello says it was calibrated, else none —
//! the rule of [`crate::refuse`]. The board time of a raw sample is the board's clock, as
//! for its orientation samples; it is mapped to host time by the very clock mapping the
//! solve used (the capture is replayed through an [`Ingest`], which also decides which
//! segment each port's board is on, hellos and recorded assignments alike). So the rates of
//! two boards are on one time base, as their orientations are.
//!
//! The two boards of an arm do not sample at the same instants: [`paired_rates`] puts the
//! distal board's readings onto the proximal one's times by linear interpolation between
//! neighbouring readings, and skips the instants where the distal board has a gap.

use crate::capture::Capture;
use crate::clock_sync::MicrosUnwrapper;
use crate::ingest::{Ingest, IngestConfig};
use std::ops::ControlFlow;
use ubk_core::model::{BodyModel, Segment, SegmentMap};
use ubk_core::types::Vec3;
use ubk_proto::{CalibrationParts, Converter, Decoder, Message, RawScales, SensorCalibration};

/// A raw sample whose mapped host time is farther than this from its arrival is dropped,
/// seconds: it was mapped with a clock that no longer held (a board that rebooted between
/// its raw sample and the orientation sample that reveals it).
const MAX_ARRIVAL_LAG_SECS: f64 = 1.0;

/// Two neighbouring readings farther apart than this many of the board's median sample
/// spacings are a gap (one lost sample is bridged, as the timeline does at 200 Hz).
const MAX_GAP_SPACINGS: f64 = 2.5;

/// At most this many reading pairs go into the estimate (evenly spaced over the take):
/// the rate form's cost is linear in them, and a few minutes of motion say no more about
/// two fixed axes than this does.
pub const MAX_RATE_PAIRS: usize = 20_000;

/// Readings where both boards turn slower than this (rad/s) say nothing about the axis and
/// are left out before the thinning to [`MAX_RATE_PAIRS`].
const MIN_INFORMATIVE_RATE_RAD_S: f64 = 0.05;

/// One gyro reading of a segment's board.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RateSample {
    /// Host time, seconds (the solve's time base).
    pub t_secs: f64,
    /// The angular rate in the sensor's frame, rad/s, bias-corrected as the board's
    /// calibration says.
    pub omega_rad_s: Vec3,
}

/// Every segment's raw gyro readings in time order (empty for a segment whose board
/// recorded no raw stream).
pub type SegmentRates = SegmentMap<Vec<RateSample>>;

/// One raw gyro reading as recorded, before conversion.
struct RawGyro {
    t_secs: f64,
    segment: Segment,
    counts: [u16; 3],
}

/// What the recording holds for one port.
#[derive(Default)]
struct PortRaw {
    decoder: Decoder,
    unwrap: MicrosUnwrapper,
    /// The ingest's (opens, clock restarts) of the port when last seen: a change means the
    /// board's clock started over.
    epoch: (u32, u32),
    scales: Option<RawScales>,
    calibration_announced: bool,
    /// The recorded calibrations, each with the number of raw readings before it.
    calibrations: Vec<(usize, SensorCalibration)>,
    raws: Vec<RawGyro>,
}

/// The raw gyro readings of every segment in `capture` (module docs). `model` is only what
/// the replay's pipeline needs to exist; nothing is solved.
pub fn raw_rates(capture: &Capture, model: &BodyModel) -> SegmentRates {
    let mut ingest = Ingest::new(capture.ingest_ports(), *model, IngestConfig::default());
    let mut ports: Vec<PortRaw> = (0..capture.ports.len())
        .map(|_| PortRaw::default())
        .collect();
    let n = capture.chunks.len();
    capture.feed(0..n, &mut ingest, |ingest, i, arrival_secs| {
        if let Some(chunk) = capture.chunks.get(i) {
            read_chunk(ingest, &mut ports, chunk.port, arrival_secs, &chunk.bytes);
        }
        ControlFlow::Continue(())
    });
    let mut out: SegmentRates = SegmentMap::from_fn(|_| Vec::new());
    for port in &ports {
        convert(port, &mut out);
    }
    for readings in out.0.iter_mut() {
        readings.sort_by(|a, b| a.t_secs.total_cmp(&b.t_secs));
        readings.dedup_by(|a, b| a.t_secs <= b.t_secs);
    }
    out
}

/// Decodes one chunk of `port` after the ingest has taken it (so its clock mapping holds
/// the chunk's own orientation samples).
fn read_chunk(
    ingest: &Ingest,
    ports: &mut [PortRaw],
    port: usize,
    arrival_secs: f64,
    mut bytes: &[u8],
) {
    let (Some(raw), Some(state)) = (ports.get_mut(port), ingest.ports().get(port)) else {
        return;
    };
    let epoch = (state.opens, state.clock_restarts);
    if epoch != raw.epoch {
        raw.unwrap.reset();
        raw.epoch = epoch;
    }
    while let Some(result) = raw.decoder.feed(&mut bytes) {
        match result {
            Ok(Message::RawSample(r)) => {
                let board_secs = raw.unwrap.unwrap(r.t_micros) as f64 * 1e-6;
                let (Some(segment), Some(t_secs)) =
                    (state.segment, state.clock.host_secs(board_secs))
                else {
                    continue;
                };
                if (t_secs - arrival_secs).abs() <= MAX_ARRIVAL_LAG_SECS {
                    raw.raws.push(RawGyro {
                        t_secs,
                        segment,
                        counts: r.gyro,
                    });
                }
            }
            Ok(Message::Hello(h)) => {
                raw.scales.get_or_insert(h.scales);
                raw.calibration_announced |= h.sensors.calibrated() != CalibrationParts::EMPTY;
            }
            Ok(Message::Calibration(c)) => raw.calibrations.push((raw.raws.len(), c)),
            _ => {}
        }
    }
}

/// Converts one port's readings (the calibration rule of the module docs) into `out`.
fn convert(port: &PortRaw, out: &mut SegmentRates) {
    let scales = port.scales.unwrap_or_default();
    let mut calibrations = port.calibrations.iter().peekable();
    let first = calibrations
        .peek()
        .filter(|_| port.calibration_announced)
        .map_or(&SensorCalibration::NONE, |(_, c)| c);
    let mut conv = Converter::new(&scales, first);
    for (i, r) in port.raws.iter().enumerate() {
        while let Some((_, c)) = calibrations.next_if(|(before, _)| *before <= i) {
            conv = Converter::new(&scales, c);
        }
        let w = conv.gyro_rad_s(r.counts);
        let omega = Vec3::new(f64::from(w[0]), f64::from(w[1]), f64::from(w[2]));
        if omega.iter().all(|c| c.is_finite()) {
            out[r.segment].push(RateSample {
                t_secs: r.t_secs,
                omega_rad_s: omega,
            });
        }
    }
}

/// The median spacing of time-ordered readings, seconds (`None` with fewer than two).
fn median_spacing_secs(readings: &[RateSample]) -> Option<f64> {
    let mut d: Vec<f64> = readings
        .windows(2)
        .map(|w| w[1].t_secs - w[0].t_secs)
        .filter(|d| *d > 0.0)
        .collect();
    if d.is_empty() {
        return None;
    }
    let mid = d.len() / 2;
    let (_, m, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*m)
}

/// The readings of `a` with those of `b` interpolated onto their times (both time-ordered),
/// as two equally long lists of rates: an instant of `a` outside `b`'s span, or inside a
/// gap of `b` (neighbours more than 2.5 times `b`'s median spacing apart: one lost reading
/// is bridged), is skipped, and so is one where neither board turns. At most
/// [`MAX_RATE_PAIRS`] pairs, evenly spaced over the take.
pub fn paired_rates(a: &[RateSample], b: &[RateSample]) -> (Vec<Vec3>, Vec<Vec3>) {
    let Some(spacing) = median_spacing_secs(b) else {
        return (Vec::new(), Vec::new());
    };
    let max_gap = MAX_GAP_SPACINGS * spacing;
    let mut pairs = Vec::new();
    let mut j = 0;
    for s in a {
        while j + 1 < b.len() && b[j + 1].t_secs <= s.t_secs {
            j += 1;
        }
        let (Some(b0), Some(b1)) = (b.get(j), b.get(j + 1)) else {
            continue;
        };
        let gap = b1.t_secs - b0.t_secs;
        if s.t_secs < b0.t_secs || s.t_secs > b1.t_secs || gap > max_gap || gap <= 0.0 {
            continue;
        }
        let f = (s.t_secs - b0.t_secs) / gap;
        let wb = b0.omega_rad_s * (1.0 - f) + b1.omega_rad_s * f;
        if s.omega_rad_s.norm() > MIN_INFORMATIVE_RATE_RAD_S
            || wb.norm() > MIN_INFORMATIVE_RATE_RAD_S
        {
            pairs.push((s.omega_rad_s, wb));
        }
    }
    let step = pairs.len().div_ceil(MAX_RATE_PAIRS).max(1);
    pairs.into_iter().step_by(step).unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn readings(
        times: impl IntoIterator<Item = f64>,
        rate: impl Fn(f64) -> Vec3,
    ) -> Vec<RateSample> {
        times
            .into_iter()
            .map(|t| RateSample {
                t_secs: t,
                omega_rad_s: rate(t),
            })
            .collect()
    }

    #[test]
    fn the_distal_readings_are_interpolated_onto_the_proximal_times_and_gaps_skipped() {
        let rate = |t: f64| Vec3::new(1.0 + t, 2.0 * t, -0.5);
        // A at 200 Hz from 0; B at 200 Hz, 1.7 ms later, with 10 readings lost at 0.5 s.
        let a = readings((0..400).map(|k| k as f64 * 0.005), rate);
        let b = readings(
            (0..400)
                .filter(|k| !(100..110).contains(k))
                .map(|k| k as f64 * 0.005 + 0.0017),
            rate,
        );
        let (wa, wb) = paired_rates(&a, &b);
        // A's first reading is before B's first, its last after B's second-to-last's
        // neighbour; the lost stretch of B (55 ms) is skipped.
        let expected = a
            .iter()
            .filter(|s| s.t_secs >= 0.0017 && s.t_secs <= 399.0 * 0.005 + 0.0017)
            .filter(|s| !(s.t_secs > 99.0 * 0.005 + 0.0017 && s.t_secs < 110.0 * 0.005 + 0.0017))
            .count();
        assert_eq!(wa.len(), expected);
        assert_eq!(wb.len(), expected);
        // The rate is linear in time: interpolation gives it exactly at A's instants.
        for (x, y) in wa.iter().zip(&wb) {
            assert!((x - y).norm() < 1e-12, "{x} vs {y}");
        }
    }

    #[test]
    fn still_readings_are_left_out_and_long_takes_thinned() {
        let still = readings((0..100).map(|k| k as f64 * 0.01), |_| Vec3::zeros());
        assert_eq!(paired_rates(&still, &still).0.len(), 0);
        let n = 3 * MAX_RATE_PAIRS;
        let moving = readings((0..n).map(|k| k as f64 * 0.005), |_| Vec3::x());
        let (wa, wb) = paired_rates(&moving, &moving);
        assert!(wa.len() <= MAX_RATE_PAIRS && wa.len() > MAX_RATE_PAIRS / 2);
        assert_eq!(wa.len(), wb.len());
        assert_eq!(paired_rates(&moving, &[]).0.len(), 0);
    }
}
