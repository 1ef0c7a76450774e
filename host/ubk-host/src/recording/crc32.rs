//! CRC-32/ISO-HDLC (the zlib/PNG CRC), guarding each record.
//!
//! Reflected polynomial 0xEDB88320, initial value 0xFFFFFFFF, final XOR 0xFFFFFFFF;
//! check value over ASCII `123456789` is 0xCBF43926.
//!
//! Computed eight bytes at a time ("slicing by 8"): `TABLES[k][b]` is the CRC contribution
//! of byte `b` followed by `k` zero bytes, so eight table look-ups, independent of each
//! other, replace eight dependent steps of the byte-wise loop. The reader checks the CRC of
//! every record of a recording, so this is on the path of every offline solve.

/// `TABLES[0]` is the byte-wise table; `TABLES[k][b]` advances `TABLES[k − 1][b]` over one
/// more zero byte.
const TABLES: [[u32; 256]; 8] = {
    let mut tables = [[0u32; 256]; 8];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u32;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0xEDB8_8320
            } else {
                crc >> 1
            };
            bit += 1;
        }
        tables[0][i] = crc;
        i += 1;
    }
    let mut k = 1;
    while k < 8 {
        let mut i = 0;
        while i < 256 {
            let previous = tables[k - 1][i];
            tables[k][i] = (previous >> 8) ^ tables[0][(previous & 0xFF) as usize];
            i += 1;
        }
        k += 1;
    }
    tables
};

/// A running CRC-32.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Crc32(u32);

impl Crc32 {
    pub(crate) fn new() -> Self {
        Self(0xFFFF_FFFF)
    }

    pub(crate) fn update(mut self, data: &[u8]) -> Self {
        let t = &TABLES;
        let mut blocks = data.chunks_exact(8);
        for b in &mut blocks {
            let lo = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) ^ self.0;
            let hi = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
            let byte = |word: u32, k: u32| ((word >> (8 * k)) & 0xFF) as usize;
            self.0 = t[7][byte(lo, 0)]
                ^ t[6][byte(lo, 1)]
                ^ t[5][byte(lo, 2)]
                ^ t[4][byte(lo, 3)]
                ^ t[3][byte(hi, 0)]
                ^ t[2][byte(hi, 1)]
                ^ t[1][byte(hi, 2)]
                ^ t[0][byte(hi, 3)];
        }
        for &byte in blocks.remainder() {
            self.0 = (self.0 >> 8) ^ t[0][usize::from(self.0 as u8 ^ byte)];
        }
        self
    }

    pub(crate) fn finish(self) -> u32 {
        self.0 ^ 0xFFFF_FFFF
    }
}

#[cfg(test)]
mod tests {
    use super::Crc32;

    /// The CRC bit by bit, straight from the definition.
    fn bitwise(data: &[u8]) -> u32 {
        let mut crc = 0xFFFF_FFFFu32;
        for &byte in data {
            crc ^= u32::from(byte);
            for _ in 0..8 {
                crc = if crc & 1 != 0 {
                    (crc >> 1) ^ 0xEDB8_8320
                } else {
                    crc >> 1
                };
            }
        }
        crc ^ 0xFFFF_FFFF
    }

    #[test]
    fn check_value() {
        assert_eq!(Crc32::new().update(b"123456789").finish(), 0xCBF4_3926);
        assert_eq!(
            Crc32::new().update(b"1234").update(b"56789").finish(),
            0xCBF4_3926
        );
    }

    #[test]
    fn every_length_and_split_is_the_bitwise_crc() {
        // Pseudo-random bytes (a linear congruential sequence).
        let data: Vec<u8> = (0u32..300)
            .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
            .collect();
        for len in 0..data.len() {
            let want = bitwise(&data[..len]);
            assert_eq!(Crc32::new().update(&data[..len]).finish(), want, "{len}");
            let split = len / 3;
            let two = Crc32::new()
                .update(&data[..split])
                .update(&data[split..len])
                .finish();
            assert_eq!(two, want, "{len} split at {split}");
        }
    }
}
