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
pub(super) fn fast_prefix(bytes: &[u8]) -> Option<(f64, usize)> {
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

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]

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
