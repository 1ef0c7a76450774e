//! Writing export text fast: numbers with a fixed number of decimals appended to a reused
//! byte buffer, handed to the writer in large blocks.
//!
//! The exports used `write!(row, "{v:.6}")`: the standard library formats a fixed number of
//! decimals exactly (the decimal nearest the binary value, ties to even), which costs about
//! 100–200 ns a number (Grisu's exact mode, falling back to big-number arithmetic). An
//! export row has up to 75 numbers, so formatting was most of an export's time.
//! [`push_fixed`] writes the very same bytes in a fraction of that: it scales the value by
//! `10^d` in floating point and rounds to an integer, and falls back to the standard library
//! whenever that rounding could differ from the exact one (see [`push_fixed`]). The files
//! are therefore byte for byte what they were, and OpenSim, pandas and numpy read them as
//! before.

use std::io::Write;

/// `10^d` for the decimals [`push_fixed`] formats itself; every one is exact in an `f64`.
const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];

/// The scaled magnitudes `|value · 10^d|` formatted on the fast path are below 2^52: there
/// every half-integer is an `f64`, and an integer converts to `u64` exactly.
const FAST_LIMIT: f64 = 4_503_599_627_370_496.0;

/// Appends `value` with `decimals` digits after the point: the same bytes as
/// `format!("{value:.decimals$}")` (a `-` for every negative value, `-0.000` included; `NaN`
/// and `inf` as the standard library writes them).
///
/// The fast path: `p = fl(|value| · 10^d)` is the exact product rounded once (`10^d` is
/// exact), and rounding is monotonic, so where `p` lies strictly between `n − 1/2` and
/// `n + 1/2` (both `f64`s) the exact product does too: its nearest integer is `n`, the digits
/// the standard library writes. Only when `p` is exactly a half-integer may the exact
/// product be on either side of it, or be the tie itself (which the standard library rounds
/// to even); that case, a magnitude of 2^52 or more, a value not finite, or more than 9
/// decimals, is left to the standard library.
pub(super) fn push_fixed(buf: &mut Vec<u8>, value: f64, decimals: usize) {
    if let Some(&scale) = POW10.get(decimals) {
        // Rounding is symmetric: the magnitude is rounded, the sign written apart.
        let p = value.abs() * scale;
        // False for NaN and infinities too.
        if p < FAST_LIMIT {
            // Truncation and the remainder are exact below 2^52 (no call to `round`).
            let whole = p as u64;
            let fraction = p - whole as f64;
            if fraction != 0.5 {
                if value.is_sign_negative() {
                    buf.push(b'-');
                }
                let n = whole + u64::from(fraction > 0.5);
                // The exports' own decimals get a split by a constant and eight digits at
                // once ([`push_split`]); any other count the digit loop.
                match decimals {
                    3 => push_split::<3>(buf, n),
                    4 => push_split::<4>(buf, n),
                    5 => push_split::<5>(buf, n),
                    6 => push_split::<6>(buf, n),
                    8 => push_split::<8>(buf, n),
                    _ => push_scaled(buf, n, decimals),
                }
                return;
            }
        }
    }
    // Writing to a `Vec` cannot fail.
    let _ = write!(buf, "{value:.decimals$}");
}

/// The eight decimal digits of `x` (below 10^8, leading zeros included), as ASCII bytes in
/// the order they are written when the `u64` is stored little-endian: the digits are split
/// in SIMD-within-a-register fashion, 4 + 4, then 2 + 2 per half, then 1 + 1 per pair, each
/// split a multiply and shift exact over its range (`⌊y·5243 / 2^19⌋ = ⌊y / 100⌋` for
/// `y < 10^4`, `⌊z·103 / 2^10⌋ = ⌊z / 10⌋` for `z < 100`), the lanes wide enough that no
/// product reaches the next lane.
fn eight_digits(x: u32) -> u64 {
    let x = u64::from(x);
    let halves = (x / 10_000) | ((x % 10_000) << 32);
    let hundreds = ((halves * 5243) >> 19) & 0x0000_007F_0000_007F;
    let pairs = hundreds | ((halves - 100 * hundreds) << 16);
    let tens = ((pairs * 103) >> 10) & 0x000F_000F_000F_000F;
    let digits = tens | ((pairs - 10 * tens) << 8);
    digits | 0x3030_3030_3030_3030
}

/// Appends `n / 10^D` with `D` (1 to 8) digits after the point, as [`push_scaled`] does: the
/// whole part and the fraction split by the constant `10^D`, the fraction's `D` digits
/// written at once (one eight-byte store, cut back), a whole part below 1000 from the pair
/// table.
fn push_split<const D: u32>(buf: &mut Vec<u8>, n: u64) {
    const { assert!(D >= 1 && D <= 8) };
    let unit = 10u64.pow(D);
    let whole = n / unit;
    // Below 10^D ≤ 10^8.
    let fraction = (n - whole * unit) as u32;
    match whole {
        0..=9 => buf.push(b'0' + whole as u8),
        10..=99 => {
            let i = 2 * whole as usize;
            buf.extend_from_slice(&PAIRS[i..i + 2]);
        }
        100..=999 => {
            buf.push(b'0' + (whole / 100) as u8);
            let i = 2 * (whole % 100) as usize;
            buf.extend_from_slice(&PAIRS[i..i + 2]);
        }
        _ => push_scaled(buf, whole, 0),
    }
    buf.push(b'.');
    // The fraction's eight digits begin with 8 − D zeros: drop them, write eight bytes,
    // keep the first D.
    let digits = eight_digits(fraction) >> (8 * (8 - D));
    let len = buf.len();
    buf.extend_from_slice(&digits.to_le_bytes());
    buf.truncate(len + D as usize);
}

/// The two-digit numbers `00` to `99`, back to back: digits are written two at a time.
const PAIRS: [u8; 200] = {
    let mut pairs = [0u8; 200];
    let mut i = 0;
    while i < 100 {
        pairs[2 * i] = b'0' + (i / 10) as u8;
        pairs[2 * i + 1] = b'0' + (i % 10) as u8;
        i += 1;
    }
    pairs
};

/// Appends `n / 10^decimals` with `decimals` digits after the point (no point for 0), at
/// least one digit before it.
fn push_scaled(buf: &mut Vec<u8>, mut n: u64, decimals: usize) {
    // u64 has at most 20 digits, plus the point and a leading zero.
    let mut digits = [0u8; 24];
    let mut at = digits.len();
    let pair = |digits: &mut [u8; 24], at: &mut usize, two: u64| {
        *at -= 2;
        let i = 2 * two as usize;
        digits[*at..*at + 2].copy_from_slice(&PAIRS[i..i + 2]);
    };
    let mut left = decimals;
    while left >= 2 {
        pair(&mut digits, &mut at, n % 100);
        n /= 100;
        left -= 2;
    }
    if left == 1 {
        at -= 1;
        digits[at] = b'0' + (n % 10) as u8;
        n /= 10;
    }
    if decimals > 0 {
        at -= 1;
        digits[at] = b'.';
    }
    while n >= 100 {
        pair(&mut digits, &mut at, n % 100);
        n /= 100;
    }
    if n >= 10 {
        pair(&mut digits, &mut at, n);
    } else {
        at -= 1;
        digits[at] = b'0' + n as u8;
    }
    buf.extend_from_slice(&digits[at..]);
}

/// How many bytes [`Rows`] gathers before handing them to its writer.
const BLOCK_BYTES: usize = 64 * 1024;

/// The room a cell is written into in place ([`fixed_in_place`]): a separator, a sign, at
/// most eight digits before the point, the point and an eight-byte store of the fraction's
/// digits (19 bytes), rounded up.
const CELL_ROOM: usize = 32;

/// The magnitudes `|value · 10^d|` [`fixed_in_place`] rounds itself: below 2^51, adding
/// [`ROUNDING_BIAS`] lands in `[2^52, 2^53)`, where the `f64`s are exactly the integers.
const IN_PLACE_LIMIT: f64 = 2_251_799_813_685_248.0;

/// 2^52: `fl(p + 2^52)` is `2^52` plus `p` rounded to an integer (ties to even), and its
/// bits minus this one's are that integer.
const ROUNDING_BIAS: f64 = 4_503_599_627_370_496.0;

/// `value` with `D` (1 to 8) decimals written at the start of `room`, the same bytes as
/// [`push_fixed`] (so as `format!("{value:.D$}")`), and their count; `None`, with nothing
/// meant to be kept, for a tie, a magnitude of [`IN_PLACE_LIMIT`] or more, a value not
/// finite, or a whole part of more than eight digits (the caller then formats the cell the
/// general way).
///
/// The same rounding as [`push_fixed`] (see there why it is exact), done without a float to
/// integer conversion: `m = fl(p + 2^52)` holds `r`, the integer nearest `p` (a tie rounded
/// to even), in its low bits; `p − r` is exact (Sterbenz), so `|p − r| = 1/2` finds every
/// tie, left to the general path as there. Written into a buffer of known room with
/// fixed-offset stores: the sign byte is always stored and only counted when negative, and
/// the fraction is one eight-byte store (for up to six decimals and a one-digit whole part,
/// the whole digit, the point and the fraction together).
///
/// With `lead` 1, the number starts at `room[1]` (`room[0]` holds a separator the caller
/// wrote) and the count includes it.
#[inline(always)]
fn fixed_in_place<const D: u32>(
    room: &mut [u8; CELL_ROOM],
    value: f64,
    lead: usize,
) -> Option<usize> {
    const { assert!(D >= 1 && D <= 8) };
    let p = value.abs() * POW10[D as usize];
    // False for NaN and infinities too.
    let in_range = p < IN_PLACE_LIMIT;
    if !in_range {
        return None;
    }
    let biased = p + ROUNDING_BIAS;
    if (p - (biased - ROUNDING_BIAS)).abs() == 0.5 {
        return None;
    }
    let n = biased.to_bits() - ROUNDING_BIAS.to_bits();
    let unit = 10u64.pow(D);
    room[lead] = b'-';
    let at = lead + usize::from(value.is_sign_negative());
    if D <= 6 && n < 10 * unit {
        // A whole part of one digit (most cells: radians, metres, confidences): its digit
        // and the fraction's D are n's last D + 1 digits, one split for all of them, the
        // point put in after the first byte (D + 2 ≤ 8 bytes).
        let word = eight_digits(n as u32) >> (8 * (7 - D));
        let word = (word & 0xFF) | u64::from(b'.') << 8 | (word & !0xFF) << 8;
        room[at..at + 8].copy_from_slice(&word.to_le_bytes());
        return Some(at + D as usize + 2);
    }
    let whole = n / unit;
    // Below 10^D ≤ 10^8.
    let fraction = (n - whole * unit) as u32;
    let mut at = at;
    match whole {
        0..=9 => {
            room[at] = b'0' + whole as u8;
            at += 1;
        }
        10..=99 => {
            let i = 2 * whole as usize;
            room[at..at + 2].copy_from_slice(&PAIRS[i..i + 2]);
            at += 2;
        }
        100..=99_999_999 => {
            // The eight digits, their leading zeros shifted out.
            let digits = 3
                + usize::from(whole >= 1_000)
                + usize::from(whole >= 10_000)
                + usize::from(whole >= 100_000)
                + usize::from(whole >= 1_000_000)
                + usize::from(whole >= 10_000_000);
            let word = eight_digits(whole as u32) >> (8 * (8 - digits));
            room[at..at + 8].copy_from_slice(&word.to_le_bytes());
            at += digits;
        }
        _ => return None,
    }
    room[at] = b'.';
    at += 1;
    // The fraction's eight digits begin with 8 − D zeros: drop them, store eight bytes,
    // count the first D.
    let word = eight_digits(fraction) >> (8 * (8 - D));
    room[at..at + 8].copy_from_slice(&word.to_le_bytes());
    Some(at + D as usize)
}

/// Rows of an export, gathered in one reused buffer and handed to a writer in blocks of
/// about [`BLOCK_BYTES`]: no allocation per row or cell, and few calls into the writer (which
/// may be a caller's unbuffered one). The writer is passed where the rows are handed over
/// ([`Rows::end_row`], [`Rows::finish`]), so that one `Rows` can serve a writer it does not
/// borrow for its whole life (an export written frame by frame).
///
/// The buffer is kept longer than its text, the rest zeros: numbers are written in place
/// into the room after the text ([`fixed_in_place`]), with no capacity check per byte.
pub(super) struct Rows {
    /// `buf[..at]` is the text not yet written (the row being built at its end); the bytes
    /// after it are room to write into, at least [`CELL_ROOM`] of them.
    buf: Vec<u8>,
    /// The end of the text in `buf`.
    at: usize,
    /// The few cells formatted the general way go through here.
    slow: Vec<u8>,
}

impl Rows {
    /// No rows yet.
    pub(super) fn new() -> Self {
        Self {
            buf: vec![0; BLOCK_BYTES + 4096],
            at: 0,
            slow: Vec::new(),
        }
    }

    /// The text gathered and not yet written.
    #[cfg(test)]
    pub(super) fn pending(&self) -> &[u8] {
        &self.buf[..self.at]
    }

    /// Makes room for `n` more bytes after the text (a row longer than the buffer's slack).
    #[cold]
    fn grow(&mut self, n: usize) {
        let len = (self.at + n).max(2 * self.buf.len());
        self.buf.resize(len, 0);
    }

    /// The [`CELL_ROOM`] bytes after the text.
    #[inline(always)]
    fn room(&mut self) -> Option<&mut [u8; CELL_ROOM]> {
        if self.buf.len() - self.at < CELL_ROOM {
            self.grow(CELL_ROOM);
        }
        let room = self.buf.get_mut(self.at..)?;
        room.first_chunk_mut::<CELL_ROOM>()
    }

    /// Appends `value` with `decimals`: the same bytes as [`push_fixed`] (and so as
    /// `format!("{value:.decimals$}")`), written in place for the exports' decimal counts.
    /// Always inlined: the exports pass constant decimals, so the `match` goes away.
    #[inline(always)]
    pub(super) fn fixed(&mut self, value: f64, decimals: usize) {
        self.fixed_after(None, value, decimals);
    }

    /// [`Rows::byte`] then [`Rows::fixed`]: a separator and a number, with one check of the
    /// room.
    #[inline(always)]
    pub(super) fn separated_fixed(&mut self, separator: u8, value: f64, decimals: usize) {
        self.fixed_after(Some(separator), value, decimals);
    }

    #[inline(always)]
    fn fixed_after(&mut self, separator: Option<u8>, value: f64, decimals: usize) {
        let lead = usize::from(separator.is_some());
        let used = match self.room() {
            Some(room) => {
                if let Some(b) = separator {
                    room[0] = b;
                }
                match decimals {
                    3 => fixed_in_place::<3>(room, value, lead),
                    4 => fixed_in_place::<4>(room, value, lead),
                    5 => fixed_in_place::<5>(room, value, lead),
                    6 => fixed_in_place::<6>(room, value, lead),
                    8 => fixed_in_place::<8>(room, value, lead),
                    _ => None,
                }
            }
            None => None,
        };
        match used {
            Some(n) => self.at += n,
            None => {
                if let Some(b) = separator {
                    self.byte(b);
                }
                self.fixed_general(value, decimals);
            }
        }
    }

    /// [`Rows::fixed`] through [`push_fixed`]: other decimal counts, ties, large values and
    /// values that are not finite.
    #[cold]
    fn fixed_general(&mut self, value: f64, decimals: usize) {
        let mut slow = std::mem::take(&mut self.slow);
        slow.clear();
        push_fixed(&mut slow, value, decimals);
        self.bytes(&slow);
        self.slow = slow;
    }

    /// Appends `bytes` as they are.
    #[inline]
    pub(super) fn bytes(&mut self, bytes: &[u8]) {
        if self.buf.len() - self.at < bytes.len() + CELL_ROOM {
            self.grow(bytes.len() + CELL_ROOM);
        }
        if let Some(room) = self.buf.get_mut(self.at..self.at + bytes.len()) {
            room.copy_from_slice(bytes);
            self.at += bytes.len();
        }
    }

    /// Appends `text` as it is.
    pub(super) fn text(&mut self, text: &str) {
        self.bytes(text.as_bytes());
    }

    /// Appends one byte (a separator).
    #[inline]
    pub(super) fn byte(&mut self, byte: u8) {
        if let Some(room) = self.room() {
            room[0] = byte;
            self.at += 1;
        }
    }

    /// Ends the row with a newline, and writes the gathered rows to `out` once there are
    /// many.
    pub(super) fn end_row(&mut self, out: &mut dyn Write) -> std::io::Result<()> {
        self.byte(b'\n');
        if self.at >= BLOCK_BYTES {
            self.flush(out)?;
        }
        Ok(())
    }

    /// Writes the gathered text to `out`.
    pub(super) fn flush(&mut self, out: &mut dyn Write) -> std::io::Result<()> {
        out.write_all(&self.buf[..self.at])?;
        self.at = 0;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// `value` through [`Rows::fixed`] (in place where it can) and through [`push_fixed`]:
    /// both must give the same text.
    fn fixed(value: f64, decimals: usize) -> String {
        let mut buf = Vec::new();
        push_fixed(&mut buf, value, decimals);
        let pushed = String::from_utf8(buf).unwrap();
        let mut rows = Rows::new();
        rows.fixed(value, decimals);
        rows.separated_fixed(b',', value, decimals);
        let in_place = String::from_utf8(rows.pending().to_vec()).unwrap();
        assert_eq!(
            in_place,
            format!("{pushed},{pushed}"),
            "{value:e} with {decimals} decimals"
        );
        pushed
    }

    fn assert_as_std(value: f64, decimals: usize) {
        assert_eq!(
            fixed(value, decimals),
            format!("{value:.decimals$}"),
            "{value:e} with {decimals} decimals"
        );
    }

    #[test]
    fn carries_into_the_whole_part_and_every_whole_length_are_as_the_standard_library() {
        // 0.9999995 and its kin round up into the next whole number (or not, on either side
        // of the tie); whole parts of one to ten digits take each branch of the in-place
        // writer, the last two its fallback.
        for decimals in [3, 4, 5, 6, 8] {
            let half_ulp = 0.5 / POW10[decimals];
            for whole in [0.0, 9.0, 99.0, 999.0, 9_999.0, 99_999_999.0, 999_999_999.0] {
                let edge = whole + 1.0 - half_ulp;
                let mut below = edge;
                let mut above = edge;
                for _ in 0..3 {
                    for v in [below, above, -below, -above] {
                        assert_as_std(v, decimals);
                    }
                    below = below.next_down();
                    above = above.next_up();
                }
            }
            let mut whole = 1.0;
            for _ in 0..12 {
                for v in [whole, whole + 0.123_456_789, whole * 7.654_321] {
                    assert_as_std(v, decimals);
                    assert_as_std(-v, decimals);
                }
                whole *= 10.0;
            }
        }
        // Around the magnitude the in-place writer rounds itself up to, for each count.
        for decimals in [3, 4, 5, 6, 8] {
            let limit = IN_PLACE_LIMIT / POW10[decimals];
            let mut below = limit;
            let mut above = limit;
            for _ in 0..3 {
                for v in [below, above, -below, -above] {
                    assert_as_std(v, decimals);
                }
                below = below.next_down();
                above = above.next_up();
            }
        }
        for v in [
            0.9999995,
            0.999_999_5,
            9.999_999_5,
            0.999_5,
            0.000_000_05,
            0.999_999_995,
        ] {
            for decimals in 0..=9 {
                assert_as_std(v, decimals);
                assert_as_std(-v, decimals);
            }
        }
    }

    #[test]
    fn a_row_longer_than_the_buffer_slack_is_written_whole() {
        let mut out = Vec::new();
        let mut rows = Rows::new();
        let mut expected = String::new();
        // One row of about 200 kB, with cells of every kind, then a short one.
        for i in 0..20_000 {
            let v = f64::from(i) * -1.234_567_1;
            rows.fixed(v, 6);
            rows.byte(b',');
            rows.text("ab");
            rows.fixed(f64::NAN, 3);
            expected.push_str(&format!("{v:.6},ab{:.3}", f64::NAN));
        }
        rows.end_row(&mut out).unwrap();
        rows.fixed(0.5, 3);
        rows.end_row(&mut out).unwrap();
        rows.flush(&mut out).unwrap();
        expected.push_str("\n0.500\n");
        assert_eq!(String::from_utf8(out).unwrap(), expected);
    }

    #[test]
    fn ties_and_their_neighbours_round_as_the_standard_library() {
        // Exact ties round to even in std (0.125 → 0.12), and a value just off a decimal tie
        // may scale onto it exactly: the cases a rounded product could get wrong.
        for (decimals, &scale) in POW10.iter().enumerate() {
            for k in [0.0, 1.0, 2.0, 3.0, 12.0, 123_456.0, 4_503_599.0] {
                for tie in [(k + 0.5) / scale, -(k + 0.5) / scale] {
                    let mut below = tie;
                    let mut above = tie;
                    for _ in 0..4 {
                        assert_as_std(below, decimals);
                        assert_as_std(above, decimals);
                        below = below.next_down();
                        above = above.next_up();
                    }
                }
            }
        }
        for v in [
            0.125,
            0.375,
            2.5,
            0.5,
            1.5,
            0.0000005,
            1.0000005,
            0.000_000_000_5,
        ] {
            for decimals in 0..=9 {
                assert_as_std(v, decimals);
                assert_as_std(-v, decimals);
            }
        }
    }

    #[test]
    fn signs_zeros_extremes_and_non_finite_values_are_as_the_standard_library() {
        let specials = [
            0.0,
            -0.0,
            1e-9,
            -1e-9,
            -4e-7,
            f64::MIN_POSITIVE,
            -5e-324,
            f64::MAX,
            f64::MIN,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            FAST_LIMIT,
            FAST_LIMIT.next_down(),
            FAST_LIMIT / 1e6,
            (FAST_LIMIT / 1e6).next_up(),
            1e15,
            123_456_789.987_654_33,
        ];
        for v in specials {
            for decimals in 0..=12 {
                assert_as_std(v, decimals);
            }
        }
    }

    #[test]
    fn a_sweep_of_magnitudes_is_as_the_standard_library() {
        // Deterministic: a multiplicative sweep over 30 decades, both signs, with an
        // irrational step so the digits do not repeat.
        let mut v = 1e-12;
        while v < 1e18 {
            for decimals in [0, 1, 3, 4, 5, 6, 8, 9] {
                assert_as_std(v, decimals);
                assert_as_std(-v, decimals);
            }
            v *= 1.000_731_9;
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]

        #[test]
        fn any_value_is_as_the_standard_library(bits in any::<u64>(), decimals in 0usize..=10) {
            let v = f64::from_bits(bits);
            prop_assert_eq!(fixed(v, decimals), format!("{v:.decimals$}"));
        }

        #[test]
        fn export_range_values_are_as_the_standard_library(
            v in -2000.0f64..2000.0,
            decimals in 0usize..=9,
        ) {
            prop_assert_eq!(fixed(v, decimals), format!("{v:.decimals$}"));
        }

        #[test]
        fn values_of_any_magnitude_and_sign_are_as_the_standard_library(
            mantissa in -1.0f64..1.0,
            exponent in -14i32..=14,
            decimals in prop::sample::select(vec![3usize, 4, 5, 6, 8]),
        ) {
            // Log-uniform magnitudes from tiny (every digit zero, -0.000 for negatives) to
            // huge (past the in-place writer's eight whole digits).
            let v = mantissa * 10f64.powi(exponent);
            prop_assert_eq!(fixed(v, decimals), format!("{v:.decimals$}"));
        }
    }

    #[test]
    fn eight_digits_are_the_numbers_digits() {
        let digits = |x: u32| String::from_utf8(eight_digits(x).to_le_bytes().to_vec()).unwrap();
        let mut x = 0u32;
        while x < 100_000_000 {
            assert_eq!(digits(x), format!("{x:08}"));
            x += 9_973;
        }
        for x in [
            0, 1, 9, 10, 99, 100, 9_999, 10_000, 10_001, 99_999_999, 12_345_678,
        ] {
            assert_eq!(digits(x), format!("{x:08}"));
        }
    }

    #[test]
    fn rows_reach_the_writer_whole_and_in_order() {
        let mut out = Vec::new();
        let mut rows = Rows::new();
        for i in 0..20_000 {
            rows.text("r");
            rows.byte(b',');
            rows.fixed(f64::from(i) / 8.0, 3);
            rows.end_row(&mut out).unwrap();
        }
        rows.flush(&mut out).unwrap();
        let text = String::from_utf8(out).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 20_000);
        assert_eq!(lines[0], "r,0.000");
        assert_eq!(lines[19_999], format!("r,{:.3}", 19_999.0 / 8.0));
    }
}
