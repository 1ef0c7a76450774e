//! Every message survives encode → frame → decode, and frames have the documented sizes.
#![allow(clippy::unwrap_used)] // tests may unwrap

use crate::strategies;

use proptest::prelude::*;
use ubk_proto::*;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn every_message_roundtrips(message in strategies::message()) {
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        let n = message.encode_payload(&mut payload).unwrap();
        prop_assert_eq!(n, message.payload_len());
        prop_assert_eq!(Message::decode_payload(&payload[..n]).unwrap(), message);

        let mut frame = [0u8; MAX_FRAME_LEN];
        let len = encode_frame(&message, &mut frame).unwrap();
        prop_assert_eq!(len, frame_len(&message));
        prop_assert!(len <= MAX_FRAME_LEN);
        prop_assert_eq!(frame[len - 1], 0);
        prop_assert!(!frame[..len - 1].contains(&0));

        let mut decoder = Decoder::new();
        let mut input = &frame[..len];
        prop_assert_eq!(decoder.feed(&mut input), Some(Ok(message)));
        prop_assert_eq!(decoder.last_frame(), &frame[..len - 1]);
        prop_assert_eq!(decoder.feed(&mut input), None);
    }

    #[test]
    fn small_buffers_are_refused_not_overrun(message in strategies::message(), cut in 0usize..MAX_FRAME_LEN) {
        let mut frame = [0u8; MAX_FRAME_LEN];
        let len = frame_len(&message);
        let result = encode_frame(&message, &mut frame[..cut]);
        if cut >= len {
            prop_assert_eq!(result, Ok(len));
        } else {
            prop_assert_eq!(result, Err(EncodeError::BufferTooSmall));
        }
    }

    #[test]
    fn truncated_or_padded_payloads_are_rejected(message in strategies::message(), cut in any::<proptest::sample::Index>()) {
        let mut payload = [0u8; MAX_PAYLOAD_LEN];
        let n = message.encode_payload(&mut payload).unwrap();
        prop_assert!(Message::decode_payload(&payload[..cut.index(n)]).is_err());
        prop_assert!(Message::decode_payload(&payload[..n + 1]).is_err());
    }
}

#[test]
fn frame_sizes_meet_the_budget() {
    let sample = Message::Sample(Sample {
        seq: 0,
        t_micros: 0,
        world_from_sensor: PackedQuaternion::IDENTITY,
        flags: SampleFlags::EMPTY,
    });
    assert_eq!(frame_len(&sample), SAMPLE_FRAME_LEN);
    const { assert!(SAMPLE_FRAME_LEN <= 16) };
    let raw = Message::RawSample(RawSample {
        seq: 0,
        t_micros: 0,
        accel: [0; 3],
        gyro: [0; 3],
        mag: [0; 3],
    });
    assert_eq!(frame_len(&raw), RAW_SAMPLE_FRAME_LEN);
    // Every type fits the bound.
    for ty in 0..=255u8 {
        if let Some(body) = message::body_len(ty) {
            assert!(body < MAX_PAYLOAD_LEN, "type {ty:#04x}");
        }
    }
}

#[test]
fn unknown_types_and_bad_names_are_typed_errors() {
    assert_eq!(Message::decode_payload(&[]), Err(MessageError::Empty));
    assert_eq!(
        Message::decode_payload(&[0x7F]),
        Err(MessageError::UnknownType(0x7F))
    );
    assert_eq!(
        Message::decode_payload(&[msg_type::GET_INFO, 1, 2]),
        Err(MessageError::BadLength {
            msg_type: msg_type::GET_INFO,
            len: 2
        })
    );
    let mut set_name = [0u8; 18];
    set_name[0] = msg_type::SET_NAME;
    set_name[2] = b'a';
    set_name[4] = b'b'; // NUL inside the name
    assert_eq!(
        Message::decode_payload(&set_name),
        Err(MessageError::InvalidField {
            msg_type: msg_type::SET_NAME
        })
    );
    set_name[2] = 0xFF; // not UTF-8
    set_name[4] = 0;
    assert!(Message::decode_payload(&set_name).is_err());
    assert_eq!(Name::new("seventeen bytes!!"), Err(NameError::TooLong));
    assert_eq!(Name::new("a\0b"), Err(NameError::ContainsNul));
    assert_eq!(Name::new("hand-R").unwrap().as_str(), "hand-R");
}

proptest! {
    /// Every calibration's bytes give it back, and a host quantising physical values gets
    /// one that a board accepts.
    #[test]
    fn calibrations_roundtrip_and_quantised_values_pass_the_board_check(
        cal in strategies::calibration(),
        zero in proptest::array::uniform3(1400.0f32..1650.0),
        offset in proptest::array::uniform3(-500.0f32..500.0),
        scale in proptest::array::uniform3(0.8f32..1.2),
        off_diagonal in proptest::array::uniform3(-0.1f32..0.1),
    ) {
        prop_assert_eq!(SensorCalibration::from_bytes(&cal.to_bytes()), cal);
        let m = [
            [scale[0], off_diagonal[0], off_diagonal[1]],
            [off_diagonal[0], scale[1], off_diagonal[2]],
            [off_diagonal[1], off_diagonal[2], scale[2]],
        ];
        let values = CalibrationValues {
            gyro_zero_counts: Some(zero),
            accel: Some((offset, scale)),
            mag: Some((offset, m)),
        };
        let quantised = SensorCalibration::from_values(&values, 1526).unwrap();
        prop_assert_eq!(quantised.check(), Ok(()));
        prop_assert_eq!(quantised.parts, CalibrationParts::ALL);
    }
}

#[test]
fn nack_reasons_roundtrip_by_code() {
    for code in 0..=255u8 {
        assert_eq!(NackReason::from_code(code).code(), code);
    }
}
