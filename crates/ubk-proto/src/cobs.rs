//! Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999): removes every 0x00 from a
//! frame so that 0x00 can delimit frames.
//!
//! The encoded form is a sequence of blocks. Each block starts with a code byte `n`
//! (1..=255) followed by `n − 1` non-zero data bytes. A block with `n < 255` stands for its
//! data followed by one 0x00, except the last block of the frame, whose implied 0x00 is
//! dropped; a block with `n = 255` stands for its 254 data bytes alone. Encoding `len` bytes
//! costs at most `1 + len / 254` extra bytes: exactly one for every ubk frame.

use core::fmt;

/// Why COBS encoding or decoding failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[non_exhaustive]
pub enum CobsError {
    /// The output buffer is too small for the result.
    BufferTooSmall,
    /// The input is not valid COBS: a 0x00 byte, or a block running past the end.
    Invalid,
}

impl fmt::Display for CobsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BufferTooSmall => f.write_str("COBS output buffer too small"),
            Self::Invalid => f.write_str("invalid COBS data"),
        }
    }
}

impl core::error::Error for CobsError {}

/// The largest encoded size of `len` input bytes.
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// COBS-encodes `input` into `out` (no delimiter appended); returns the encoded length.
pub fn encode(input: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    if out.len() < max_encoded_len(input.len()) {
        return Err(CobsError::BufferTooSmall);
    }
    let mut code_at = 0;
    let mut next = 1;
    let mut code: u8 = 1;
    for &byte in input {
        if byte == 0 {
            out[code_at] = code;
            code_at = next;
            next += 1;
            code = 1;
        } else {
            out[next] = byte;
            next += 1;
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = next;
                next += 1;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    Ok(next)
}

/// Decodes one COBS frame (without its delimiter) into `out`; returns the decoded length.
///
/// A 0x00 anywhere in `input` makes it invalid.
pub fn decode(input: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    if input.contains(&0) {
        return Err(CobsError::Invalid);
    }
    decode_zero_free(input, out)
}

/// [`decode`] for input already known to hold no 0x00 (the frame decoder splits on 0x00).
pub(crate) fn decode_zero_free(input: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    let mut at = 0;
    let mut written = 0;
    while at < input.len() {
        let code = usize::from(input[at]);
        if code == 0 {
            return Err(CobsError::Invalid);
        }
        at += 1;
        let data_len = code - 1;
        let data = input.get(at..at + data_len).ok_or(CobsError::Invalid)?;
        let dest = out
            .get_mut(written..written + data_len)
            .ok_or(CobsError::BufferTooSmall)?;
        dest.copy_from_slice(data);
        at += data_len;
        written += data_len;
        if code != 0xFF && at < input.len() {
            *out.get_mut(written).ok_or(CobsError::BufferTooSmall)? = 0;
            written += 1;
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn roundtrip(input: &[u8]) -> usize {
        let mut enc = [0u8; 1200];
        let mut dec = [0u8; 1200];
        let n = encode(input, &mut enc).unwrap();
        assert!(!enc[..n].contains(&0));
        assert!(n <= max_encoded_len(input.len()));
        let m = decode(&enc[..n], &mut dec).unwrap();
        assert_eq!(&dec[..m], input);
        n
    }

    #[test]
    fn known_vectors() {
        // Examples from the COBS paper / common references.
        let mut enc = [0u8; 16];
        let n = encode(&[0x00], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x01, 0x01]);
        let n = encode(&[0x00, 0x00], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x01, 0x01, 0x01]);
        let n = encode(&[0x11, 0x22, 0x00, 0x33], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x03, 0x11, 0x22, 0x02, 0x33]);
        let n = encode(&[0x11, 0x00, 0x00, 0x00], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x02, 0x11, 0x01, 0x01, 0x01]);
        let n = encode(&[], &mut enc).unwrap();
        assert_eq!(&enc[..n], &[0x01]);
    }

    #[test]
    fn long_runs() {
        let run: [u8; 600] = core::array::from_fn(|i| (i % 255 + 1) as u8);
        for len in [253, 254, 255, 508, 600] {
            roundtrip(&run[..len]);
        }
    }

    #[test]
    fn rejects_bad_input() {
        let mut out = [0u8; 8];
        assert_eq!(decode(&[0x05, 0x01], &mut out), Err(CobsError::Invalid));
        assert_eq!(decode(&[0x02, 0x00], &mut out), Err(CobsError::Invalid));
        assert_eq!(
            decode(&[0x09, 1, 2, 3, 4, 5, 6, 7, 8], &mut out[..7]),
            Err(CobsError::BufferTooSmall)
        );
        assert_eq!(
            encode(&[1, 2, 3], &mut out[..3]),
            Err(CobsError::BufferTooSmall)
        );
    }

    proptest! {
        #[test]
        fn roundtrips(input in proptest::collection::vec(any::<u8>(), 0..1000)) {
            roundtrip(&input);
        }

        #[test]
        fn decode_never_panics(input in proptest::collection::vec(any::<u8>(), 0..300)) {
            let mut out = [0u8; 64];
            let _ = decode(&input, &mut out);
        }
    }
}
