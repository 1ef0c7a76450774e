//! The sensor calibration: commands, storage, boot, and its effect on the fusion.

use super::*;
use crate::calibration_store::{RECORD_LEN, StorageFault, decode_record, encode_record};
use ubk_proto::{CalibrationParts, Converter, SensorCalibration};

/// [`FakeBoard`] with a calibration store (one record), whose writes can be made to fail.
struct StoredBoard {
    board: FakeBoard,
    store: [u8; RECORD_LEN],
    fail_writes: bool,
    writes: u32,
}

impl StoredBoard {
    fn new(store: [u8; RECORD_LEN]) -> Self {
        Self {
            board: FakeBoard::still(),
            store,
            fail_writes: false,
            writes: 0,
        }
    }
}

impl Hardware for StoredBoard {
    fn read_accel(&mut self) -> Result<[i16; 3], SensorFault> {
        self.board.read_accel()
    }
    fn read_gyro(&mut self) -> Result<[u16; 3], SensorFault> {
        self.board.read_gyro()
    }
    fn read_mag(&mut self) -> Result<Option<[i16; 3]>, SensorFault> {
        self.board.read_mag()
    }
    fn recover(&mut self, sensor: Sensor) -> bool {
        self.board.recover(sensor)
    }
    fn set_sample_rate(&mut self, rate_hz: u16) {
        self.board.set_sample_rate(rate_hz);
    }
    fn set_led(&mut self, on: bool) {
        self.board.set_led(on);
    }
    fn now_micros(&mut self) -> u32 {
        self.board.now_micros()
    }
    fn load_calibration(&mut self) -> Result<[u8; RECORD_LEN], StorageFault> {
        Ok(self.store)
    }
    fn store_calibration(&mut self, record: &[u8; RECORD_LEN]) -> Result<(), StorageFault> {
        self.writes += 1;
        if self.fail_writes {
            return Err(StorageFault::Failed);
        }
        self.store = *record;
        Ok(())
    }
    fn erase_calibration(&mut self) -> Result<(), StorageFault> {
        self.writes += 1;
        if self.fail_writes {
            return Err(StorageFault::Failed);
        }
        self.store = [0xFF; RECORD_LEN];
        Ok(())
    }
}

fn sample_calibration() -> SensorCalibration {
    SensorCalibration {
        parts: CalibrationParts::ALL,
        gyro_zero_q8: [3 * 256 + 77, -2 * 256, 40],
        accel_offset_q4: [40, -24, 100],
        accel_scale_q14: [200, -150, 90],
        mag_offset_q4: [320, -160, 480],
        mag_soft_iron_q14: [900, -700, 300, 250, -120, 60],
    }
}

fn send_to<H: Hardware>(node: &mut Node, hw: &mut H, id: u8, action: Action) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(&Message::Command(Command { id, action }), &mut buf).unwrap();
    for &b in &buf[..n] {
        node.receive(b, hw);
    }
}

fn hello_of(msgs: &[Message]) -> Option<Hello> {
    msgs.iter().find_map(|m| match m {
        Message::Hello(h) => Some(*h),
        _ => None,
    })
}

fn calibrations(msgs: &[Message]) -> Vec<SensorCalibration> {
    msgs.iter()
        .filter_map(|m| match m {
            Message::Calibration(c) => Some(*c),
            _ => None,
        })
        .collect()
}

#[test]
fn a_written_calibration_is_stored_read_back_and_reported() {
    let mut hw = StoredBoard::new([0xFF; RECORD_LEN]);
    let mut node = Node::boot(config(), &mut hw).unwrap();
    let hello = hello_of(&drain(&mut node)).unwrap();
    assert_eq!(hello.sensors, Sensors::ACCEL | Sensors::GYRO | Sensors::MAG);
    assert_eq!(hello.sensors.calibrated(), CalibrationParts::EMPTY);

    send_to(&mut node, &mut hw, 2, Action::ReadCalibration);
    let msgs = drain(&mut node);
    assert_eq!(acks(&msgs), [(2, msg_type::READ_CALIBRATION)]);
    assert_eq!(calibrations(&msgs), [SensorCalibration::NONE]);

    send_to(
        &mut node,
        &mut hw,
        3,
        Action::WriteCalibration(sample_calibration()),
    );
    send_to(&mut node, &mut hw, 4, Action::ReadCalibration);
    send_to(&mut node, &mut hw, 5, Action::GetInfo);
    let msgs = drain(&mut node);
    assert_eq!(
        acks(&msgs),
        [
            (3, msg_type::WRITE_CALIBRATION),
            (4, msg_type::READ_CALIBRATION),
            (5, msg_type::GET_INFO)
        ]
    );
    // The Calibration message follows its Ack.
    let ack_at = msgs
        .iter()
        .position(|m| matches!(m, Message::Ack(a) if a.command_id == 4));
    assert!(matches!(
        ack_at.and_then(|i| msgs.get(i + 1)),
        Some(Message::Calibration(c)) if *c == sample_calibration()
    ));
    let hello = hello_of(&msgs).unwrap();
    assert_eq!(hello.sensors.calibrated(), CalibrationParts::ALL);
    assert_eq!(hello.sensors.present(), Sensors::PRESENT);
    assert_eq!(decode_record(&hw.store), Ok(Some(sample_calibration())));

    // The next boot loads it.
    let node = Node::boot(config(), &mut hw).unwrap();
    assert_eq!(*node.calibration(), sample_calibration());
}

#[test]
fn bad_calibrations_failing_storage_and_busy_boards_are_nacked_and_change_nothing() {
    let mut hw = StoredBoard::new(encode_record(&sample_calibration()));
    let mut node = Node::boot(config(), &mut hw).unwrap();
    drain(&mut node);
    let bad_scale = SensorCalibration {
        accel_scale_q14: [-12_000, 0, 0],
        ..sample_calibration()
    };
    let unknown_part = SensorCalibration {
        parts: CalibrationParts(0x0F),
        ..sample_calibration()
    };
    send_to(&mut node, &mut hw, 2, Action::WriteCalibration(bad_scale));
    send_to(
        &mut node,
        &mut hw,
        3,
        Action::WriteCalibration(unknown_part),
    );
    assert_eq!(hw.writes, 0);
    hw.fail_writes = true;
    send_to(
        &mut node,
        &mut hw,
        4,
        Action::WriteCalibration(SensorCalibration::NONE),
    );
    send_to(&mut node, &mut hw, 5, Action::ClearCalibration);
    hw.fail_writes = false;
    // A gyro bias calibration in progress: the calibration must not change under it.
    send_to(
        &mut node,
        &mut hw,
        6,
        Action::CalibrateGyroBias { duration_ms: 100 },
    );
    send_to(&mut node, &mut hw, 7, Action::ClearCalibration);
    send_to(
        &mut node,
        &mut hw,
        8,
        Action::WriteCalibration(SensorCalibration::NONE),
    );
    send_to(
        &mut node,
        &mut hw,
        9,
        Action::StartCalibrationMotion { duration_ms: 1000 },
    );
    assert_eq!(
        nacks(&drain(&mut node)),
        [
            (2, NackReason::InvalidArgument),
            (3, NackReason::InvalidArgument),
            (4, NackReason::StorageFailed),
            (5, NackReason::StorageFailed),
            (7, NackReason::Busy),
            (8, NackReason::Busy),
            (9, NackReason::Busy),
        ]
    );
    assert_eq!(*node.calibration(), sample_calibration());
    assert_eq!(decode_record(&hw.store), Ok(Some(sample_calibration())));
}

#[test]
fn clear_erases_the_store_and_the_board_runs_uncalibrated() {
    let mut hw = StoredBoard::new(encode_record(&sample_calibration()));
    let mut node = Node::boot(config(), &mut hw).unwrap();
    assert_eq!(
        hello_of(&drain(&mut node)).map(|h| h.sensors.calibrated()),
        Some(CalibrationParts::ALL)
    );
    send_to(&mut node, &mut hw, 2, Action::ClearCalibration);
    send_to(&mut node, &mut hw, 3, Action::GetInfo);
    let msgs = drain(&mut node);
    assert_eq!(
        acks(&msgs),
        [(2, msg_type::CLEAR_CALIBRATION), (3, msg_type::GET_INFO)]
    );
    assert_eq!(
        hello_of(&msgs).map(|h| h.sensors),
        Some(Sensors::ACCEL | Sensors::GYRO | Sensors::MAG)
    );
    assert_eq!(*node.calibration(), SensorCalibration::NONE);
    assert_eq!(hw.store, [0xFF; RECORD_LEN]);
}

#[test]
fn a_corrupt_stored_record_is_refused_at_boot_and_said_so() {
    let mut record = encode_record(&sample_calibration());
    record[20] ^= 0x04;
    let mut hw = StoredBoard::new(record);
    let mut node = Node::boot(config(), &mut hw).unwrap();
    let hello = hello_of(&drain(&mut node)).unwrap();
    assert!(hello.sensors.contains(Sensors::CALIBRATION_REFUSED));
    assert_eq!(hello.sensors.calibrated(), CalibrationParts::EMPTY);
    assert_eq!(*node.calibration(), SensorCalibration::NONE);
    // A good write replaces it and clears the flag.
    send_to(
        &mut node,
        &mut hw,
        2,
        Action::WriteCalibration(sample_calibration()),
    );
    send_to(&mut node, &mut hw, 3, Action::GetInfo);
    let hello = hello_of(&drain(&mut node)).unwrap();
    assert!(!hello.sensors.contains(Sensors::CALIBRATION_REFUSED));
    assert_eq!(hello.sensors.calibrated(), CalibrationParts::ALL);
}

#[test]
fn without_storage_a_calibration_is_applied_and_the_hello_says_it_is_volatile() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    assert!(
        hello_of(&drain(&mut node))
            .unwrap()
            .sensors
            .contains(Sensors::CALIBRATION_VOLATILE)
    );
    send(
        &mut node,
        &mut board,
        2,
        Action::WriteCalibration(sample_calibration()),
    );
    send(&mut node, &mut board, 3, Action::GetInfo);
    let msgs = drain(&mut node);
    assert_eq!(acks(&msgs)[0], (2, msg_type::WRITE_CALIBRATION));
    let sensors = hello_of(&msgs).unwrap().sensors;
    assert!(sensors.contains(Sensors::CALIBRATION_VOLATILE));
    assert_eq!(sensors.calibrated(), CalibrationParts::ALL);
}

#[test]
fn the_calibration_changes_the_fused_output_as_the_converter_says() {
    let run = |calibration: Option<SensorCalibration>| {
        let mut node = Node::new(config()).unwrap();
        let mut board = FakeBoard::still();
        board.gyro = [1540, 1500, 1530];
        board.accel = [30, -20, 250];
        if let Some(c) = calibration {
            send(&mut node, &mut board, 9, Action::WriteCalibration(c));
        }
        start(&mut node, &mut board, Streams::ORIENTATION | Streams::RAW);
        let conv = Converter::new(
            &crate::convert::board_scales(),
            &calibration.unwrap_or(SensorCalibration::NONE),
        );
        let mut reference = Fusion::new(FusionConfig::DEFAULT, sample_period_secs(200)).unwrap();
        let mut raw_gyro = Vec::new();
        for i in 1..=200u32 {
            node.tick(&mut board);
            raw_gyro.extend(drain(&mut node).into_iter().filter_map(|m| match m {
                Message::RawSample(r) => Some(r.gyro),
                _ => None,
            }));
            reference
                .update_imu(conv.gyro_rad_s(board.gyro), conv.accel_m_s2(board.accel))
                .unwrap();
            if i % 4 == 1 {
                reference
                    .update_mag(conv.mag_micro_tesla(board.mag))
                    .unwrap();
            }
        }
        assert_eq!(
            node.fusion().world_from_sensor(),
            reference.world_from_sensor()
        );
        // The raw stream is the counts as read, calibrated or not.
        assert!(raw_gyro.iter().all(|g| *g == [1540, 1500, 1530]));
        node.fusion().world_from_sensor()
    };
    let plain = run(None);
    assert_eq!(plain, run(Some(SensorCalibration::NONE)));
    let calibrated = run(Some(sample_calibration()));
    assert_ne!(plain, calibrated);
}

#[test]
fn a_calibration_motion_blinks_for_its_duration_and_is_visible() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    drain(&mut node);
    send(
        &mut node,
        &mut board,
        2,
        Action::StartCalibrationMotion { duration_ms: 0 },
    );
    send(
        &mut node,
        &mut board,
        3,
        Action::StartCalibrationMotion {
            duration_ms: 61_000,
        },
    );
    assert!(!node.calibration_motion_in_progress());
    send(
        &mut node,
        &mut board,
        4,
        Action::StartCalibrationMotion { duration_ms: 1000 },
    );
    let msgs = drain(&mut node);
    assert_eq!(
        nacks(&msgs),
        [
            (2, NackReason::InvalidArgument),
            (3, NackReason::InvalidArgument)
        ]
    );
    assert_eq!(acks(&msgs), [(4, msg_type::START_CALIBRATION_MOTION)]);
    // 1 s at the idle 50 Hz: 50 ticks, the LED changing on the way.
    let mut led_changes = 0;
    let mut led = board.led;
    for _ in 0..49 {
        node.tick(&mut board);
        assert!(node.calibration_motion_in_progress());
        led_changes += u32::from(board.led != led);
        led = board.led;
    }
    node.tick(&mut board);
    assert!(!node.calibration_motion_in_progress());
    assert!(led_changes >= 4, "{led_changes}");
    assert!(!board.led);
    // No bias calibration while the board is being turned.
    send(
        &mut node,
        &mut board,
        5,
        Action::StartCalibrationMotion { duration_ms: 1000 },
    );
    send(
        &mut node,
        &mut board,
        6,
        Action::CalibrateGyroBias { duration_ms: 100 },
    );
    assert_eq!(nacks(&drain(&mut node)), [(6, NackReason::Busy)]);
}

#[test]
fn gyro_bias_calibration_stores_a_fractional_zero_rate() {
    let mut hw = StoredBoard::new([0xFF; RECORD_LEN]);
    let mut node = Node::boot(config(), &mut hw).unwrap();
    start(&mut node, &mut hw.board, Streams::RAW);
    drain(&mut node);
    send_to(
        &mut node,
        &mut hw,
        2,
        Action::CalibrateGyroBias { duration_ms: 100 },
    );
    // 20 ticks: x alternates 1526/1527 (mean 1526.5), y reads 1525 three times in four.
    for i in 0..20u16 {
        hw.board.gyro = [1526 + i % 2, if i % 4 == 0 { 1526 } else { 1525 }, 1530];
        node.tick(&mut hw);
    }
    assert_eq!(
        acks(&drain(&mut node)),
        [(2, msg_type::CALIBRATE_GYRO_BIAS)]
    );
    let expected = [128, -192, 4 * 256];
    assert_eq!(node.calibration().gyro_zero_q8, expected);
    let stored = decode_record(&hw.store).unwrap().unwrap();
    assert_eq!(stored.gyro_zero_q8, expected);
    assert_eq!(stored.parts, CalibrationParts::GYRO);
    // The converted rate at the mean is zero where the mean is exact.
    let conv = Converter::new(&crate::convert::board_scales(), &stored);
    assert_eq!(conv.gyro_rad_s([1526, 1525, 1530])[2], 0.0);
}

#[test]
fn a_calibration_motion_keeps_its_duration_when_streaming_starts_during_it() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    drain(&mut node);
    // Started idle (50 Hz): 2 s are 100 ticks. Half a second in, the host starts the raw
    // stream at 200 Hz: the 1.5 s left are 300 ticks at the new rate, not 75.
    send(
        &mut node,
        &mut board,
        4,
        Action::StartCalibrationMotion { duration_ms: 2000 },
    );
    for _ in 0..25 {
        node.tick(&mut board);
    }
    send(
        &mut node,
        &mut board,
        5,
        Action::StartStreaming {
            rate_hz: 200,
            streams: Streams::RAW,
        },
    );
    assert_eq!(node.calibration_motion_ticks_left(), 300);
    for _ in 0..299 {
        node.tick(&mut board);
    }
    assert!(node.calibration_motion_in_progress());
    node.tick(&mut board);
    assert!(!node.calibration_motion_in_progress());
}
