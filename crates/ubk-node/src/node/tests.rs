//! Host tests of the node against a scripted board.

use super::*;
use crate::SensorFault;
use crate::convert::SiScales;
use std::vec::Vec;
use ubk_proto::{Decoder, Message};

/// A board whose sensors return fixed readings, with switchable faults.
struct FakeBoard {
    accel: [i16; 3],
    gyro: [u16; 3],
    mag: [i16; 3],
    mag_every: u32,
    tick: u32,
    fail: [bool; 3],
    recover_calls: Vec<Sensor>,
    rate_hz: Option<u16>,
    led: bool,
    micros: u32,
}

impl FakeBoard {
    fn still() -> Self {
        Self {
            accel: [0, 0, 256],
            gyro: [1526; 3],
            mag: [0, 300, -400],
            mag_every: 4,
            tick: 0,
            fail: [false; 3],
            recover_calls: Vec::new(),
            rate_hz: None,
            led: false,
            micros: 0,
        }
    }
}

impl Hardware for FakeBoard {
    fn read_accel(&mut self) -> Result<[i16; 3], SensorFault> {
        if self.fail[0] {
            Err(SensorFault)
        } else {
            Ok(self.accel)
        }
    }
    fn read_gyro(&mut self) -> Result<[u16; 3], SensorFault> {
        self.tick += 1;
        if self.fail[1] {
            Err(SensorFault)
        } else {
            Ok(self.gyro)
        }
    }
    fn read_mag(&mut self) -> Result<Option<[i16; 3]>, SensorFault> {
        if self.fail[2] {
            return Err(SensorFault);
        }
        Ok((self.tick % self.mag_every == 1).then_some(self.mag))
    }
    fn recover(&mut self, sensor: Sensor) -> bool {
        self.recover_calls.push(sensor);
        !self.fail[sensor.index()]
    }
    fn set_sample_rate(&mut self, rate_hz: u16) {
        self.rate_hz = Some(rate_hz);
    }
    fn set_led(&mut self, on: bool) {
        self.led = on;
    }
    fn now_micros(&mut self) -> u32 {
        self.micros = self.micros.wrapping_add(5000);
        self.micros
    }
}

fn config() -> NodeConfig {
    NodeConfig {
        board_id: BoardId([7; 12]),
        name: Name::new("test").unwrap(),
        max_rate_hz: 1000,
        idle_rate_hz: 50,
        sensors: Sensors::ACCEL | Sensors::GYRO | Sensors::MAG,
        scales: crate::convert::board_scales(),
        fusion: FusionConfig::DEFAULT,
    }
}

fn drain(node: &mut Node) -> Vec<Message> {
    let mut bytes = Vec::new();
    node.tx().drain(|b| {
        bytes.push(b);
        true
    });
    let mut decoder = Decoder::new();
    let mut input = &bytes[..];
    let mut out = Vec::new();
    while let Some(r) = decoder.feed(&mut input) {
        out.push(r.unwrap());
    }
    out
}

fn send(node: &mut Node, board: &mut FakeBoard, id: u8, action: Action) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_frame(&Message::Command(Command { id, action }), &mut buf).unwrap();
    for &b in &buf[..n] {
        node.receive(b, board);
    }
}

fn start(node: &mut Node, board: &mut FakeBoard, streams: Streams) {
    send(
        node,
        board,
        1,
        Action::StartStreaming {
            rate_hz: 200,
            streams,
        },
    );
}

fn acks(msgs: &[Message]) -> Vec<(u8, u8)> {
    msgs.iter()
        .filter_map(|m| match m {
            Message::Ack(a) => Some((a.command_id, a.command_type)),
            _ => None,
        })
        .collect()
}

fn nacks(msgs: &[Message]) -> Vec<(u8, NackReason)> {
    msgs.iter()
        .filter_map(|m| match m {
            Message::Nack(n) => Some((n.command_id, n.reason)),
            _ => None,
        })
        .collect()
}

#[test]
fn hello_first_then_start_is_acknowledged_and_samples_stream() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    let hello = drain(&mut node);
    assert!(
        matches!(hello[..], [Message::Hello(h)] if h.rate_hz == 0 && h.name.as_str() == "test")
    );
    start(&mut node, &mut board, Streams::ORIENTATION | Streams::RAW);
    assert_eq!(acks(&drain(&mut node)), [(1, msg_type::START_STREAMING)]);
    assert_eq!(board.rate_hz, Some(200));
    assert!(board.led);
    for _ in 0..10 {
        node.tick(&mut board);
    }
    let msgs = drain(&mut node);
    let seqs: Vec<u8> = msgs
        .iter()
        .filter_map(|m| match m {
            Message::Sample(s) => Some(s.seq),
            _ => None,
        })
        .collect();
    assert_eq!(seqs, (0..10).collect::<Vec<u8>>());
    let raw: Vec<RawSample> = msgs
        .iter()
        .filter_map(|m| match m {
            Message::RawSample(r) => Some(*r),
            _ => None,
        })
        .collect();
    assert_eq!(raw.len(), 10);
    assert_eq!(raw[0].mag, [0, 300, -400]);
    assert_eq!(raw[1].mag, MAG_NONE);
    assert_eq!(raw[0].accel, [0, 0, 256]);
}

#[test]
fn orientation_is_bit_identical_to_the_fusion_run_directly() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    board.gyro = [1540, 1500, 1530];
    board.accel = [30, -20, 250];
    start(&mut node, &mut board, Streams::ORIENTATION);
    let si = SiScales::new(&crate::convert::board_scales());
    let mut reference = Fusion::new(FusionConfig::DEFAULT, sample_period_secs(200)).unwrap();
    let mut expected = Vec::new();
    let mut got = Vec::new();
    for i in 1..=300u32 {
        node.tick(&mut board);
        got.extend(drain(&mut node).into_iter().filter_map(|m| match m {
            Message::Sample(s) => Some(s.world_from_sensor),
            _ => None,
        }));
        reference
            .update_imu(si.gyro_rad_s(board.gyro), si.accel_m_s2(board.accel))
            .unwrap();
        if i % 4 == 1 {
            reference.update_mag(si.mag_micro_tesla(board.mag)).unwrap();
        }
        let q = reference.world_from_sensor();
        expected.push(Quaternion::from_wxyz([q.w, q.x, q.y, q.z]).pack().unwrap());
    }
    assert_eq!(got.len(), 300);
    assert_eq!(got, expected);
    assert_eq!(
        node.fusion().world_from_sensor(),
        reference.world_from_sensor()
    );
}

#[test]
fn bad_commands_are_rejected_with_a_reason() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    drain(&mut node);
    send(
        &mut node,
        &mut board,
        9,
        Action::StartStreaming {
            rate_hz: 0,
            streams: Streams::ORIENTATION,
        },
    );
    send(
        &mut node,
        &mut board,
        10,
        Action::StartStreaming {
            rate_hz: 5000,
            streams: Streams::ORIENTATION,
        },
    );
    send(
        &mut node,
        &mut board,
        11,
        Action::Identify {
            duration_ms: 65_000,
        },
    );
    // An intact frame with an unknown command type 0xF0, id 12.
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = ubk_proto::encode_payload_frame(&[0xF0, 12], &mut buf).unwrap();
    for &b in &buf[..n] {
        node.receive(b, &mut board);
    }
    // Garbage: counted, not answered.
    for b in [0x13, 0x37, 0x00] {
        node.receive(b, &mut board);
    }
    let msgs = drain(&mut node);
    assert_eq!(
        nacks(&msgs),
        [
            (9, NackReason::InvalidArgument),
            (10, NackReason::InvalidArgument),
            (11, NackReason::InvalidArgument),
            (12, NackReason::UnknownCommand),
        ]
    );
    assert_eq!(node.counters().rx_errors, 2);
    assert!(!node.is_streaming());
}

#[test]
fn every_command_is_answered() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    drain(&mut node);
    start(&mut node, &mut board, Streams::ORIENTATION);
    send(
        &mut node,
        &mut board,
        2,
        Action::Identify { duration_ms: 100 },
    );
    send(
        &mut node,
        &mut board,
        3,
        Action::SetName(Name::new("left-forearm").unwrap()),
    );
    send(
        &mut node,
        &mut board,
        4,
        Action::SetTime {
            t_micros: 1_000_000,
        },
    );
    send(&mut node, &mut board, 5, Action::GetInfo);
    send(&mut node, &mut board, 6, Action::StopStreaming);
    send(&mut node, &mut board, 7, Action::Reboot);
    let msgs = drain(&mut node);
    let ids: Vec<u8> = acks(&msgs).iter().map(|a| a.0).collect();
    assert_eq!(ids, [1, 2, 3, 4, 5, 6, 7]);
    let hello = msgs.iter().find_map(|m| match m {
        Message::Hello(h) => Some(*h),
        _ => None,
    });
    assert_eq!(
        hello.map(|h| h.name.as_str() == "left-forearm" && h.rate_hz == 200),
        Some(true)
    );
    let set_time_ack = msgs.iter().find_map(|m| match m {
        Message::Ack(a) if a.command_id == 4 => Some(a.t_micros),
        _ => None,
    });
    // The ack's time is read after SetTime: one fake-clock step later.
    assert_eq!(set_time_ack, Some(1_005_000));
    assert!(node.reboot_requested());
    assert!(!node.is_streaming());
    assert_eq!(board.rate_hz, Some(50));
}

#[test]
fn a_failing_sensor_is_reported_retried_and_streaming_goes_on() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    start(
        &mut node,
        &mut board,
        Streams::ORIENTATION | Streams::STATUS,
    );
    drain(&mut node);
    board.fail[0] = true;
    let mut msgs = Vec::new();
    for _ in 0..250 {
        node.tick(&mut board);
        msgs.extend(drain(&mut node));
    }
    // One failed read, then no more reads until the retry a second later, which fails.
    assert_eq!(node.counters().bus_errors, 1);
    assert_eq!(node.sensors(), Sensors::GYRO | Sensors::MAG);
    assert_eq!(board.recover_calls, [Sensor::Accel]);
    let samples = msgs
        .iter()
        .filter(|m| matches!(m, Message::Sample(_)))
        .count();
    assert_eq!(samples, 250);
    let status: Vec<Status> = msgs
        .iter()
        .filter_map(|m| match m {
            Message::Status(s) => Some(*s),
            _ => None,
        })
        .collect();
    assert_eq!(status.len(), 1);
    assert_eq!(status[0].bus_errors, 1);
    // The part comes back: the next retry finds it.
    board.fail[0] = false;
    for _ in 0..200 {
        node.tick(&mut board);
        drain(&mut node);
    }
    assert_eq!(
        node.sensors(),
        Sensors::ACCEL | Sensors::GYRO | Sensors::MAG
    );
    send(&mut node, &mut board, 2, Action::GetInfo);
    let hello = drain(&mut node).into_iter().find_map(|m| match m {
        Message::Hello(h) => Some(h),
        _ => None,
    });
    assert_eq!(
        hello.map(|h| h.sensors.present()),
        Some(Sensors::ACCEL | Sensors::GYRO | Sensors::MAG)
    );
}

#[test]
fn gyro_bias_calibration_needs_rest() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    start(&mut node, &mut board, Streams::RAW);
    board.gyro = [1530, 1520, 1526];
    send(
        &mut node,
        &mut board,
        2,
        Action::CalibrateGyroBias { duration_ms: 100 },
    );
    send(
        &mut node,
        &mut board,
        3,
        Action::CalibrateGyroBias { duration_ms: 100 },
    );
    for _ in 0..20 {
        node.tick(&mut board);
    }
    let msgs = drain(&mut node);
    assert_eq!(
        acks(&msgs),
        [
            (1, msg_type::START_STREAMING),
            (2, msg_type::CALIBRATE_GYRO_BIAS)
        ]
    );
    assert_eq!(nacks(&msgs), [(3, NackReason::Busy)]);
    node.tick(&mut board);
    // The raw stream keeps the counts as read; the zero rate is in the calibration.
    let raw = drain(&mut node).into_iter().find_map(|m| match m {
        Message::RawSample(r) => Some(r.gyro),
        _ => None,
    });
    assert_eq!(raw, Some([1530, 1520, 1526]));
    assert_eq!(node.calibration().gyro_zero_q8, [4 * 256, -6 * 256, 0]);
    assert_eq!(node.calibration().parts, ubk_proto::CalibrationParts::GYRO);

    // Moving: rejected.
    send(
        &mut node,
        &mut board,
        4,
        Action::CalibrateGyroBias { duration_ms: 100 },
    );
    for i in 0..20u16 {
        board.gyro = [1526 + (i % 2) * 40, 1526, 1526];
        node.tick(&mut board);
    }
    assert_eq!(nacks(&drain(&mut node)), [(4, NackReason::NotAtRest)]);
}

#[test]
fn a_full_tx_queue_drops_samples_and_counts_them() {
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    start(&mut node, &mut board, Streams::ORIENTATION | Streams::RAW);
    for _ in 0..100 {
        node.tick(&mut board);
    }
    assert!(node.counters().dropped_samples > 0);
    let msgs = drain(&mut node);
    assert!(msgs.len() < 200);
}

mod calibration;

/// Sends `request` with `id`, runs `ticks` sample periods, and feeds what the node sent to the
/// request's typed exchange.
fn ask<R: ubk_proto::request::Request>(
    node: &mut Node,
    board: &mut FakeBoard,
    id: u8,
    request: R,
    ticks: u32,
) -> Option<Result<R::Reply, ubk_proto::request::ReplyError>> {
    send(node, board, id, request.action());
    for _ in 0..ticks {
        node.tick(board);
    }
    let mut exchange = ubk_proto::request::Exchange::<R>::new(id);
    drain(node).iter().find_map(|m| exchange.on_message(m))
}

#[test]
fn the_node_answers_give_each_request_its_typed_reply() {
    use ubk_proto::request::{
        BoardTime, CalibrateGyroBias, GetInfo, ReadCalibration, ReplyError, SetTime,
        StartStreaming, StopStreaming,
    };
    let mut node = Node::new(config()).unwrap();
    let mut board = FakeBoard::still();
    drain(&mut node);
    // The node sends GetInfo's hello before its ack: the exchange takes either order.
    let hello = ask(&mut node, &mut board, 20, GetInfo, 0);
    assert_eq!(hello, Some(Ok(node.hello())));
    let streams = Streams::RAW;
    let started = StartStreaming {
        rate_hz: 200,
        streams,
    };
    assert_eq!(ask(&mut node, &mut board, 21, started, 0), Some(Ok(())));
    let Some(Ok(BoardTime { t_micros })) =
        ask(&mut node, &mut board, 22, SetTime { t_micros: 1_000 }, 0)
    else {
        panic!("no board time");
    };
    assert!((1_000..1_000 + 20_000).contains(&t_micros), "{t_micros}");
    board.gyro = [1530, 1520, 1526];
    let bias = ask(
        &mut node,
        &mut board,
        23,
        CalibrateGyroBias { duration_ms: 100 },
        25,
    );
    let Some(Ok(calibration)) = bias else {
        panic!("no bias: {bias:?}");
    };
    assert_eq!(calibration.gyro_zero_q8, [4 * 256, -6 * 256, 0]);
    assert_eq!(
        ask(&mut node, &mut board, 24, ReadCalibration, 0),
        Some(Ok(calibration))
    );
    assert_eq!(
        ask(&mut node, &mut board, 25, StopStreaming, 0),
        Some(Ok(()))
    );
    // A rate the board refuses: the nack is the typed error.
    let too_fast = StartStreaming {
        rate_hz: 5000,
        streams,
    };
    assert_eq!(
        ask(&mut node, &mut board, 26, too_fast, 0),
        Some(Err(ReplyError::Nacked(NackReason::InvalidArgument)))
    );
}
