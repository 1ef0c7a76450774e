//! CRC-16/IBM-3740 (often called CRC-16/CCITT-FALSE), the per-frame check.
//!
//! Polynomial 0x1021 (x¹⁶ + x¹² + x⁵ + 1), initial value 0xFFFF, no input or output
//! reflection, no final XOR. The check value over the ASCII bytes `123456789` is 0x29B1.
//! Its Hamming distance is 4 for messages up to 4095 bytes, far above our 66-byte frames,
//! so every 1-, 2- and 3-bit error in a frame is caught.

/// The generator polynomial, without the implicit x¹⁶ term.
pub const CRC16_POLY: u16 = 0x1021;
/// The register's value before the first byte.
pub const CRC16_INIT: u16 = 0xFFFF;

/// One step of the bytewise algorithm for every possible top byte, built at compile time.
const TABLE: [u16; 256] = {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ CRC16_POLY
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// Two bytes at a time: by linearity, `TABLE2[a] ^ TABLE[lo ^ b1]` equals two steps of the
/// bytewise algorithm, where `a = (crc >> 8) ^ b0` and `lo = crc & 0xFF`; the two lookups
/// are independent, which halves the dependency chain (the decoder's hot path).
const TABLE2: [u16; 256] = {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let t = TABLE[i];
        table[i] = ((t & 0xFF) << 8) ^ TABLE[(t >> 8) as usize];
        i += 1;
    }
    table
};

/// CRC-16/IBM-3740 of `data`.
///
/// ```
/// assert_eq!(ubk_proto::crc16(b"123456789"), 0x29B1);
/// ```
pub fn crc16(data: &[u8]) -> u16 {
    let mut crc = CRC16_INIT;
    let mut pairs = data.chunks_exact(2);
    for pair in &mut pairs {
        let a = (crc >> 8) as u8 ^ pair[0];
        let lo = crc as u8 ^ pair[1];
        crc = TABLE2[usize::from(a)] ^ TABLE[usize::from(lo)];
    }
    for &byte in pairs.remainder() {
        crc = (crc << 8) ^ TABLE[usize::from((crc >> 8) as u8 ^ byte)];
    }
    crc
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bitwise definition, to pin the table against.
    fn crc16_bitwise(data: &[u8]) -> u16 {
        let mut crc = CRC16_INIT;
        for &byte in data {
            crc ^= u16::from(byte) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 {
                    (crc << 1) ^ CRC16_POLY
                } else {
                    crc << 1
                };
            }
        }
        crc
    }

    #[test]
    fn check_value() {
        assert_eq!(crc16(b"123456789"), 0x29B1);
        assert_eq!(crc16(b""), 0xFFFF);
    }

    proptest::proptest! {
        #[test]
        fn table_matches_bitwise(data in proptest::collection::vec(proptest::num::u8::ANY, 0..100)) {
            proptest::prop_assert_eq!(crc16(&data), crc16_bitwise(&data));
        }
    }
}
