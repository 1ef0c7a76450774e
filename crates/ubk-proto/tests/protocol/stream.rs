//! The streaming decoder against chunking, garbage and corruption.
#![allow(clippy::unwrap_used)] // tests may unwrap

use crate::strategies;

use proptest::prelude::*;
use strategies::{decode_chunked, stream};
use ubk_proto::*;

fn sample(seq: u8) -> Message {
    Message::Sample(Sample {
        seq,
        t_micros: u32::from(seq) * 5000,
        world_from_sensor: Quaternion::from_wxyz([0.9, 0.1, -0.3, 0.2]).pack().unwrap(),
        flags: SampleFlags::BIAS_CONVERGED,
    })
}

fn raw(seq: u8) -> Message {
    Message::RawSample(RawSample {
        seq,
        t_micros: u32::from(seq) * 5000,
        accel: [0, 0, 256],
        gyro: [1526, 1526, 1526],
        mag: [200, 0, -400],
    })
}

/// A realistic 200 Hz stream: sample + raw each tick, a status now and then, an ack.
fn realistic(ticks: u8) -> Vec<Message> {
    let mut messages = Vec::new();
    for seq in 0..ticks {
        messages.push(sample(seq));
        messages.push(raw(seq));
        if seq % 50 == 0 {
            messages.push(Message::Status(Status {
                t_micros: u32::from(seq),
                ..Status::default()
            }));
        }
    }
    messages.push(Message::Ack(Ack {
        command_id: 1,
        command_type: msg_type::SET_TIME,
        t_micros: 9,
    }));
    messages
}

/// True if `got` is `expected` with some elements removed (order kept).
fn is_subsequence(got: &[Message], expected: &[Message]) -> bool {
    let mut it = expected.iter();
    got.iter().all(|g| it.any(|e| e == g))
}

proptest! {
    #[test]
    fn any_chunking_gives_the_same_messages(
        messages in proptest::collection::vec(strategies::message(), 0..40),
        chunks in proptest::collection::vec(1usize..80, 1..10),
    ) {
        let (bytes, _) = stream(&messages);
        let mut decoder = Decoder::new();
        prop_assert_eq!(decode_chunked(&mut decoder, &bytes, &chunks), messages.clone());
        prop_assert_eq!(decoder.stats().damaged_frames(), 0);
        prop_assert_eq!(decoder.stats().messages as usize, messages.len());
        prop_assert_eq!(decoder.stats().bytes as usize, bytes.len());

        // Byte by byte through `push` too.
        let mut decoder = Decoder::new();
        let by_byte: Vec<_> = bytes.iter().filter_map(|&b| decoder.push(b)).filter_map(Result::ok).collect();
        prop_assert_eq!(by_byte, messages);
    }

    #[test]
    fn random_bytes_never_panic(
        bytes in proptest::collection::vec(any::<u8>(), 0..2000),
        chunks in proptest::collection::vec(1usize..300, 1..5),
    ) {
        let mut decoder = Decoder::new();
        let _ = decode_chunked(&mut decoder, &bytes, &chunks);
        let s = *decoder.stats();
        prop_assert_eq!(s.bytes as usize, bytes.len());
        // Every delimiter-terminated non-empty frame is counted exactly once.
        let frames = s.messages + s.damaged_frames() + s.bad_messages;
        let delimited = bytes.split(|&b| b == 0).filter(|f| !f.is_empty()).count()
            - usize::from(bytes.last().is_some_and(|&b| b != 0));
        prop_assert_eq!(frames as usize, delimited);
    }

    #[test]
    fn garbage_costs_at_most_the_next_frame(
        garbage in proptest::collection::vec(any::<u8>(), 0..300),
        ticks in 1u8..20,
    ) {
        let messages = realistic(ticks);
        let (bytes, _) = stream(&messages);
        let mut input = garbage.clone();
        input.extend_from_slice(&bytes);
        let mut decoder = Decoder::new();
        let got = decode_chunked(&mut decoder, &input, &[7, 64, 1]);
        prop_assert!(got.len() + 1 >= messages.len(), "lost {}", messages.len() - got.len());
        prop_assert_eq!(&got[got.len() - (messages.len() - 1)..], &messages[1..]);
        // With a delimiter after the garbage (the board sends one on connect), nothing is lost.
        let mut input = garbage;
        input.push(0);
        input.extend_from_slice(&bytes);
        let mut decoder = Decoder::new();
        let got = decode_chunked(&mut decoder, &input, &[13]);
        prop_assert_eq!(&got[got.len() - messages.len()..], &messages[..]);
    }

    #[test]
    fn random_corruption_costs_at_most_two_frames_per_byte(
        ticks in 2u8..30,
        hits in proptest::collection::vec((any::<proptest::sample::Index>(), 1u8..=255), 1..5),
    ) {
        let messages = realistic(ticks);
        let (mut bytes, _) = stream(&messages);
        let mut positions = Vec::new();
        for (index, flip) in &hits {
            let at = index.index(bytes.len());
            bytes[at] ^= flip; // a flip ≠ 0 always changes the byte
            positions.push(at);
        }
        positions.sort_unstable();
        positions.dedup();
        let mut decoder = Decoder::new();
        let got = decode_chunked(&mut decoder, &bytes, &[5, 100]);
        prop_assert!(is_subsequence(&got, &messages));
        prop_assert!(messages.len() - got.len() <= 2 * positions.len());
    }
}

/// The recovery figure: corrupt every byte of a stream, one at a time, with several values,
/// and count the frames lost. The bound is 2.
#[test]
fn any_single_corrupted_byte_costs_at_most_two_frames() {
    let messages = realistic(60);
    let (bytes, _) = stream(&messages);
    let mut histogram = [0usize; 4];
    let mut worst = 0;
    for at in 0..bytes.len() {
        for value in [
            0x00,
            0x01,
            0x02,
            0x7F,
            0xFF,
            bytes[at] ^ 0x80,
            bytes[at].wrapping_add(1),
        ] {
            if value == bytes[at] {
                continue;
            }
            let mut corrupted = bytes.clone();
            corrupted[at] = value;
            let mut decoder = Decoder::new();
            let got = decode_chunked(&mut decoder, &corrupted, &[64]);
            assert!(
                is_subsequence(&got, &messages),
                "byte {at} = {value:#04x} produced a bogus message"
            );
            let lost = messages.len() - got.len();
            worst = worst.max(lost);
            histogram[lost.min(3)] += 1;
        }
    }
    println!(
        "single-byte corruption over {} cases: lost 0: {}, 1: {}, 2: {}, >2: {}; worst {worst}",
        histogram.iter().sum::<usize>(),
        histogram[0],
        histogram[1],
        histogram[2],
        histogram[3]
    );
    assert!(worst <= 2);
}

#[test]
fn counters_count_damage_and_gaps() {
    let mut decoder = Decoder::new();
    // Oversize: 200 non-zero bytes, then a delimiter; then a good frame.
    let mut bytes = vec![0x55; 200];
    bytes.push(0);
    let (good, _) = stream(&[
        sample(0),
        sample(1),
        sample(2),
        sample(5),
        sample(5),
        sample(6),
    ]);
    bytes.extend_from_slice(&good);
    // A CRC error: a valid frame with one data byte changed.
    let (mut bad, _) = stream(&[sample(7)]);
    bad[3] ^= 0x10;
    bytes.extend_from_slice(&bad);
    // Wrap-around is not a gap.
    let (wrap, _) = stream(&[sample(254), sample(255), sample(0), raw(10), raw(12)]);
    bytes.extend_from_slice(&wrap);
    let got = decode_chunked(&mut decoder, &bytes, &[3]);
    assert_eq!(got.len(), 11);
    let s = decoder.stats();
    assert_eq!(s.oversize_frames, 1);
    assert_eq!(s.crc_errors, 1);
    assert_eq!(s.duplicate_samples, 1);
    // 2→5 misses 3 and 4; 6→254 misses 7..=253 (247 samples, one of them the CRC-damaged 7).
    assert_eq!(s.missed_samples, 2 + 247);
    assert_eq!(s.missed_raw_samples, 1);
    assert_eq!(s.messages, 11);

    // A hello restarts sequence tracking (the board rebooted).
    let mut decoder = Decoder::new();
    let hello = Message::Hello(Hello {
        protocol_version: PROTOCOL_VERSION,
        firmware: FirmwareVersion::default(),
        board_id: BoardId::default(),
        sensors: Sensors::EMPTY,
        rate_hz: 0,
        max_rate_hz: 200,
        streams: Streams::EMPTY,
        scales: RawScales::default(),
        name: Name::default(),
    });
    let (bytes, _) = stream(&[sample(100), hello, sample(0)]);
    decode_chunked(&mut decoder, &bytes, &[100]);
    assert_eq!(decoder.stats().missed_samples, 0);
}

#[test]
fn frame_decoder_reports_each_failure_kind() {
    let mut frames = FrameDecoder::new();
    let mut input: &[u8] = &[0x00, 0x00, 0x05, 0x01, 0x00, 0x02, 0x01, 0x00];
    // 0x05 0x01: block runs past the end → Cobs. 0x02 0x01: one byte → TooShort.
    assert_eq!(
        frames.feed(&mut input).map(|r| r.err()),
        Some(Some(FrameError::Cobs))
    );
    assert_eq!(frames.last_encoded(), &[0x05, 0x01]);
    assert_eq!(
        frames.feed(&mut input).map(|r| r.err()),
        Some(Some(FrameError::TooShort))
    );
    assert_eq!(frames.feed(&mut input), None);
    assert!(input.is_empty());
}

#[test]
fn an_intact_unknown_command_can_be_nacked() {
    // A future command type 0xC0 with id 9 and two body bytes, framed correctly.
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = encode_payload_frame(&[0xC0, 9, 1, 2], &mut buf).unwrap();
    let mut decoder = Decoder::new();
    let mut input = &buf[..n];
    let Some(Err(DecodeError::Message(error))) = decoder.feed(&mut input) else {
        panic!("expected a message error");
    };
    let payload = decoder.last_payload().unwrap();
    assert_eq!(
        Nack::for_rejected(payload, error),
        Some(Nack {
            command_id: 9,
            command_type: 0xC0,
            reason: NackReason::UnknownCommand
        })
    );
    // A malformed known command is Malformed; a damaged frame has no payload.
    let n = encode_payload_frame(&[msg_type::SET_TIME, 4, 1], &mut buf).unwrap();
    let mut input = &buf[..n];
    let Some(Err(DecodeError::Message(error))) = decoder.feed(&mut input) else {
        panic!("expected a message error");
    };
    assert_eq!(
        Nack::for_rejected(decoder.last_payload().unwrap(), error).map(|n| n.reason),
        Some(NackReason::Malformed)
    );
    buf[2] ^= 1;
    let mut input = &buf[..n];
    assert_eq!(
        decoder.feed(&mut input),
        Some(Err(DecodeError::Frame(FrameError::Crc)))
    );
    assert_eq!(decoder.last_payload(), None);
    // Board → host types are never nacked.
    assert_eq!(
        Nack::for_rejected(&[msg_type::SAMPLE], MessageError::Empty),
        None
    );
}
