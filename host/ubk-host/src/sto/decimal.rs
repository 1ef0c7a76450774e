//! Parsing the plain decimals of an `.sto` (`-0.123456789`) fast, to the very `f64` that
//! `str::parse` gives.
//!
//! `str::parse::<f64>` is allocation-free and exact but general (exponents, `inf`, long
//! mantissas): about 40–60 ns a number, and a six-sensor row has 25. Files written by
//! OpenSense and by ubk hold only signs, digits and a point, with at most nine decimals. For
//! those, Clinger's fast path is exact: with the digits read as an integer `m < 2^53` and
//! `k ≤ 22` digits after the point, `m` and `10^k` are both exact `f64`s and one IEEE
//! division rounds `m / 10^k` correctly, which is what `str::parse` returns. Anything else
//! goes to `str::parse` itself.

/// `10^k` for `k ≤ 22`: every one is exact in an `f64`.
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Digits up to which the mantissa cannot overflow a `u64` (10^19 − 1 < 2^64).
const MAX_DIGITS: usize = 19;

/// The largest mantissa converted exactly: 2^53.
const MAX_EXACT: u64 = 1 << 53;

/// `cell` (surrounding whitespace ignored) as a number, exactly as
/// `cell.trim().parse::<f64>().ok()` reads it.
pub(super) fn parse(cell: &str) -> Option<f64> {
    fast(cell.as_bytes()).or_else(|| cell.trim().parse().ok())
}

/// The fast path: `-?digits*(.digits*)?` with at least one digit, at most
/// [`MAX_DIGITS`] digits, a mantissa of at most 2^53 and at most 22 decimals; `None` for
/// anything else (which may still be a number: the caller asks `str::parse`).
pub(super) fn fast(bytes: &[u8]) -> Option<f64> {
    fast_prefix(bytes)
        .filter(|&(_, used)| used == bytes.len())
        .map(|(value, _)| value)
}

/// [`fast`] on the cell at the start of `bytes`, which ends at the first `,` or tab (or at
/// the end): the number and the bytes it took. Any other byte that is not part of a plain
/// decimal gives `None`, as in [`fast`]. A row is read in one pass this way, without
/// cutting it into cells first.
///
/// The cell is read as its two runs of digits, before and after the point
/// ([`digit_run`]); the mantissa, the digit and decimal counts, and so the result, are those
/// of reading it one byte at a time.
#[inline]
pub(super) fn fast_prefix(bytes: &[u8]) -> Option<(f64, usize)> {
    let (negative, start) = match bytes.first() {
        Some(b'-') => (true, 1),
        _ => (false, 0),
    };
    // A quaternion component, the commonest cell: one whole digit and the point, read
    // without trying eight digits first.
    let mut run = match bytes.get(start..start + 2) {
        Some(&[d, b'.']) if d.is_ascii_digit() => Run {
            mantissa: u64::from(d - b'0'),
            digits: 1,
            end: start + 1,
        },
        _ => digit_run(bytes, Run::new(start))?,
    };
    let mut decimals = 0;
    if bytes.get(run.end) == Some(&b'.') {
        let whole_digits = run.digits;
        run = digit_run(
            bytes,
            Run {
                end: run.end + 1,
                ..run
            },
        )?;
        decimals = run.digits - whole_digits;
    }
    // The cell ends here: at a separator or the end, else it is not a plain decimal (a
    // second point, an exponent, a space, ...).
    if !matches!(bytes.get(run.end), None | Some(b',' | b'\t')) {
        return None;
    }
    if run.digits == 0 || run.mantissa > MAX_EXACT {
        return None;
    }
    let magnitude = run.mantissa as f64 / *POW10.get(decimals)?;
    Some((if negative { -magnitude } else { magnitude }, run.end))
}

/// The digits of a cell read so far.
#[derive(Debug, Clone, Copy)]
struct Run {
    /// Their value.
    mantissa: u64,
    /// How many (at most [`MAX_DIGITS`]).
    digits: usize,
    /// Where the next byte is.
    end: usize,
}

impl Run {
    /// No digit yet, the next byte at `end`.
    fn new(end: usize) -> Self {
        Self {
            mantissa: 0,
            digits: 0,
            end,
        }
    }
}

/// `run` extended by the digits from `run.end` on (none, possibly), eight at a time while
/// eight are there ([`eight_digits`]), then one by one; `None` past [`MAX_DIGITS`].
#[inline(always)]
fn digit_run(bytes: &[u8], mut run: Run) -> Option<Run> {
    while let Some(value) = bytes
        .get(run.end..)
        .and_then(|rest| rest.first_chunk::<8>())
        .and_then(|chunk| eight_digits(u64::from_le_bytes(*chunk)))
    {
        run.digits += 8;
        if run.digits > MAX_DIGITS {
            return None;
        }
        // At most 19 digits so far: below 10^19 < 2^64.
        run.mantissa = run.mantissa * 100_000_000 + u64::from(value);
        run.end += 8;
    }
    while let Some(&b) = bytes.get(run.end).filter(|b| b.is_ascii_digit()) {
        run.digits += 1;
        if run.digits > MAX_DIGITS {
            return None;
        }
        run.mantissa = run.mantissa * 10 + u64::from(b - b'0');
        run.end += 1;
    }
    Some(run)
}

/// The number written by eight ASCII digits, the first in the low byte of `chunk` (as
/// `u64::from_le_bytes` reads them), or `None` if any byte is not a digit.
///
/// SIMD within a register: a byte is a digit when its high nibble is 3 and adding 6 leaves
/// it 3 (`0x30..=0x39`); then neighbouring lanes are merged, digit pairs (`10a + b`, bytes),
/// pairs of pairs (`100p + q`, 16-bit lanes), then the two halves (`10⁴h + l`), each lane
/// wide enough for its merged value, so no carry reaches the next lane.
#[inline(always)]
fn eight_digits(chunk: u64) -> Option<u32> {
    const HIGH: u64 = 0xF0F0_F0F0_F0F0_F0F0;
    const ZEROS: u64 = 0x3030_3030_3030_3030;
    if chunk & HIGH != ZEROS || chunk.wrapping_add(0x0606_0606_0606_0606) & HIGH != ZEROS {
        return None;
    }
    let d = chunk - ZEROS;
    let pairs = (d.wrapping_mul(10) + (d >> 8)) & 0x00FF_00FF_00FF_00FF;
    let quads = (pairs.wrapping_mul(100) + (pairs >> 16)) & 0x0000_FFFF_0000_FFFF;
    // Below 10^8 < 2^32.
    Some((quads.wrapping_mul(10_000) + (quads >> 32)) as u32)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Bitwise the same as `str::parse` (so `-0.0` and `0.0` differ), or both not numbers.
    fn assert_as_std(cell: &str) {
        let std = cell.trim().parse::<f64>().ok();
        assert_eq!(
            parse(cell).map(f64::to_bits),
            std.map(f64::to_bits),
            "{cell:?}"
        );
    }

    #[test]
    fn plain_decimals_and_everything_else_read_as_str_parse() {
        for cell in [
            "0",
            "-0",
            "-0.0",
            "1",
            "0.5",
            "-.5",
            ".5",
            "5.",
            "-5.",
            "00.1",
            "0.123456789",
            "-0.999999999",
            "1.000000001",
            "123456.000001",
            "9007199254740992",
            "9007199254740993",
            "0.9007199254740993",
            "12345678901234567890",
            "1e5",
            "1E-3",
            "+1.5",
            "+.5",
            " 0.25 ",
            "\t-1.5\r",
            "inf",
            "-inf",
            "NaN",
            "nan",
            "infinity",
            ".",
            "-",
            "",
            "1.2.3",
            "1,5",
            "--1",
            "1-",
            "0x1",
            "1_0",
            "abc",
            "٣",
            "0.1\u{a0}",
            "0.0000000000000000000001",
            "0.00000000000000000000001",
        ] {
            assert_as_std(cell);
        }
    }

    #[test]
    fn the_nine_decimals_of_every_quaternion_component_read_as_str_parse() {
        // A sweep over [−1, 1] at nine decimals, as OpenSense and ubk write components.
        let mut m: i64 = -1_000_000_000;
        while m <= 1_000_000_000 {
            assert_as_std(&format!("{:.9}", m as f64 / 1e9));
            m += 7_919;
        }
    }

    /// [`fast_prefix`] as it was before digits were taken eight at a time: one byte at a
    /// time, the reference the fast path must agree with.
    fn prefix_bytewise(bytes: &[u8]) -> Option<(f64, usize)> {
        let (negative, start) = match bytes.first() {
            Some(b'-') => (true, 1),
            _ => (false, 0),
        };
        let mut mantissa: u64 = 0;
        let mut digits = 0usize;
        let mut decimals = 0usize;
        let mut point = false;
        let mut used = start;
        for &b in &bytes[start..] {
            match b {
                b'0'..=b'9' => {
                    digits += 1;
                    if digits > MAX_DIGITS {
                        return None;
                    }
                    mantissa = mantissa * 10 + u64::from(b - b'0');
                    if point {
                        decimals += 1;
                    }
                }
                b'.' if !point => point = true,
                b',' | b'\t' => break,
                _ => return None,
            }
            used += 1;
        }
        if digits == 0 || mantissa > MAX_EXACT {
            return None;
        }
        let magnitude = mantissa as f64 / *POW10.get(decimals)?;
        Some((if negative { -magnitude } else { magnitude }, used))
    }

    fn assert_as_bytewise(cell: &[u8]) {
        let bits = |r: Option<(f64, usize)>| r.map(|(v, used)| (v.to_bits(), used));
        assert_eq!(
            bits(fast_prefix(cell)),
            bits(prefix_bytewise(cell)),
            "{:?}",
            String::from_utf8_lossy(cell)
        );
    }

    #[test]
    fn eight_digits_read_every_digit_and_refuse_every_other_byte() {
        let word = |text: &[u8; 8]| u64::from_le_bytes(*text);
        let mut x = 0u32;
        while x < 100_000_000 {
            let text = format!("{x:08}");
            let chunk: [u8; 8] = text.as_bytes().try_into().unwrap();
            assert_eq!(eight_digits(word(&chunk)), Some(x), "{text}");
            x += 7_919;
        }
        assert_eq!(eight_digits(word(b"99999999")), Some(99_999_999));
        assert_eq!(eight_digits(word(b"00000000")), Some(0));
        // Any byte that is not a digit, in any place, refuses the chunk.
        for place in 0..8 {
            for b in (0..=255u8).filter(|b| !b.is_ascii_digit()) {
                let mut chunk = *b"12345678";
                chunk[place] = b;
                assert_eq!(eight_digits(word(&chunk)), None, "{chunk:?}");
            }
        }
    }

    #[test]
    fn runs_of_every_length_read_as_one_byte_at_a_time() {
        let digits = "1234567890123456789012345";
        for int in 0..=21 {
            for frac in 0..=21 {
                for end in ["", ",", "\t", ",5", "x"] {
                    let cell = format!("{}.{}{end}", &digits[..int], &digits[..frac]);
                    assert_as_bytewise(cell.as_bytes());
                    assert_as_bytewise(format!("-{cell}").as_bytes());
                }
                let cell = format!("{}{}", &digits[..int], &digits[..frac]);
                assert_as_bytewise(cell.as_bytes());
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]

        #[test]
        fn any_prefix_reads_as_one_byte_at_a_time(cell in "-?[0-9]{0,21}(\\.[0-9]{0,23})?([,\t][-0-9.,]{0,12}|[ex+]?)") {
            assert_as_bytewise(cell.as_bytes());
        }

        #[test]
        fn any_nine_decimal_component_reads_as_str_parse(v in -1.0f64..=1.0, decimals in 0usize..=12) {
            // The cells OpenSense and ubk write, and their neighbours in length.
            let cell = format!("{v:.decimals$}");
            let std = cell.parse::<f64>().ok().map(f64::to_bits);
            prop_assert_eq!(parse(&cell).map(f64::to_bits), std, "{}", cell);
            let row = format!("{cell},0.5");
            prop_assert_eq!(
                fast_prefix(row.as_bytes()).map(|(v, used)| (v.to_bits(), used)),
                std.map(|b| (b, cell.len()))
            );
        }

        #[test]
        fn any_float_as_printed_reads_back_as_str_parse(bits in any::<u64>(), decimals in 0usize..=17) {
            let v = f64::from_bits(bits);
            for cell in [format!("{v}"), format!("{v:.decimals$}"), format!("{v:e}")] {
                let std = cell.parse::<f64>().ok().map(f64::to_bits);
                prop_assert_eq!(parse(&cell).map(f64::to_bits), std, "{}", cell);
            }
        }

        #[test]
        fn any_short_string_of_number_characters_reads_as_str_parse(cell in "[-+.0-9eE ]{0,24}") {
            let std = cell.trim().parse::<f64>().ok().map(f64::to_bits);
            prop_assert_eq!(parse(&cell).map(f64::to_bits), std, "{}", cell);
        }
    }
}
