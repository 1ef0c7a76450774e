//! Reading OpenSense orientation `.sto` files into sensor orientation rows.
//!
//! The format: free header lines ending in a line `endheader`, then a tab-separated column
//! line (`time  pelvis_imu  torso_imu ...`), then one row per sample, each with the time in
//! seconds and, per sensor column, a quaternion cell `w,x,y,z` (`world_from_sensor`, in
//! OpenSim's ground frame unless told otherwise). Every fault in the data is an error that
//! names the 1-based line of the file, so that a user can find and fix it.

mod decimal;
mod fast_row;

use ubk_core::model::{Segment, SegmentMap};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};

/// The smallest norm a quaternion cell may have before it is normalized. A real file writes
/// unit quaternions; a norm this small is a zeroed or broken cell whose direction would be
/// rounding noise.
pub const MIN_QUAT_NORM: f64 = 1e-3;

/// Why an `.sto` file could not be used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoError {
    /// I/O.
    #[error("sto I/O: {0}")]
    Io(#[from] std::io::Error),
    /// No `endheader` line or no column line after it.
    #[error("not an OpenSim storage file: {0}")]
    Format(String),
    /// A needed column is not in the column line.
    #[error("line {line}: no column {column:?} (the columns are: {present})")]
    MissingColumn {
        /// 1-based line number of the column line.
        line: usize,
        /// The column looked for.
        column: String,
        /// The columns the file has, comma-separated.
        present: String,
    },
    /// A row has another number of fields than the column line.
    #[error("line {line}: {found} tab-separated fields, the column line has {expected}")]
    FieldCount {
        /// 1-based line number.
        line: usize,
        /// Fields in the row.
        found: usize,
        /// Fields in the column line.
        expected: usize,
    },
    /// The time field is not a finite number.
    #[error("line {line}: time {cell:?} is not a finite number of seconds")]
    BadTime {
        /// 1-based line number.
        line: usize,
        /// The field.
        cell: String,
    },
    /// A row's time is not after the previous row's.
    #[error("line {line}: time {t_secs} s is not after the previous row's {previous_secs} s")]
    TimeNotIncreasing {
        /// 1-based line number.
        line: usize,
        /// This row's time, seconds.
        t_secs: f64,
        /// The previous row's time, seconds.
        previous_secs: f64,
    },
    /// A cell is not a quaternion `w,x,y,z` of four finite numbers.
    #[error("line {line}: {column} cell {cell:?} is not a quaternion w,x,y,z of finite numbers")]
    BadCell {
        /// 1-based line number.
        line: usize,
        /// The column's name.
        column: String,
        /// The cell.
        cell: String,
    },
    /// A cell's quaternion has (near) zero norm: it names no rotation.
    #[error("line {line}: {column} quaternion {cell:?} has (near) zero norm")]
    ZeroQuaternion {
        /// 1-based line number.
        line: usize,
        /// The column's name.
        column: String,
        /// The cell.
        cell: String,
    },
    /// The file has a column line but no data row.
    #[error("line {line}: no data rows after the column line")]
    NoRows {
        /// 1-based line number of the column line.
        line: usize,
    },
}

/// The up axis of an input's world frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum UpAxis {
    /// OpenSim's ground: y up (x forward, z right).
    #[default]
    Y,
    /// ubk's ENU: z up.
    Z,
}

/// One row of an `.sto`: a time and every segment's sensor orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoRow {
    /// Time of the row, seconds (as the file gives it).
    pub t_secs: f64,
    /// Every segment's `world_from_sensor`, in ubk's z-up world frame.
    pub world_from_sensor: SegmentMap<Quat>,
}

/// The default OpenSense column for each segment.
pub fn default_sto_column(segment: Segment) -> &'static str {
    match segment {
        Segment::Pelvis => "pelvis_imu",
        Segment::Torso => "torso_imu",
        Segment::UpperArmR => "humerus_r_imu",
        Segment::UpperArmL => "humerus_l_imu",
        Segment::ForearmR => "radius_r_imu",
        Segment::ForearmL => "radius_l_imu",
    }
}

/// Orientation rows of an OpenSense `.sto` (`text`), with each segment read from the column
/// `columns` names and converted to z up from `up`. The rows' times strictly increase and
/// there is at least one row; any fault is an error naming its line.
pub fn read_sto(
    text: &str,
    columns: &SegmentMap<String>,
    up: UpAxis,
) -> Result<Vec<StoRow>, StoError> {
    read_rows(text, columns, up, true)
}

/// [`read_sto`], with well-formed rows read by the fast path ([`fast_row`]) when
/// `fast_path`, else every row the general way (the two must agree: the tests compare them).
fn read_rows(
    text: &str,
    columns: &SegmentMap<String>,
    up: UpAxis,
    fast_path: bool,
) -> Result<Vec<StoRow>, StoError> {
    let mut lines = text.lines().enumerate().map(|(i, l)| (i + 1, l));
    if !lines
        .by_ref()
        .any(|(_, line)| line.trim().eq_ignore_ascii_case("endheader"))
    {
        return Err(StoError::Format("no `endheader` line".into()));
    }
    let (header_line, header) = lines
        .next()
        .ok_or_else(|| StoError::Format("no column line after `endheader`".into()))?;
    let names: Vec<&str> = header.split('\t').map(str::trim).collect();
    let index = |name: &str| {
        names
            .iter()
            .position(|n| *n == name)
            .ok_or_else(|| StoError::MissingColumn {
                line: header_line,
                column: name.to_string(),
                present: names.join(", "),
            })
    };
    let time_col = index("time")?;
    let mut cols = [0usize; Segment::COUNT];
    for s in Segment::ALL {
        cols[s.index()] = index(&columns[s])?;
    }
    // OpenSim ground (x forward, y up, z right) to ubk's z-up frame: turn +90° about x, so
    // y goes to z and z to −y.
    let z_from_input = match up {
        UpAxis::Y => so3::exp_quat(&Vec3::new(core::f64::consts::FRAC_PI_2, 0.0, 0.0)),
        UpAxis::Z => Quat::identity(),
    };
    let fast = fast_row::FastRows::new(names.len(), time_col, &cols).filter(|_| fast_path);
    let mut rows: Vec<StoRow> = Vec::new();
    // One buffer of cells for every row: they all borrow from `text`.
    let mut cells: Vec<&str> = Vec::with_capacity(names.len());
    for (line, text) in lines {
        // A blank line (the file's trailing newline, or a stray one) carries no sample.
        if text.trim().is_empty() {
            continue;
        }
        let previous_secs = rows.last().map(|r| r.t_secs);
        let (t_secs, input_from_sensor) = match fast.as_ref().and_then(|f| f.read(text.as_bytes()))
        {
            Some((t_secs, quats)) => {
                // The one fault a well-formed row can still have.
                if let Some(previous_secs) = previous_secs
                    && t_secs <= previous_secs
                {
                    return Err(StoError::TimeNotIncreasing {
                        line,
                        t_secs,
                        previous_secs,
                    });
                }
                (t_secs, quats)
            }
            None => {
                cells.clear();
                cells.extend(text.split('\t'));
                general_row(
                    &cells,
                    names.len(),
                    time_col,
                    &cols,
                    columns,
                    line,
                    previous_secs,
                )?
            }
        };
        rows.push(StoRow {
            t_secs,
            world_from_sensor: input_from_sensor.map(|_, q| z_from_input * q),
        });
    }
    if rows.is_empty() {
        return Err(StoError::NoRows { line: header_line });
    }
    Ok(rows)
}

/// A data row read the general way (any number syntax `str::parse` takes, spaces around
/// numbers): its time and every segment's quaternion as in the file's frame, or the first
/// fault in the order the format's checks go (field count, time, time order, cells in
/// segment order).
fn general_row(
    cells: &[&str],
    expected: usize,
    time_col: usize,
    cols: &[usize; Segment::COUNT],
    columns: &SegmentMap<String>,
    line: usize,
    previous_secs: Option<f64>,
) -> Result<(f64, SegmentMap<Quat>), StoError> {
    if cells.len() != expected {
        return Err(StoError::FieldCount {
            line,
            found: cells.len(),
            expected,
        });
    }
    let t_secs = parse_time(cells[time_col], line)?;
    if let Some(previous_secs) = previous_secs
        && t_secs <= previous_secs
    {
        return Err(StoError::TimeNotIncreasing {
            line,
            t_secs,
            previous_secs,
        });
    }
    let mut input_from_sensor = SegmentMap::splat(Quat::identity());
    for s in Segment::ALL {
        input_from_sensor[s] = parse_quat(cells[cols[s.index()]], &columns[s], line)?;
    }
    Ok((t_secs, input_from_sensor))
}

/// A row's time field: a finite number of seconds.
fn parse_time(cell: &str, line: usize) -> Result<f64, StoError> {
    decimal::parse(cell)
        .filter(|t| t.is_finite())
        .ok_or_else(|| StoError::BadTime {
            line,
            cell: cell.to_string(),
        })
}

/// A quaternion cell `w,x,y,z`: exactly four finite numbers of norm at least
/// [`MIN_QUAT_NORM`], normalized.
fn parse_quat(cell: &str, column: &str, line: usize) -> Result<Quat, StoError> {
    let bad = || StoError::BadCell {
        line,
        column: column.to_string(),
        cell: cell.to_string(),
    };
    let mut v = [0.0; 4];
    let mut parts = cell.split(',');
    for x in &mut v {
        *x = parts
            .next()
            .and_then(decimal::parse)
            .filter(|x| x.is_finite())
            .ok_or_else(bad)?;
    }
    if parts.next().is_some() {
        return Err(bad());
    }
    quat_from_parts(v).ok_or_else(|| StoError::ZeroQuaternion {
        line,
        column: column.to_string(),
        cell: cell.to_string(),
    })
}

/// The rotation of a cell's four finite parts `w, x, y, z`, normalized; `None` when their
/// norm is below [`MIN_QUAT_NORM`] or overflows.
fn quat_from_parts(v: [f64; 4]) -> Option<Quat> {
    let raw = nalgebra::Quaternion::new(v[0], v[1], v[2], v[3]);
    let norm = raw.norm();
    // Four finite parts can still overflow the norm (1e300 squared); that is no rotation
    // either.
    (norm.is_finite() && norm >= MIN_QUAT_NORM).then(|| Quat::new_unchecked(raw / norm))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> SegmentMap<String> {
        SegmentMap::from_fn(|s| default_sto_column(s).to_string())
    }

    /// A file with a 3-line header (`endheader` on line 3), the column line on line 4 and
    /// `rows` from line 5 on, each row's cells joined by tabs.
    fn file(rows: &[&str]) -> String {
        let columns: Vec<&str> = Segment::ALL.map(default_sto_column).to_vec();
        let mut text = format!(
            "DataRate=100.000000\nDataType=Quaternion\nendheader\ntime\t{}\n",
            columns.join("\t")
        );
        for r in rows {
            text.push_str(r);
            text.push('\n');
        }
        text
    }

    /// A good row at time `t`: identity everywhere but `first` in the pelvis column.
    fn row(t: &str, first: &str) -> String {
        format!("{t}\t{first}{}", "\t1,0,0,0".repeat(Segment::COUNT - 1))
    }

    fn read(text: &str) -> Result<Vec<StoRow>, StoError> {
        read_sto(text, &names(), UpAxis::Z)
    }

    #[test]
    fn good_rows_are_read_normalized_and_turned_to_z_up() {
        let text = file(&[&row("0.00", "2,0,0,0"), &row("0.01", "0,0,0,1"), ""]);
        let rows = read(&text).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].t_secs, 0.01);
        assert!(rows[0].world_from_sensor[Segment::Pelvis].angle() < 1e-12);
        // y up: the identity becomes the turn of y onto z.
        let rows = read_sto(&text, &names(), UpAxis::Y).unwrap();
        let y = rows[0].world_from_sensor[Segment::Torso] * Vec3::y();
        assert!((y - Vec3::z()).norm() < 1e-12, "{y}");
    }

    #[test]
    fn a_missing_column_names_the_column_line() {
        let text = "endheader\ntime\tpelvis_imu\n0\t1,0,0,0\n";
        match read(text) {
            Err(StoError::MissingColumn { line, column, .. }) => {
                assert_eq!((line, column.as_str()), (2, "torso_imu"));
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn no_endheader_or_no_column_line_is_a_format_error() {
        assert!(matches!(
            read("time\tpelvis_imu\n"),
            Err(StoError::Format(_))
        ));
        assert!(matches!(read("a=1\nendheader\n"), Err(StoError::Format(_))));
    }

    #[test]
    fn a_non_number_in_a_cell_is_an_error_at_its_line() {
        // Five parts, one not a number: the old reader dropped `abc` and kept four.
        let text = file(&[&row("0", "1,0,0,0"), &row("0.01", "0.5,abc,0.5,0.5,0.5")]);
        match read(&text) {
            Err(StoError::BadCell { line, column, cell }) => {
                assert_eq!(line, 6);
                assert_eq!(column, "pelvis_imu");
                assert_eq!(cell, "0.5,abc,0.5,0.5,0.5");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_cell_of_three_or_five_numbers_is_an_error_at_its_line() {
        for cell in ["1,0,0", "0.5,0.5,0.5,0.5,0.5", "1,0,,0", ""] {
            let text = file(&[&row("0", cell)]);
            assert!(
                matches!(read(&text), Err(StoError::BadCell { line: 5, .. })),
                "{cell:?}: {:?}",
                read(&text)
            );
        }
    }

    #[test]
    fn nan_or_infinite_components_are_errors_at_their_line() {
        for cell in ["NaN,0,0,0", "1,inf,0,0", "1,0,-inf,0", "1,0,0,nan"] {
            let text = file(&[&row("0", "1,0,0,0"), &row("1", "1,0,0,0"), &row("2", cell)]);
            assert!(
                matches!(read(&text), Err(StoError::BadCell { line: 7, .. })),
                "{cell:?}: {:?}",
                read(&text)
            );
        }
    }

    #[test]
    fn a_zero_or_overflowing_quaternion_is_an_error_at_its_line() {
        for cell in ["0,0,0,0", "1e-9,0,0,0", "1e300,1e300,0,0"] {
            let text = file(&[&row("0", cell)]);
            assert!(
                matches!(read(&text), Err(StoError::ZeroQuaternion { line: 5, .. })),
                "{cell:?}: {:?}",
                read(&text)
            );
        }
    }

    #[test]
    fn a_bad_time_is_an_error_at_its_line() {
        for t in ["abc", "nan", "inf", ""] {
            let text = file(&[&row("0", "1,0,0,0"), &row(t, "1,0,0,0")]);
            assert!(
                matches!(read(&text), Err(StoError::BadTime { line: 6, .. })),
                "{t:?}: {:?}",
                read(&text)
            );
        }
    }

    #[test]
    fn time_that_goes_backwards_or_repeats_is_an_error_at_its_line() {
        let text = file(&[
            &row("0.00", "1,0,0,0"),
            &row("0.02", "1,0,0,0"),
            &row("0.01", "1,0,0,0"),
        ]);
        match read(&text) {
            Err(StoError::TimeNotIncreasing {
                line,
                t_secs,
                previous_secs,
            }) => assert_eq!((line, t_secs, previous_secs), (7, 0.01, 0.02)),
            other => panic!("{other:?}"),
        }
        let text = file(&[&row("0.5", "1,0,0,0"), &row("0.5", "1,0,0,0")]);
        assert!(matches!(
            read(&text),
            Err(StoError::TimeNotIncreasing { line: 6, .. })
        ));
    }

    #[test]
    fn a_wrong_number_of_fields_is_an_error_at_its_line() {
        let short = format!("0.01{}", "\t1,0,0,0".repeat(Segment::COUNT - 1));
        let long = format!("{}\t1,0,0,0", row("0.01", "1,0,0,0"));
        for bad in [short, long] {
            let text = file(&[&row("0", "1,0,0,0"), "", &bad]);
            assert!(
                matches!(read(&text), Err(StoError::FieldCount { line: 7, .. })),
                "{bad:?}: {:?}",
                read(&text)
            );
        }
    }

    #[test]
    fn a_file_without_rows_is_an_error_naming_the_column_line() {
        for text in [file(&[]), file(&["", "  "])] {
            assert!(
                matches!(read(&text), Err(StoError::NoRows { line: 4 })),
                "{:?}",
                read(&text)
            );
        }
    }

    #[test]
    fn crlf_line_ends_read_as_lf_ones() {
        let rows = [
            row("0.00", "2,0,0,0"),
            row("0.01", "0,0,0,1"),
            row("0.02", "0.5,0.5,-0.5,0.5"),
        ];
        let lf = file(&rows.iter().map(String::as_str).collect::<Vec<_>>());
        let crlf = lf.replace('\n', "\r\n");
        assert_eq!(read(&crlf).unwrap(), read(&lf).unwrap());
        // And the last line without its line end.
        assert_eq!(read(crlf.trim_end()).unwrap(), read(&lf).unwrap());
    }

    #[test]
    fn a_truncated_last_line_is_an_error_at_that_line() {
        let good = file(&[&row("0.00", "1,0,0,0"), &row("0.01", "1,0,0,0")]);
        // Cut inside the last row's last cell, and before its last cell: a file whose
        // writer was stopped.
        let last = row("0.02", "1,0,0,0");
        for cut in [last.len() - 2, last.len() - 8] {
            let text = format!("{good}{}", &last[..cut]);
            let err = read(&text).unwrap_err();
            assert!(
                matches!(
                    err,
                    StoError::BadCell { line: 7, .. } | StoError::FieldCount { line: 7, .. }
                ),
                "cut at {cut}: {err:?}"
            );
        }
    }

    #[test]
    fn a_large_file_reads_every_row_exactly() {
        // 100,000 rows of distinct nine-decimal components: each reads back to the number
        // `str::parse` gives for its text, normalized.
        let n = 100_000;
        let mut text = file(&[]);
        let mut cells = Vec::with_capacity(n);
        for i in 0..n {
            let a = (i as f64 * 1e-5).sin();
            let cell = format!("{:.9},{:.9},0.5,-0.25", 0.75 + 0.1 * a, a);
            text.push_str(&row(&format!("{:.6}", i as f64 * 0.005), &cell));
            text.push('\n');
            cells.push(cell);
        }
        let rows = read(&text).unwrap();
        assert_eq!(rows.len(), n);
        for (i, (r, cell)) in rows.iter().zip(&cells).enumerate().step_by(997) {
            assert_eq!(
                r.t_secs,
                format!("{:.6}", i as f64 * 0.005).parse::<f64>().unwrap()
            );
            let v: Vec<f64> = cell.split(',').map(|p| p.parse().unwrap()).collect();
            let raw = nalgebra::Quaternion::new(v[0], v[1], v[2], v[3]);
            let want = Quat::new_unchecked(raw / raw.norm());
            assert_eq!(r.world_from_sensor[Segment::Pelvis], want, "row {i}");
        }
    }

    /// Both ways of reading `text` with `columns` give the same rows, or the same error.
    fn assert_paths_agree_with(text: &str, columns: &SegmentMap<String>) {
        for up in [UpAxis::Y, UpAxis::Z] {
            let fast = read_rows(text, columns, up, true);
            let general = read_rows(text, columns, up, false);
            assert_eq!(format!("{fast:?}"), format!("{general:?}"), "{text:?}");
        }
    }

    fn assert_paths_agree(text: &str) {
        assert_paths_agree_with(text, &names());
    }

    #[test]
    fn the_fast_path_reads_what_the_general_one_reads() {
        let cells = [
            "1,0,0,0",
            "0.5,0.5,-0.5,0.5",
            "0.123456789,-0.987654321,0.000000001,-0.1",
            " 1, 0 ,0,0",
            "1e0,0,0,0",
            "+1,0,0,0",
            ".5,-.5,.5,.5",
            "0,0,0,0",
            "1,0,0",
            "1,0,0,0,0",
            "nan,0,0,0",
            "1,,0,0",
            "x",
            "",
        ];
        let times = ["0.01", " 0.01", "1e-2", "abc", "0.0", "-1", "0.01\r"];
        for first in cells {
            for t in times {
                assert_paths_agree(&file(&[&row("0.00", "1,0,0,0"), &row(t, first)]));
            }
        }
        // Wrong field counts, blank lines, a column used by two segments, CRLF.
        assert_paths_agree(&file(&[&row("0", "1,0,0,0"), "0.01\t1,0,0,0", ""]));
        assert_paths_agree(&file(&[&format!("{}\t1,0,0,0", row("0", "1,0,0,0"))]));
        assert_paths_agree(
            &file(&[&row("0", "1,0,0,0"), &row("0.01", "0,1,0,0")]).replace('\n', "\r\n"),
        );
        let mut shared = names();
        shared[Segment::Torso] = "pelvis_imu".into();
        let text = file(&[&row("0", "0,1,0,0"), &row("0.01", "0,0,1,0")]);
        assert_paths_agree_with(&text, &shared);
        let rows = read_rows(&text, &shared, UpAxis::Z, true).unwrap();
        assert_eq!(
            rows[1].world_from_sensor[Segment::Torso],
            rows[1].world_from_sensor[Segment::Pelvis]
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(2_000))]

        #[test]
        fn any_row_of_number_characters_reads_the_same_both_ways(
            t in "[-+. 0-9e]{0,8}",
            cell in "[-+., 0-9e\t]{0,24}",
        ) {
            assert_paths_agree(&file(&[&row("-5", "1,0,0,0"), &row(&t, &cell)]));
        }
    }

    #[test]
    fn every_message_names_its_line() {
        let text = file(&[&row("0", "1,0,0,0"), &row("0.01", "x")]);
        let message = read(&text).unwrap_err().to_string();
        assert!(
            message.starts_with("line 6: pelvis_imu cell \"x\""),
            "{message}"
        );
    }
}
