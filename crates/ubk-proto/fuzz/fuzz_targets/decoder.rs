//! Fuzz the streaming decoder: any bytes, any chunking.
//!
//! Checks, beyond "never panics": every byte is accounted for, every frame is counted once,
//! and every message the decoder accepts re-encodes to a frame that decodes to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use ubk_proto::{Decoder, MAX_FRAME_LEN, Message, encode_frame};

fuzz_target!(|data: &[u8]| {
    // The first byte picks the chunk size, so the fuzzer explores chunk boundaries too.
    let Some((&chunk, bytes)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);
    let mut decoder = Decoder::new();
    let mut results = 0u64;
    for mut part in bytes.chunks(chunk) {
        while let Some(result) = decoder.feed(&mut part) {
            results += 1;
            if let Ok(message) = result {
                check_reencodes(&message);
            }
        }
    }
    let stats = decoder.stats();
    assert_eq!(stats.bytes, bytes.len() as u64);
    let counted = u64::from(stats.messages)
        + u64::from(stats.damaged_frames())
        + u64::from(stats.bad_messages);
    assert_eq!(counted, results);

    // The payload parser alone, on the raw input.
    if let Ok(message) = Message::decode_payload(bytes) {
        check_reencodes(&message);
    }
});

fn check_reencodes(message: &Message) {
    let mut frame = [0u8; MAX_FRAME_LEN];
    let Ok(n) = encode_frame(message, &mut frame) else {
        panic!("an accepted message failed to encode: {message:?}");
    };
    let mut decoder = Decoder::new();
    let mut input = &frame[..n];
    assert_eq!(decoder.feed(&mut input), Some(Ok(*message)));
}
