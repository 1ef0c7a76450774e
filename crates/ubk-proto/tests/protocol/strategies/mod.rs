//! proptest strategies for every message, shared by the integration tests.
#![allow(dead_code, clippy::unwrap_used)]

use proptest::prelude::*;
use ubk_proto::*;

pub fn name() -> impl Strategy<Value = Name> {
    "[a-zA-Z0-9 _é-]{0,8}".prop_map(|s| Name::new(&s).unwrap())
}

pub fn packed() -> impl Strategy<Value = PackedQuaternion> {
    any::<u64>().prop_map(PackedQuaternion::from_bits)
}

pub fn hello() -> impl Strategy<Value = Hello> {
    (
        (
            any::<u16>(),
            any::<[u8; 3]>(),
            any::<[u8; 12]>(),
            any::<u8>(),
        ),
        (any::<u16>(), any::<u16>(), any::<u8>()),
        (any::<u16>(), any::<u32>(), any::<u16>(), any::<u16>()),
        name(),
    )
        .prop_map(
            |((pv, fw, id, sensors), (rate, max, streams), (a, g, z, m), name)| Hello {
                protocol_version: pv,
                firmware: FirmwareVersion {
                    major: fw[0],
                    minor: fw[1],
                    patch: fw[2],
                },
                board_id: BoardId(id),
                sensors: Sensors(sensors),
                rate_hz: rate,
                max_rate_hz: max,
                streams: Streams(streams),
                scales: RawScales {
                    accel_ug_per_lsb: a,
                    gyro_urad_s_per_lsb: g,
                    gyro_zero_counts: z,
                    mag_counts_per_gauss: m,
                },
                name,
            },
        )
}

pub fn sample() -> impl Strategy<Value = Sample> {
    (any::<u8>(), any::<u32>(), packed(), 0u8..16).prop_map(|(seq, t, q, flags)| Sample {
        seq,
        t_micros: t,
        world_from_sensor: q,
        flags: SampleFlags(flags),
    })
}

pub fn raw_sample() -> impl Strategy<Value = RawSample> {
    (
        any::<u8>(),
        any::<u32>(),
        any::<[i16; 3]>(),
        any::<[u16; 3]>(),
        any::<[i16; 3]>(),
    )
        .prop_map(|(seq, t, accel, gyro, mag)| RawSample {
            seq,
            t_micros: t,
            accel,
            gyro,
            mag,
        })
}

pub fn status() -> impl Strategy<Value = Status> {
    (any::<u32>(), any::<u16>(), any::<i16>(), any::<[u16; 4]>()).prop_map(|(t, b, temp, c)| {
        Status {
            t_micros: t,
            battery_mv: b,
            temperature_centi_c: temp,
            bus_errors: c[0],
            overruns: c[1],
            dropped_samples: c[2],
            rx_errors: c[3],
        }
    })
}

/// Any calibration bytes: the wire carries whatever a board or host sends (boards check it).
pub fn calibration() -> impl Strategy<Value = SensorCalibration> {
    any::<[u8; calibration::SENSOR_CALIBRATION_LEN]>()
        .prop_map(|bytes| SensorCalibration::from_bytes(&bytes))
}

pub fn action() -> impl Strategy<Value = Action> {
    prop_oneof![
        (any::<u16>(), any::<u8>()).prop_map(|(rate_hz, s)| Action::StartStreaming {
            rate_hz,
            streams: Streams(s)
        }),
        Just(Action::StopStreaming),
        any::<u16>().prop_map(|duration_ms| Action::Identify { duration_ms }),
        name().prop_map(Action::SetName),
        any::<u16>().prop_map(|duration_ms| Action::CalibrateGyroBias { duration_ms }),
        any::<u32>().prop_map(|t_micros| Action::SetTime { t_micros }),
        Just(Action::GetInfo),
        Just(Action::Reboot),
        Just(Action::ReadCalibration),
        calibration().prop_map(Action::WriteCalibration),
        Just(Action::ClearCalibration),
        any::<u16>().prop_map(|duration_ms| Action::StartCalibrationMotion { duration_ms }),
    ]
}

pub fn message() -> impl Strategy<Value = Message> {
    prop_oneof![
        hello().prop_map(Message::Hello),
        sample().prop_map(Message::Sample),
        raw_sample().prop_map(Message::RawSample),
        status().prop_map(Message::Status),
        (any::<u8>(), any::<u8>(), any::<u32>()).prop_map(|(id, ty, t)| Message::Ack(Ack {
            command_id: id,
            command_type: ty,
            t_micros: t
        })),
        (any::<u8>(), any::<u8>(), any::<u8>()).prop_map(|(id, ty, r)| Message::Nack(Nack {
            command_id: id,
            command_type: ty,
            reason: NackReason::from_code(r)
        })),
        calibration().prop_map(Message::Calibration),
        (any::<u8>(), action()).prop_map(|(id, action)| Message::Command(Command { id, action })),
    ]
}

/// Encodes `messages` back to back into one stream, returning the stream and each frame's
/// byte range.
pub fn stream(messages: &[Message]) -> (Vec<u8>, Vec<core::ops::Range<usize>>) {
    let mut out = Vec::new();
    let mut ranges = Vec::new();
    let mut buf = [0u8; MAX_FRAME_LEN];
    for m in messages {
        let n = encode_frame(m, &mut buf).unwrap();
        ranges.push(out.len()..out.len() + n);
        out.extend_from_slice(&buf[..n]);
    }
    (out, ranges)
}

/// Decodes `bytes` split at the given chunk sizes (cycled), returning the messages.
pub fn decode_chunked(decoder: &mut Decoder, bytes: &[u8], chunks: &[usize]) -> Vec<Message> {
    let mut out = Vec::new();
    let mut rest = bytes;
    let mut i = 0;
    while !rest.is_empty() {
        let size = chunks
            .get(i % chunks.len().max(1))
            .copied()
            .unwrap_or(1)
            .clamp(1, rest.len());
        let (mut chunk, tail) = rest.split_at(size);
        rest = tail;
        i += 1;
        while let Some(result) = decoder.feed(&mut chunk) {
            if let Ok(m) = result {
                out.push(m);
            }
        }
    }
    out
}
