//! Golden byte vectors: the exact wire bytes of one message of every type.
//!
//! These pin the format. An independent encoder written from PROTOCOL.md alone
//! (`tools/second_impl.py`) must reproduce them: see `second_implementation_agrees`. If one of
//! these fails, the wire format changed: bump `PROTOCOL_VERSION` and update PROTOCOL.md.

#![allow(clippy::unwrap_used)] // tests may unwrap

use ubk_proto::*;

fn name(s: &str) -> Name {
    Name::new(s).unwrap()
}

/// The calibration of the calibration vectors: every part valid.
fn calibration() -> SensorCalibration {
    SensorCalibration {
        parts: CalibrationParts::ALL,
        gyro_zero_q8: [128, -64, 0],
        accel_offset_q4: [16, -32, 0],
        accel_scale_q14: [164, -82, 0],
        mag_offset_q4: [1600, -640, 4800],
        mag_soft_iron_q14: [1638, -819, 0, 82, -41, 0],
    }
}

fn vectors() -> Vec<(&'static str, Message, &'static str)> {
    vec![
        (
            "sample identity",
            Message::Sample(Sample {
                seq: 7,
                t_micros: 1_000_000,
                world_from_sensor: PackedQuaternion::IDENTITY,
                flags: SampleFlags::REST | SampleFlags::BIAS_CONVERGED,
            }),
            "06 02 07 40 42 0f 01 01 01 01 01 04 50 3d c3 00",
        ),
        (
            "sample 90 deg about z",
            Message::Sample(Sample {
                seq: 255,
                t_micros: 0xFFFF_FFF0,
                world_from_sensor: Quaternion::from_wxyz([
                    core::f32::consts::FRAC_1_SQRT_2,
                    0.0,
                    0.0,
                    core::f32::consts::FRAC_1_SQRT_2,
                ])
                .pack()
                .unwrap(),
                flags: SampleFlags::MAG_DISTURBED,
            }),
            "07 02 ff f0 ff ff ff 01 01 06 f0 ff 21 40 69 00",
        ),
        (
            "hello",
            Message::Hello(Hello {
                protocol_version: PROTOCOL_VERSION,
                firmware: FirmwareVersion {
                    major: 0,
                    minor: 1,
                    patch: 2,
                },
                board_id: BoardId([
                    0x10, 0x20, 0x30, 0x40, 0x50, 0x60, 0x70, 0x80, 0x90, 0xA0, 0xB0, 0xC0,
                ]),
                sensors: Sensors::ACCEL | Sensors::GYRO | Sensors::MAG | Sensors::GYRO_CALIBRATED,
                rate_hz: 0,
                max_rate_hz: 400,
                streams: Streams::EMPTY,
                scales: RawScales::default(),
                name: name("forearm-L"),
            }),
            "03 01 02 01 10 01 02 10 20 30 40 50 60 70 80 90 a0 b0 c0 17 01 03 90 01 05 3c 0f 04 52 01 0e f6 05 14 05 66 6f 72 65 61 72 6d 2d 4c 01 01 01 01 01 01 03 76 86 00",
        ),
        (
            "raw sample",
            Message::RawSample(RawSample {
                seq: 8,
                t_micros: 1_005_000,
                accel: [-12, 3, 256],
                gyro: [1526, 1530, 1400],
                mag: [-300, 120, 0],
            }),
            "06 03 08 c8 55 0f 04 f4 ff 03 01 0b 01 f6 05 fa 05 78 05 d4 fe 78 01 01 03 a3 a2 00",
        ),
        (
            "status",
            Message::Status(Status {
                t_micros: 60_000_000,
                battery_mv: 3700,
                temperature_centi_c: -550,
                bus_errors: 1,
                overruns: 0,
                dropped_samples: 2,
                rx_errors: 3,
            }),
            "02 04 09 87 93 03 74 0e da fd 01 01 01 02 02 02 03 03 bb 82 00",
        ),
        (
            "ack",
            Message::Ack(Ack {
                command_id: 42,
                command_type: msg_type::SET_TIME,
                t_micros: 123_456,
            }),
            "07 05 2a 86 40 e2 01 03 ca 47 00",
        ),
        (
            "nack",
            Message::Nack(Nack {
                command_id: 43,
                command_type: msg_type::CALIBRATE_GYRO_BIAS,
                reason: NackReason::NotAtRest,
            }),
            "07 06 2b 85 05 a6 61 00",
        ),
        (
            "start streaming",
            Message::Command(Command {
                id: 1,
                action: Action::StartStreaming {
                    rate_hz: 200,
                    streams: Streams::ORIENTATION | Streams::RAW,
                },
            }),
            "04 81 01 c8 04 03 0c 50 00",
        ),
        (
            "stop streaming",
            Message::Command(Command {
                id: 2,
                action: Action::StopStreaming,
            }),
            "05 82 02 b7 40 00",
        ),
        (
            "identify",
            Message::Command(Command {
                id: 3,
                action: Action::Identify { duration_ms: 3000 },
            }),
            "07 83 03 b8 0b bb bd 00",
        ),
        (
            "set name",
            Message::Command(Command {
                id: 4,
                action: Action::SetName(name("hand-R")),
            }),
            "09 84 04 68 61 6e 64 2d 52 01 01 01 01 01 01 01 01 01 03 58 3d 00",
        ),
        (
            "calibrate gyro bias",
            Message::Command(Command {
                id: 5,
                action: Action::CalibrateGyroBias { duration_ms: 2000 },
            }),
            "07 85 05 d0 07 8d 6b 00",
        ),
        (
            "set time",
            Message::Command(Command {
                id: 6,
                action: Action::SetTime {
                    t_micros: 0x0102_0304,
                },
            }),
            "09 86 06 04 03 02 01 b6 7f 00",
        ),
        (
            "get info",
            Message::Command(Command {
                id: 7,
                action: Action::GetInfo,
            }),
            "05 87 07 e7 ef 00",
        ),
        (
            "reboot",
            Message::Command(Command {
                id: 0,
                action: Action::Reboot,
            }),
            "02 88 03 3e 8f 00",
        ),
        (
            "calibration",
            Message::Calibration(calibration()),
            "04 07 07 80 03 c0 ff 01 02 10 03 e0 ff 01 02 a4 03 ae ff 01 0b 40 06 80 fd c0 12 66 06 cd fc 01 02 52 03 d7 ff 01 03 1d 59 00",
        ),
        (
            "read calibration",
            Message::Command(Command {
                id: 8,
                action: Action::ReadCalibration,
            }),
            "05 89 08 07 3d 00",
        ),
        (
            "write calibration",
            Message::Command(Command {
                id: 9,
                action: Action::WriteCalibration(calibration()),
            }),
            "05 8a 09 07 80 03 c0 ff 01 02 10 03 e0 ff 01 02 a4 03 ae ff 01 0b 40 06 80 fd c0 12 66 06 cd fc 01 02 52 03 d7 ff 01 03 18 d1 00",
        ),
        (
            "clear calibration",
            Message::Command(Command {
                id: 10,
                action: Action::ClearCalibration,
            }),
            "05 8b 0a 27 7b 00",
        ),
        (
            "start calibration motion",
            Message::Command(Command {
                id: 11,
                action: Action::StartCalibrationMotion {
                    duration_ms: 20_000,
                },
            }),
            "07 8c 0b 20 4e d7 49 00",
        ),
    ]
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn golden_vectors() {
    let mut failures = Vec::new();
    for (label, message, expected) in vectors() {
        let mut buf = [0u8; MAX_FRAME_LEN];
        let n = encode_frame(&message, &mut buf).unwrap();
        let got = hex(&buf[..n]);
        if got != expected {
            failures.push(format!("{label}: {got}"));
        }
        // And back.
        let mut decoder = Decoder::new();
        let mut input = &buf[..n];
        let decoded = decoder.feed(&mut input).unwrap().unwrap();
        assert_eq!(decoded, message, "{label}");
        assert_eq!(n, frame_len(&message), "{label}");
    }
    assert!(
        failures.is_empty(),
        "golden vectors differ:\n{}",
        failures.join("\n")
    );
}

/// The independent Python encoder (written from PROTOCOL.md alone) must produce the same
/// bytes. Skipped, with a note, where `python3` is not installed, unless
/// `UBK_REQUIRE_SHARED=1` (the test command sets it: there the second implementation must
/// run).
#[test]
fn second_implementation_agrees() {
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tools/second_impl.py");
    let output = match std::process::Command::new("python3").arg(script).output() {
        Ok(output) if output.status.success() => output,
        Ok(output) => panic!(
            "second_impl.py failed: {}",
            String::from_utf8_lossy(&output.stderr)
        ),
        Err(e) => {
            let line = format!("second_impl.py: python3 not available ({e})");
            assert!(
                std::env::var_os("UBK_REQUIRE_SHARED").is_none_or(|v| v != "1"),
                "{line}; UBK_REQUIRE_SHARED=1 asks for every test to run (install python3)"
            );
            eprintln!("skipped: {line}");
            return;
        }
    };
    let text = String::from_utf8(output.stdout).unwrap();
    let theirs: Vec<(&str, &str)> = text.lines().filter_map(|l| l.split_once(": ")).collect();
    let ours = vectors();
    assert_eq!(theirs.len(), ours.len());
    for ((label, hex), (our_label, _, our_hex)) in theirs.iter().zip(&ours) {
        assert_eq!(label, our_label);
        assert_eq!(hex, our_hex, "{label}");
    }
}

/// The message of the golden vector `label`, decoded from its bytes (not from the value the
/// vector was encoded from).
fn golden_message(label: &str) -> Message {
    let (_, _, frame) = vectors().into_iter().find(|v| v.0 == label).unwrap();
    let bytes: Vec<u8> = frame
        .split(' ')
        .map(|b| u8::from_str_radix(b, 16).unwrap())
        .collect();
    let mut input = bytes.as_slice();
    Decoder::new().feed(&mut input).unwrap().unwrap()
}

/// An ack for command `id` of type `R`, for the replies whose golden vector is not an ack.
fn ack_for<R: request::Request>(id: u8) -> Message {
    Message::Ack(Ack {
        command_id: id,
        command_type: R::MSG_TYPE,
        t_micros: 5,
    })
}

#[test]
fn typed_replies_decode_from_the_golden_frames() {
    use request::{BoardTime, CalibrateGyroBias, Exchange, GetInfo, ReadCalibration, SetTime};

    // The golden ack answers SetTime id 42: its reply is the board's clock.
    let mut set_time = Exchange::<SetTime>::new(42);
    assert_eq!(
        set_time.on_message(&golden_message("ack")),
        Some(Ok(BoardTime { t_micros: 123_456 }))
    );

    // ReadCalibration: the ack, then the golden Calibration frame.
    let mut read = Exchange::<ReadCalibration>::new(8);
    assert_eq!(read.on_message(&ack_for::<ReadCalibration>(8)), None);
    assert_eq!(
        read.on_message(&golden_message("calibration")),
        Some(Ok(calibration()))
    );

    // GetInfo: the golden Hello, before the ack as ubk-node sends it, or after it.
    let Message::Hello(hello) = golden_message("hello") else {
        panic!("the hello vector is not a hello");
    };
    let mut before = Exchange::<GetInfo>::new(3);
    assert_eq!(before.on_message(&golden_message("hello")), None);
    assert_eq!(before.on_message(&ack_for::<GetInfo>(3)), Some(Ok(hello)));
    let mut after = Exchange::<GetInfo>::new(3);
    assert_eq!(after.on_message(&ack_for::<GetInfo>(3)), None);
    assert_eq!(after.on_message(&golden_message("hello")), Some(Ok(hello)));

    // CalibrateGyroBias id 43 is nacked (not at rest) in the golden Nack.
    let mut bias = Exchange::<CalibrateGyroBias>::new(43);
    assert_eq!(
        bias.on_message(&golden_message("nack")),
        Some(Err(request::ReplyError::Nacked(NackReason::NotAtRest)))
    );
    assert!(bias.is_settled());
}

#[test]
fn an_answer_to_another_command_type_is_the_typed_error() {
    use request::{Exchange, ReadCalibration, ReplyError, Request, SetTime};

    // The golden ack (id 42, SetTime) taken by a ReadCalibration that was sent with id 42.
    let mut read = Exchange::<ReadCalibration>::new(42);
    assert_eq!(
        read.on_message(&golden_message("ack")),
        Some(Err(ReplyError::WrongCommand {
            expected: ReadCalibration::MSG_TYPE,
            answered: SetTime::MSG_TYPE,
        }))
    );
    // Settled: the Calibration that may follow is not taken for its reply.
    assert_eq!(read.on_message(&golden_message("calibration")), None);

    // The golden nack (id 43, CalibrateGyroBias) taken by a SetTime with id 43.
    let mut set_time = Exchange::<SetTime>::new(43);
    assert!(matches!(
        set_time.on_message(&golden_message("nack")),
        Some(Err(ReplyError::WrongCommand { .. }))
    ));
}
