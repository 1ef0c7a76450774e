//! Offline re-fusion: a recording's orientations computed again on the host from the boards'
//! raw sensor stream ([`ubk_proto::RawSample`], recorded with `ubk record --raw`).
//!
//! The host runs the firmware's own filter ([`ubk_core::fusion`], default configuration) on
//! the firmware's own conversion of the counts ([`ubk_proto::si::Converter`], with the
//! board's sensor calibration as recorded) at the period the board fused with, so that
//! without a correction it reproduces the board's orientation bits (the firmware's QEMU
//! test checks that). What re-fusion adds is a correction the board
//! did not have: each gyro's scale errors, measured from the recording's own readings
//! ([`ubk_core::fusion::scale`]; the motion must turn each board briskly about each of its
//! axes for a while, e.g. a minute of varied arm swings and turns).
//!
//! The re-fused [`Sample`] of each raw sample takes the place of the board's own in a copy of
//! the capture, so everything downstream (clock sync, timeline, calibration, IK) runs as for
//! any capture. Ports without a raw stream are left as they are, and so are a board's samples
//! that have no raw sample beside them.
//!
//! # Limits
//!
//! - Samples lost on the link were fused by the board but are not in the recording: a gap of
//!   up to [`MAX_BRIDGED_SAMPLES`] is bridged by holding the last gyro reading (the board's
//!   and the host's estimates then differ a little); after a longer gap the filter restarts.
//! - The raw stream has no flag for a failed gyro read (the firmware then sends the zero
//!   count): such a sample is fused as zero rotation, where the board skipped it.
//! - The re-fused filter starts cold at the first recorded sample, while the board's has
//!   been running since it started streaming: until the host's has learned the gyro bias
//!   (at rest, or not at all if the board's calibration already takes it out), the two
//!   differ by the drift of that bias.
//! - The raw counts are the sensors' as read; the board's sensor calibration is applied
//!   from the [`Message::Calibration`]s in the recording (the recorder asks for one when a
//!   recording starts, and a board sends one after each gyro bias capture): each raw sample
//!   with the last one before it; the samples before the first with the first if the board's
//!   hello says it was calibrated, else uncalibrated. A board whose hello announces a calibration that the
//!   recording does not hold is re-fused uncalibrated, which the report says.
//! - A recording without a board's hello (it is asked for when a recording starts) is
//!   converted with the default scales ([`RawScales::default`]), which the report says.
//! - The simulator's boards run the firmware's node (`ubk_sim::board`), so they are
//!   reproduced like real ones: bit for bit when the recording holds their raw stream from
//!   its start.

use std::collections::{HashMap, HashSet};

use crate::capture::{Capture, Chunk};
use ubk_core::fusion::scale::{self, GyroScale, GyroScaleEstimator};
use ubk_core::fusion::{Fusion, FusionConfig};
use ubk_proto::si::sample_period_secs;
use ubk_proto::{
    CalibrationParts, Converter, Decoder, MAX_FRAME_LEN, Message, PackedQuaternion, Quaternion,
    RawSample, RawScales, Sample, SampleFlags, SensorCalibration, encode_frame,
};

/// The longest run of lost samples bridged by holding the last gyro reading (samples).
pub const MAX_BRIDGED_SAMPLES: u32 = 50;

/// Whether re-fusion corrects each gyro's scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScaleCorrection {
    /// The readings as recorded (reproduces the board's orientations).
    None,
    /// Each board's gyro scale estimated from its raw samples in the recording, and applied
    /// where the estimate exists.
    Estimate,
}

/// What re-fusion did on one port.
#[derive(Debug, Clone, PartialEq)]
pub struct PortRefusion {
    /// Port index.
    pub port: usize,
    /// Raw samples in the recording.
    pub raw_samples: usize,
    /// The stream rate the board fused at, from the raw samples' board times.
    pub rate_hz: Option<u16>,
    /// The board's hello (its raw scales) was in the recording; if not, defaults were used.
    pub scales_announced: bool,
    /// The board's sensor calibrations in the recording ([`Message::Calibration`]).
    pub calibrations_recorded: usize,
    /// The board's hello announced calibrated sensors but the recording holds no
    /// calibration: re-fused uncalibrated, so not the board's orientations.
    pub calibration_missing: bool,
    /// Samples missing from the raw stream, bridged by holding the gyro.
    pub bridged_samples: u64,
    /// Longer gaps after which the filter started again.
    pub restarts: u32,
    /// A gyro scale correction was asked for.
    pub scale_asked: bool,
    /// The gyro scale correction applied (`None`: none asked for, or the recording did not
    /// turn the board enough to estimate one).
    pub gyro_scale: Option<GyroScale>,
    /// The board's own orientation samples compared with the re-fused ones (same sequence
    /// number and time), and how many were identical to the bit (only without correction).
    pub compared: usize,
    /// See [`PortRefusion::compared`].
    pub identical: usize,
    /// The largest angle between a compared board sample and its re-fused one, rad, once
    /// the re-fused filter has its first inclination and heading.
    pub max_difference_rad: f64,
}

impl core::fmt::Display for PortRefusion {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        if self.raw_samples == 0 {
            return write!(f, "port {}: no raw stream, left as recorded", self.port);
        }
        write!(
            f,
            "port {}: {} raw samples at {} Hz",
            self.port,
            self.raw_samples,
            self.rate_hz.map_or("?".to_string(), |r| r.to_string())
        )?;
        if !self.scales_announced {
            f.write_str(", no hello recorded (default raw scales)")?;
        }
        if self.calibration_missing {
            f.write_str(
                ", the board's sensor calibration is not in the recording (re-fused uncalibrated)",
            )?;
        }
        if self.bridged_samples > 0 || self.restarts > 0 {
            write!(
                f,
                ", {} lost samples bridged, {} restarts",
                self.bridged_samples, self.restarts
            )?;
        }
        match &self.gyro_scale {
            Some(g) => write!(
                f,
                ", gyro scale corrected by {:+.3} {:+.3} {:+.3} % (x y z)",
                100.0 * g.correction[0],
                100.0 * g.correction[1],
                100.0 * g.correction[2]
            )?,
            None if self.scale_asked => f.write_str(
                ", gyro scale not corrected (the board did not turn enough to measure it)",
            )?,
            None => {}
        }
        if self.compared > 0 {
            write!(
                f,
                ", {} of {} board samples identical (largest difference {:.2}°)",
                self.identical,
                self.compared,
                self.max_difference_rad.to_degrees()
            )?;
        }
        Ok(())
    }
}

/// One raw sample of a port and the chunk it came in.
struct RawInput {
    chunk: usize,
    raw: RawSample,
}

/// What the recording holds for one port.
#[derive(Default)]
struct PortStream {
    raws: Vec<RawInput>,
    /// The board's own orientation samples: chunk index, (seq, board time), orientation.
    board_samples: Vec<(usize, (u8, u32), PackedQuaternion)>,
    scales: Option<RawScales>,
    /// The recorded calibrations, each with the number of raw samples before it.
    calibrations: Vec<(usize, SensorCalibration)>,
    /// A hello announced calibrated sensors.
    calibration_announced: bool,
}

/// Re-fuses every port of `capture` that has a raw stream; returns the new capture and what
/// was done per port (every port of the capture, in order).
pub fn refuse_capture(
    capture: &Capture,
    correction: ScaleCorrection,
) -> (Capture, Vec<PortRefusion>) {
    let streams = read_streams(capture);
    let mut dropped = vec![false; capture.chunks.len()];
    let mut inserted: HashMap<usize, Vec<u8>> = HashMap::new();
    let mut reports = Vec::with_capacity(streams.len());
    for (port, stream) in streams.iter().enumerate() {
        let (report, frames) = refuse_port(port, stream, correction);
        if !frames.is_empty() {
            // The board's samples that have a re-fused one give way to it; any without a raw
            // sample (a stretch recorded without the raw stream) stay.
            let refused: HashSet<(u8, u32)> = stream
                .raws
                .iter()
                .map(|r| (r.raw.seq, r.raw.t_micros))
                .collect();
            for (chunk, key, _) in &stream.board_samples {
                if refused.contains(key) {
                    dropped[*chunk] = true;
                }
            }
            inserted.extend(frames);
        }
        reports.push(report);
    }
    let mut chunks = Vec::with_capacity(capture.chunks.len());
    // Where each original chunk's place is in the new list, so the events keep theirs.
    let mut new_index = Vec::with_capacity(capture.chunks.len() + 1);
    for (i, c) in capture.chunks.iter().enumerate() {
        new_index.push(chunks.len());
        if !dropped[i] {
            chunks.push(c.clone());
        }
        if let Some(bytes) = inserted.remove(&i) {
            chunks.push(Chunk {
                port: c.port,
                arrival_secs: c.arrival_secs,
                bytes,
            });
        }
    }
    new_index.push(chunks.len());
    let events = capture
        .events
        .iter()
        .map(|e| crate::port_event::CaptureEvent {
            before_chunk: new_index
                .get(e.before_chunk)
                .copied()
                .unwrap_or(chunks.len()),
            ..e.clone()
        })
        .collect();
    let refused = Capture {
        chunks,
        events,
        ..capture.clone()
    };
    (refused, reports)
}

/// Decodes every port's frames (one decoder per port, as the live pipeline).
fn read_streams(capture: &Capture) -> Vec<PortStream> {
    let ports = capture
        .ports
        .len()
        .max(capture.chunks.iter().map(|c| c.port + 1).max().unwrap_or(0));
    let mut streams: Vec<PortStream> = (0..ports).map(|_| PortStream::default()).collect();
    let mut decoders: Vec<Decoder> = (0..ports).map(|_| Decoder::new()).collect();
    for (i, chunk) in capture.chunks.iter().enumerate() {
        let (Some(stream), Some(decoder)) =
            (streams.get_mut(chunk.port), decoders.get_mut(chunk.port))
        else {
            continue;
        };
        let mut bytes = chunk.bytes.as_slice();
        while let Some(result) = decoder.feed(&mut bytes) {
            match result {
                Ok(Message::RawSample(raw)) => stream.raws.push(RawInput { chunk: i, raw }),
                Ok(Message::Sample(s)) => {
                    stream
                        .board_samples
                        .push((i, (s.seq, s.t_micros), s.world_from_sensor));
                }
                Ok(Message::Hello(h)) => {
                    stream.scales.get_or_insert(h.scales);
                    stream.calibration_announced |=
                        h.sensors.calibrated() != CalibrationParts::EMPTY;
                }
                Ok(Message::Calibration(c)) => stream.calibrations.push((stream.raws.len(), c)),
                _ => {}
            }
        }
    }
    streams
}

/// The stream rate from the board times of consecutive raw samples (median spacing).
fn stream_rate_hz(raws: &[RawInput]) -> Option<u16> {
    let mut spacings: Vec<u32> = raws
        .windows(2)
        .filter(|w| w[1].raw.seq == w[0].raw.seq.wrapping_add(1))
        .map(|w| w[1].raw.t_micros.wrapping_sub(w[0].raw.t_micros))
        .filter(|d| *d > 0)
        .collect();
    if spacings.is_empty() {
        return None;
    }
    let mid = spacings.len() / 2;
    let (_, median, _) = spacings.select_nth_unstable(mid);
    let rate = (1e6 / f64::from(*median)).round();
    (1.0..=1000.0).contains(&rate).then_some(rate as u16)
}

/// One raw sample in the units the filter takes, each present reading.
struct SiReading {
    gyro_rad_s: [f32; 3],
    accel_m_s2: Option<[f32; 3]>,
    mag_ut: Option<[f32; 3]>,
}

fn to_si(si: &Converter, raw: &RawSample) -> SiReading {
    SiReading {
        gyro_rad_s: si.gyro_rad_s(raw.gyro),
        accel_m_s2: raw.accel_counts().map(|a| si.accel_m_s2(a)),
        mag_ut: raw.mag_counts().map(|m| si.mag_micro_tesla(m)),
    }
}

/// Re-fuses one port: its report and the framed re-fused samples keyed by the chunk index
/// of the raw sample each belongs after.
fn refuse_port(
    port: usize,
    stream: &PortStream,
    correction: ScaleCorrection,
) -> (PortRefusion, HashMap<usize, Vec<u8>>) {
    let mut report = PortRefusion {
        port,
        raw_samples: stream.raws.len(),
        rate_hz: stream_rate_hz(&stream.raws),
        scales_announced: stream.scales.is_some(),
        calibrations_recorded: stream.calibrations.len(),
        calibration_missing: stream.calibration_announced && stream.calibrations.is_empty(),
        bridged_samples: 0,
        restarts: 0,
        scale_asked: correction == ScaleCorrection::Estimate,
        gyro_scale: None,
        compared: 0,
        identical: 0,
        max_difference_rad: 0.0,
    };
    let mut frames = HashMap::new();
    let Some(rate_hz) = report.rate_hz else {
        return (report, frames);
    };
    let period = sample_period_secs(rate_hz);
    let scales = stream.scales.unwrap_or_default();
    let mut calibrations = stream.calibrations.iter().peekable();
    // Before the first recorded calibration the board applied that one if its hello said it
    // was calibrated (the answer to the recorder's read arrives a few samples in), and none
    // if not (a gyro bias capture during the take sends the first one).
    let first = calibrations
        .peek()
        .filter(|_| stream.calibration_announced)
        .map_or(&SensorCalibration::NONE, |(_, c)| c);
    let mut conv = Converter::new(&scales, first);
    let readings: Vec<SiReading> = stream
        .raws
        .iter()
        .enumerate()
        .map(|(i, r)| {
            while let Some((_, c)) = calibrations.next_if(|(before, _)| *before <= i) {
                conv = Converter::new(&scales, c);
            }
            to_si(&conv, &r.raw)
        })
        .collect();

    if correction == ScaleCorrection::Estimate {
        report.gyro_scale = estimate_scale(&readings, period);
    }
    let correction = report.gyro_scale.map(|g| g.correction);
    let has_mag = readings.iter().any(|r| r.mag_ut.is_some());
    let mut board_by_key: HashMap<(u8, u32), PackedQuaternion> = HashMap::new();
    for (_, key, q) in &stream.board_samples {
        board_by_key.entry(*key).or_insert(*q);
    }

    let Ok(mut fusion) = Fusion::new(FusionConfig::DEFAULT, period) else {
        return (report, frames);
    };
    let period_us = 1e6 / f64::from(rate_hz);
    let mut previous: Option<(&RawSample, [f32; 3])> = None;
    let mut buf = [0u8; MAX_FRAME_LEN];
    for (input, reading) in stream.raws.iter().zip(&readings) {
        let gyro = match &correction {
            Some(k) => scale::apply_scale(reading.gyro_rad_s, k),
            None => reading.gyro_rad_s,
        };
        if let Some((prev, gyro_prev)) = previous {
            let missing = missing_samples(prev, &input.raw, period_us);
            if missing > MAX_BRIDGED_SAMPLES {
                if let Ok(f) = Fusion::new(FusionConfig::DEFAULT, period) {
                    fusion = f;
                }
                report.restarts += 1;
            } else {
                for _ in 0..missing {
                    let _ = fusion.update_gyro(gyro_prev);
                }
                report.bridged_samples += u64::from(missing);
            }
        }
        previous = Some((&input.raw, gyro));
        // The firmware's order: the IMU update (gyro alone without an accelerometer
        // reading), then the magnetometer.
        let imu = match reading.accel_m_s2 {
            Some(a) => fusion.update_imu(gyro, a),
            None => fusion.update_gyro(gyro),
        };
        if imu.is_ok()
            && let Some(m) = reading.mag_ut
        {
            let _ = fusion.update_mag(m);
        }
        let q = fusion.world_from_sensor();
        let Ok(packed) = Quaternion::from_wxyz([q.w, q.x, q.y, q.z]).pack() else {
            continue;
        };
        let flags = fusion.flags();
        let sample = Sample {
            seq: input.raw.seq,
            t_micros: input.raw.t_micros,
            world_from_sensor: packed,
            flags: SampleFlags::EMPTY
                .with(SampleFlags::REST, flags.rest)
                .with(SampleFlags::MAG_DISTURBED, flags.mag_disturbed)
                .with(SampleFlags::BIAS_CONVERGED, flags.bias_converged),
        };
        if correction.is_none()
            && let Some(board) = board_by_key.get(&(input.raw.seq, input.raw.t_micros))
        {
            report.compared += 1;
            if *board == packed {
                report.identical += 1;
            } else if flags.initialized && (flags.heading_initialized || !has_mag) {
                // Before its first accelerometer window and magnetometer sample the re-fused
                // filter has no inclination or heading yet, which says nothing about
                // agreement.
                let angle = angle_between_rad(board, &packed);
                report.max_difference_rad = report.max_difference_rad.max(angle);
            }
        }
        if let Ok(n) = encode_frame(&Message::Sample(sample), &mut buf) {
            frames.insert(input.chunk, buf[..n].to_vec());
        }
    }
    (report, frames)
}

/// The rotation angle between two packed orientations (degrees).
fn angle_between_rad(a: &PackedQuaternion, b: &PackedQuaternion) -> f64 {
    let (a, b) = (a.unpack().to_wxyz(), b.unpack().to_wxyz());
    let dot: f64 = a
        .iter()
        .zip(&b)
        .map(|(x, y)| f64::from(*x) * f64::from(*y))
        .sum();
    2.0 * dot.abs().min(1.0).acos()
}

/// Samples the board took between `prev` and `next` that the recording lacks. The sequence
/// number counts them (modulo 256); the board clock only decides when more than a whole
/// wrap is missing, because the host may set that clock mid-stream (`SetTime`).
fn missing_samples(prev: &RawSample, next: &RawSample, period_us: f64) -> u32 {
    let by_seq = u32::from(next.seq.wrapping_sub(prev.seq).wrapping_sub(1));
    let elapsed = f64::from(next.t_micros.wrapping_sub(prev.t_micros));
    let by_time = (elapsed / period_us).round() - 1.0;
    if by_seq > 0 && by_time > 255.5 {
        // Longer than a wrap of the counter (or a clock step with a loss): a long gap.
        u32::MAX
    } else {
        by_seq
    }
}

/// The gyro scale correction of one board from its readings, if they turn enough.
fn estimate_scale(readings: &[SiReading], period: f32) -> Option<GyroScale> {
    let mut estimator = GyroScaleEstimator::new(FusionConfig::DEFAULT, period).ok()?;
    for r in readings {
        if let Some(a) = r.accel_m_s2 {
            estimator.push(r.gyro_rad_s, a);
        }
    }
    estimator.estimate()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};
    use ubk_proto::{BoardId, FirmwareVersion, Hello, Name, Sensors, Streams};

    const RATE_HZ: u16 = 200;
    /// A finer gyro than the LPY5150AL (100 µrad/s per count), so that the scale test is not
    /// limited by quantisation; the conversion is the same code.
    const SCALES: RawScales = RawScales {
        accel_ug_per_lsb: 3900,
        gyro_urad_s_per_lsb: 100,
        gyro_zero_counts: 32_768,
        mag_counts_per_gauss: 1300,
    };

    fn frame(m: &Message) -> Vec<u8> {
        let mut buf = [0u8; MAX_FRAME_LEN];
        match encode_frame(m, &mut buf) {
            Ok(n) => buf[..n].to_vec(),
            Err(e) => panic!("{e:?}"),
        }
    }

    fn hello() -> Message {
        hello_with(Sensors::ACCEL | Sensors::GYRO | Sensors::MAG)
    }

    fn hello_with(sensors: Sensors) -> Message {
        Message::Hello(Hello {
            protocol_version: ubk_proto::PROTOCOL_VERSION,
            firmware: FirmwareVersion::default(),
            board_id: BoardId::default(),
            sensors,
            rate_hz: RATE_HZ,
            max_rate_hz: 1000,
            streams: Streams::ORIENTATION | Streams::RAW,
            scales: SCALES,
            name: Name::default(),
        })
    }

    /// `secs` of sustained turning through changing axes as a board would stream it: the
    /// board's own samples (fused as the firmware fuses) and raw samples, port 0; the gyro
    /// reads `1 / (1 + correction)` of the truth. Port 1 streams orientations only.
    fn board_capture(secs: f64, correction: [f64; 3], drop: &[usize]) -> Capture {
        board_capture_calibrated(secs, correction, drop, &SensorCalibration::NONE)
    }

    /// As [`board_capture`], the board fusing with `calibration` applied (not recorded).
    fn board_capture_calibrated(
        secs: f64,
        correction: [f64; 3],
        drop: &[usize],
        calibration: &SensorCalibration,
    ) -> Capture {
        let dt = 1.0 / f64::from(RATE_HZ);
        let si = Converter::new(&SCALES, calibration);
        let Ok(mut fusion) = Fusion::new(FusionConfig::DEFAULT, sample_period_secs(RATE_HZ)) else {
            panic!("default config rejected");
        };
        let omega = |t: f64| {
            Vector3::new(
                1.0 + 1.5 * (1.1 * t).sin(),
                -0.7 + 1.2 * (0.7 * t + 0.5).cos(),
                0.8 + 1.4 * (0.9 * t + 1.0).sin(),
            )
        };
        let field = Vector3::new(0.0, 0.2, -0.45);
        let mut world_from_sensor = UnitQuaternion::<f64>::identity();
        let mut chunks = vec![Chunk {
            port: 0,
            arrival_secs: 0.0,
            bytes: frame(&hello()),
        }];
        let n = (secs * f64::from(RATE_HZ)) as usize;
        for k in 0..n {
            let t = k as f64 * dt;
            let w = omega(t + 0.5 * dt);
            world_from_sensor *= UnitQuaternion::from_scaled_axis(w * dt);
            let inv = world_from_sensor.inverse();
            let a = inv * Vector3::new(0.0, 0.0, 9.806_65);
            let accel_lsb = 3900e-6 * 9.806_65;
            let accel = [0, 1, 2].map(|j| (a[j] / accel_lsb).round() as i16);
            let gyro = [0, 1, 2]
                .map(|j| (32_768.0 + w[j] / (1.0 + correction[j]) / 100e-6).round() as u16);
            let mag = if k % 4 == 0 {
                let m = inv * field;
                [0, 1, 2].map(|j| (m[j] * 1300.0).round() as i16)
            } else {
                RawSample::MAG_NONE
            };
            let raw = RawSample {
                seq: k as u8,
                t_micros: (k as u64 * 5000) as u32,
                accel,
                gyro,
                mag,
            };
            let _ = fusion.update_imu(si.gyro_rad_s(gyro), si.accel_m_s2(accel));
            if let Some(m) = raw.mag_counts() {
                let _ = fusion.update_mag(si.mag_micro_tesla(m));
            }
            let q = fusion.world_from_sensor();
            let Ok(packed) = Quaternion::from_wxyz([q.w, q.x, q.y, q.z]).pack() else {
                panic!("not a unit quaternion");
            };
            if drop.contains(&k) {
                continue;
            }
            let sample = Sample {
                seq: raw.seq,
                t_micros: raw.t_micros,
                world_from_sensor: packed,
                flags: SampleFlags::EMPTY,
            };
            for (port, m) in [
                (0, Message::Sample(sample)),
                (0, Message::RawSample(raw)),
                (1, Message::Sample(sample)),
            ] {
                chunks.push(Chunk {
                    port,
                    arrival_secs: t + 0.01,
                    bytes: frame(&m),
                });
            }
        }
        Capture {
            ports: vec!["a".into(), "b".into()],
            chunks,
            ..Capture::default()
        }
    }

    fn samples_of(capture: &Capture, port: usize) -> Vec<(usize, Sample)> {
        let mut decoder = Decoder::new();
        let mut out = Vec::new();
        for (i, c) in capture.chunks.iter().enumerate() {
            if c.port != port {
                continue;
            }
            let mut bytes = c.bytes.as_slice();
            while let Some(r) = decoder.feed(&mut bytes) {
                if let Ok(Message::Sample(s)) = r {
                    out.push((i, s));
                }
            }
        }
        out
    }

    #[test]
    fn without_correction_the_board_samples_are_reproduced_and_replaced() {
        let capture = board_capture(20.0, [0.0; 3], &[]);
        let (refused, reports) = refuse_capture(&capture, ScaleCorrection::None);
        let r = &reports[0];
        assert_eq!(r.raw_samples, 4000);
        assert_eq!(r.rate_hz, Some(RATE_HZ));
        assert!(r.scales_announced);
        assert_eq!((r.compared, r.identical), (4000, 4000), "{r}");
        assert_eq!((r.bridged_samples, r.restarts), (0, 0));
        // Port 0's samples are the re-fused ones, each right after its raw sample; port 1
        // (no raw stream) is untouched.
        let before = samples_of(&capture, 0);
        let after = samples_of(&refused, 0);
        assert_eq!(after.len(), before.len());
        for ((_, a), (_, b)) in after.iter().zip(&before) {
            assert_eq!(a.world_from_sensor, b.world_from_sensor);
            assert_eq!((a.seq, a.t_micros), (b.seq, b.t_micros));
        }
        assert_eq!(reports[1].raw_samples, 0);
        assert_eq!(samples_of(&refused, 1), samples_of(&capture, 1));
        assert_eq!(refused.chunks.len(), capture.chunks.len());
    }

    fn calibration() -> SensorCalibration {
        SensorCalibration {
            parts: CalibrationParts::ALL,
            gyro_zero_q8: [900, -1300, 77],
            accel_offset_q4: [50, -30, 120],
            accel_scale_q14: [300, -200, 100],
            mag_offset_q4: [400, -250, 90],
            mag_soft_iron_q14: [1500, -900, 600, 300, -200, 100],
        }
    }

    #[test]
    fn the_recorded_board_calibration_is_applied_and_its_absence_reported() {
        let mut capture = board_capture_calibrated(5.0, [0.0; 3], &[], &calibration());
        // The recorder's read arrives a little after the recording started.
        let announced = Sensors::ACCEL | Sensors::GYRO | Sensors::MAG;
        let announced = announced.with_calibrated(CalibrationParts::ALL);
        capture.chunks[0].bytes = frame(&hello_with(announced));
        let mut without = capture.clone();
        capture.chunks.insert(
            31,
            Chunk {
                port: 0,
                arrival_secs: 0.1,
                bytes: frame(&Message::Calibration(calibration())),
            },
        );
        let (_, reports) = refuse_capture(&capture, ScaleCorrection::None);
        let r = &reports[0];
        assert_eq!((r.compared, r.identical), (1000, 1000), "{r}");
        assert_eq!((r.calibrations_recorded, r.calibration_missing), (1, false));

        // Without it: uncalibrated, said so, and not the board's.
        let (_, reports) = refuse_capture(&without, ScaleCorrection::None);
        let r = &reports[0];
        assert!(r.calibration_missing);
        assert!(r.identical < 1000, "{r}");
        assert!(
            r.to_string()
                .contains("calibration is not in the recording")
        );

        // A calibration recorded that the board did not apply is not the board's either.
        without.chunks.push(Chunk {
            port: 0,
            arrival_secs: 9.0,
            bytes: frame(&Message::Calibration(SensorCalibration::NONE)),
        });
        let (_, reports) = refuse_capture(&without, ScaleCorrection::None);
        assert!(reports[0].identical < 1000);
        assert!(!reports[0].calibration_missing);
    }

    #[test]
    fn lost_samples_are_bridged_and_a_long_gap_restarts_the_filter() {
        let mut drop: Vec<usize> = vec![100, 101, 102];
        drop.extend(2000..2000 + 60);
        let capture = board_capture(20.0, [0.0; 3], &drop);
        let (_, reports) = refuse_capture(&capture, ScaleCorrection::None);
        let r = &reports[0];
        assert_eq!(r.raw_samples, 4000 - drop.len());
        assert_eq!((r.bridged_samples, r.restarts), (3, 1), "{r}");
        // Until the first gap the samples are the board's.
        assert!(r.identical >= 100, "{r}");
    }

    #[test]
    fn board_samples_without_a_raw_sample_are_kept() {
        let mut capture = board_capture(20.0, [0.0; 3], &[]);
        // After the hello, each sample k is three chunks: port 0's sample, its raw sample,
        // port 1's sample. Take out the raw samples of 1000..1100.
        let raw_chunk = |k: usize| 1 + 3 * k + 1;
        let gone: HashSet<usize> = (1000..1100).map(raw_chunk).collect();
        capture.chunks = capture
            .chunks
            .into_iter()
            .enumerate()
            .filter(|(i, _)| !gone.contains(i))
            .map(|(_, c)| c)
            .collect();
        let (refused, reports) = refuse_capture(&capture, ScaleCorrection::None);
        assert_eq!(reports[0].raw_samples, 3900);
        assert_eq!(reports[0].restarts, 1);
        let after = samples_of(&refused, 0);
        assert_eq!(after.len(), 4000);
        let before = samples_of(&capture, 0);
        for k in 1000..1100 {
            assert_eq!(after[k].1, before[k].1, "sample {k} is the board's");
        }
    }

    #[test]
    fn gyro_scale_errors_are_measured_from_the_recording_and_corrected() {
        let truth = [0.004, -0.003, 0.002];
        let capture = board_capture(120.0, truth, &[]);
        let (refused, reports) = refuse_capture(&capture, ScaleCorrection::Estimate);
        let Some(scale) = reports[0].gyro_scale else {
            panic!("no estimate: {}", reports[0]);
        };
        for (got, want) in scale.correction.iter().zip(truth) {
            assert!((got - want).abs() < 3e-4, "{:?}", scale.correction);
        }
        // Nothing is compared with the board once the readings are corrected.
        assert_eq!(reports[0].compared, 0);
        assert_eq!(samples_of(&refused, 0).len(), 24_000);
    }

    #[test]
    fn garbage_frames_and_a_capture_without_raw_stream_are_left_alone() {
        let mut capture = board_capture(1.0, [0.0; 3], &[]);
        capture.chunks.retain(|c| c.port == 1);
        capture.chunks.push(Chunk {
            port: 1,
            arrival_secs: 2.0,
            bytes: vec![0x11, 0x22, 0x00],
        });
        capture.chunks.push(Chunk {
            port: 7,
            arrival_secs: 2.0,
            bytes: vec![0x00],
        });
        let (refused, reports) = refuse_capture(&capture, ScaleCorrection::Estimate);
        assert_eq!(refused, capture);
        assert!(
            reports
                .iter()
                .all(|r| r.raw_samples == 0 && r.rate_hz.is_none())
        );
        assert_eq!(reports.len(), 8);
    }

    /// A simulated board (the firmware's node on the simulator's sensors and clock),
    /// recorded from its first streamed sample: re-fused without correction, every one of
    /// its orientations comes back to the bit, over 40 s of motion with magnetometer
    /// readings (and a magnetic disturbance), after a gyro-bias capture at rest.
    #[test]
    fn a_simulated_board_is_reproduced_bit_for_bit() {
        use ubk_core::model::{BodyModel, Segment};
        use ubk_core::types::Vec3;
        use ubk_proto::{Action, Command, msg_type};
        use ubk_sim::board::{BoardConfig, MagDisturbance, SENSOR_PERIOD_SECS, VirtualBoard};
        use ubk_sim::clock::BoardClock;
        use ubk_sim::link::LinkFaultConfig;
        use ubk_sim::motion::{Motion, MotionScript};
        use ubk_sim::sensors::ErrorLevel;
        use ubk_sim::subject::{Subject, nominal_placements};

        let Ok(model) = BodyModel::from_height(1.75) else {
            panic!("body model");
        };
        let subject = Subject::new(
            model,
            nominal_placements(&model),
            Motion::new(MotionScript::ForearmRaise),
        );
        let Some(mut board) = VirtualBoard::new(BoardConfig {
            index: 0,
            segment: Segment::ForearmR,
            errors: ErrorLevel::Realistic,
            clock: BoardClock {
                offset_secs: 1.3,
                drift_ppm: 20.0,
            },
            link: LinkFaultConfig::PERFECT,
            disturbances: vec![MagDisturbance {
                start_secs: 20.0,
                duration_secs: 2.0,
                field_in_world_gauss: Vec3::new(0.08, -0.05, 0.03),
            }],
            seed: 5,
            autostart: false,
            fusion: FusionConfig::DEFAULT,
            per_sensor_errors: None,
        }) else {
            panic!("virtual board");
        };
        let send = |board: &mut VirtualBoard, id: u8, action: Action, now_secs: f64| {
            board.receive(&frame(&Message::Command(Command { id, action })), now_secs);
        };
        board.announce(0.0);
        send(
            &mut board,
            1,
            Action::StartStreaming {
                rate_hz: RATE_HZ,
                streams: Streams::ORIENTATION | Streams::RAW | Streams::STATUS,
            },
            0.0,
        );
        let duration = subject.motion().duration_secs();
        let n = 8000;
        for i in 0..n {
            let t = i as f64 * SENSOR_PERIOD_SECS;
            if i == 100 {
                // Inside the script's first seconds at rest.
                send(
                    &mut board,
                    2,
                    Action::CalibrateGyroBias { duration_ms: 1500 },
                    t,
                );
            }
            board.tick(&subject.truth_at(t % duration).imu[Segment::ForearmR], t);
        }
        let mut due = Vec::new();
        board.take_due(f64::INFINITY, &mut due);
        let capture = Capture {
            ports: vec!["sim".into()],
            chunks: due
                .into_iter()
                .map(|o| Chunk {
                    port: 0,
                    arrival_secs: o.at_secs,
                    bytes: o.bytes,
                })
                .collect(),
            ..Capture::default()
        };

        // What the recording holds: the capture acknowledged, magnetometer readings.
        let mut decoder = Decoder::new();
        let (mut bias_acked, mut mag_readings) = (false, 0);
        for c in &capture.chunks {
            let mut bytes = c.bytes.as_slice();
            while let Some(m) = decoder.feed(&mut bytes) {
                match m {
                    Ok(Message::Ack(a)) => {
                        bias_acked |= a.command_type == msg_type::CALIBRATE_GYRO_BIAS;
                    }
                    Ok(Message::RawSample(r)) => {
                        mag_readings += usize::from(r.mag_counts().is_some())
                    }
                    _ => {}
                }
            }
        }
        assert!(bias_acked);
        assert_eq!(mag_readings, n / 4);
        assert!(board.gyro_offset_rad_s() != Vec3::zeros());

        let (_, reports) = refuse_capture(&capture, ScaleCorrection::None);
        let r = &reports[0];
        assert_eq!(r.raw_samples, n, "{r}");
        assert_eq!((r.compared, r.identical), (n, n), "{r}");
        assert_eq!(r.max_difference_rad, 0.0, "{r}");
    }
}
