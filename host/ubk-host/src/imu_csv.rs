//! Reading raw IMU logs as CSV (the BROAD layout, plain or gzip) into samples.
//!
//! The format (docs/IMU-CSV.md): a header line naming the columns, then one row per sample,
//! comma-separated. Required columns: `t_s` (seconds, strictly increasing, a steady rate),
//! `gyr_x, gyr_y, gyr_z` (rad/s), `acc_x, acc_y, acc_z` (m/s², specific force: +9.81 up at
//! rest), all in the sensor frame. Optional: `mag_x, mag_y, mag_z` (µT), the optical
//! reference `opt_w, opt_x, opt_y, opt_z` (`world_from_sensor`, ENU, scalar first; empty or
//! `nan` where the markers were lost) and `movement` (1 in the scored motion phases). Other
//! columns are ignored. A file whose name ends in `.gz` is read through gzip.
//!
//! Every fault in the data is an error that names the file and the 1-based line, so that a
//! user can find and fix it: a missing IMU or time value is not a documented gap but an
//! error, because the filter runs at a fixed rate and a hole would shift every later sample.

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// A time step further than this fraction from the file's mean step is refused: the filter
/// integrates the gyro at one rate, and a dropped row (a step of twice the mean) would turn
/// it by the wrong angle.
pub const MAX_STEP_DEVIATION: f64 = 0.5;

/// Why an IMU CSV file could not be used. Every variant's text starts with the file.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ImuCsvError {
    /// The file could not be opened or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A line is not what the layout says.
    #[error("{}, line {line}: {what}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong and what to do.
        what: String,
    },
    /// The file as a whole cannot be used (too short, no time span, a column missing for
    /// the use asked for).
    #[error("{}: {what}", path.display())]
    Unusable {
        /// The file.
        path: PathBuf,
        /// What is wrong and what to do.
        what: String,
    },
}

/// One row of an IMU log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Time (s), as written in the file.
    pub t_secs: f64,
    /// Gyroscope, sensor frame (rad/s).
    pub gyro_rad_s: [f32; 3],
    /// Accelerometer, sensor frame (m/s²).
    pub accel_m_s2: [f32; 3],
    /// Magnetometer, sensor frame (µT), if the file has the columns.
    pub mag_ut: Option<[f32; 3]>,
    /// Optical reference `world_from_sensor` `[w, x, y, z]`; NaN where missing or if the file
    /// has no such columns.
    pub truth_wxyz: [f64; 4],
    /// In a scored motion phase (false if the file has no `movement` column).
    pub moving: bool,
}

/// A whole IMU log.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuLog {
    /// The file it was read from.
    pub path: PathBuf,
    /// The file name without `.csv` / `.csv.gz`.
    pub name: String,
    /// Mean sample period (s): the time span over the samples less one.
    pub sample_period_secs: f64,
    /// The file has magnetometer columns.
    pub has_mag: bool,
    /// The file has the optical reference and `movement` columns.
    pub has_reference: bool,
    /// The samples in time order.
    pub samples: Vec<ImuSample>,
}

impl ImuLog {
    /// Times of the first and last sample (s).
    pub fn span_secs(&self) -> (f64, f64) {
        match (self.samples.first(), self.samples.last()) {
            (Some(a), Some(b)) => (a.t_secs, b.t_secs),
            _ => (0.0, 0.0),
        }
    }
}

/// Where each known column is in a row.
struct Columns {
    count: usize,
    t: usize,
    gyro: [usize; 3],
    accel: [usize; 3],
    mag: Option<[usize; 3]>,
    opt: Option<[usize; 4]>,
    movement: Option<usize>,
}

impl Columns {
    fn from_header(header: &str) -> Result<Self, String> {
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let find = |n: &str| names.iter().position(|c| *c == n);
        let need = |n: &str| {
            find(n).ok_or_else(|| {
                format!(
                    "no column `{n}` in the header (it has: {}); the layout needs t_s, \
                     gyr_x..z, acc_x..z, see docs/IMU-CSV.md",
                    names.join(",")
                )
            })
        };
        let all3 = |p: &str| -> Option<[usize; 3]> {
            Some([
                find(&format!("{p}_x"))?,
                find(&format!("{p}_y"))?,
                find(&format!("{p}_z"))?,
            ])
        };
        let opt = (|| {
            Some([
                find("opt_w")?,
                find("opt_x")?,
                find("opt_y")?,
                find("opt_z")?,
            ])
        })();
        Ok(Self {
            count: names.len(),
            t: need("t_s")?,
            gyro: [need("gyr_x")?, need("gyr_y")?, need("gyr_z")?],
            accel: [need("acc_x")?, need("acc_y")?, need("acc_z")?],
            mag: all3("mag"),
            opt,
            movement: find("movement"),
        })
    }
}

/// Parses a CSV number; empty fields and `nan` (any case) are NaN.
fn parse_field(s: &str) -> Option<f64> {
    let s = s.trim();
    if s.is_empty() || s.eq_ignore_ascii_case("nan") {
        return Some(f64::NAN);
    }
    s.parse().ok()
}

/// Reads one IMU CSV file (gzip if its name ends in `.gz`).
pub fn read(path: &Path) -> Result<ImuLog, ImuCsvError> {
    let file = std::fs::File::open(path).map_err(|source| ImuCsvError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let gz = path.extension().is_some_and(|e| e == "gz");
    let raw: Box<dyn Read> = if gz {
        Box::new(flate2::read::GzDecoder::new(file))
    } else {
        Box::new(file)
    };
    let file_name = path
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or_default();
    let name = file_name
        .strip_suffix(".csv.gz")
        .or_else(|| file_name.strip_suffix(".csv"))
        .unwrap_or(file_name)
        .to_owned();
    read_from(BufReader::new(raw), path, name)
}

fn read_from(reader: impl BufRead, path: &Path, name: String) -> Result<ImuLog, ImuCsvError> {
    let format = |line: usize, what: String| ImuCsvError::Format {
        path: path.to_path_buf(),
        line,
        what,
    };
    let mut columns: Option<Columns> = None;
    let mut samples: Vec<ImuSample> = Vec::new();
    let mut fields: Vec<f64> = Vec::new();
    for (i, line) in reader.lines().enumerate() {
        let number = i + 1;
        let line = line.map_err(|source| ImuCsvError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let Some(cols) = &columns else {
            columns = Some(Columns::from_header(&line).map_err(|w| format(number, w))?);
            continue;
        };
        if line.trim().is_empty() {
            continue;
        }
        fields.clear();
        for (k, field) in line.split(',').enumerate() {
            let v = parse_field(field).ok_or_else(|| {
                format(number, format!("field {} {field:?} is not a number", k + 1))
            })?;
            fields.push(v);
        }
        if fields.len() != cols.count {
            return Err(format(
                number,
                format!("{} fields, the header has {}", fields.len(), cols.count),
            ));
        }
        // IMU values must be there: the filter cannot skip a row without shifting time.
        let imu = |idx: usize, what: &str| -> Result<f64, ImuCsvError> {
            let v = fields[idx];
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format(
                    number,
                    format!("{what} is missing or not finite: every row needs all IMU values"),
                ))
            }
        };
        let t = imu(cols.t, "t_s")?;
        if let Some(prev) = samples.last()
            && t <= prev.t_secs
        {
            return Err(format(
                number,
                format!("t_s {t} is not after the previous row's {}", prev.t_secs),
            ));
        }
        let vec3 = |idx: [usize; 3], what: &str| -> Result<[f32; 3], ImuCsvError> {
            Ok([
                imu(idx[0], what)? as f32,
                imu(idx[1], what)? as f32,
                imu(idx[2], what)? as f32,
            ])
        };
        let mag_ut = match cols.mag {
            Some(m) => Some(vec3(m, "a magnetometer value")?),
            None => None,
        };
        let truth_wxyz = cols.opt.map_or([f64::NAN; 4], |o| {
            [fields[o[0]], fields[o[1]], fields[o[2]], fields[o[3]]]
        });
        samples.push(ImuSample {
            t_secs: t,
            gyro_rad_s: vec3(cols.gyro, "a gyro value")?,
            accel_m_s2: vec3(cols.accel, "an accelerometer value")?,
            mag_ut,
            truth_wxyz,
            moving: cols.movement.is_some_and(|m| fields[m] > 0.5),
        });
    }
    let unusable = |what: String| ImuCsvError::Unusable {
        path: path.to_path_buf(),
        what,
    };
    let Some(cols) = columns else {
        return Err(unusable("empty file: no header line".into()));
    };
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
        return Err(unusable("no samples after the header".into()));
    };
    let span = last.t_secs - first.t_secs;
    if samples.len() < 2 || span.is_nan() || span <= 0.0 {
        return Err(unusable("fewer than two samples or no time span".into()));
    }
    let sample_period_secs = span / (samples.len() - 1) as f64;
    // The header is line 1 and blank lines are skipped, so the line of a step is found again
    // by counting samples (blank lines inside the data would misnumber it: none are written).
    for (k, w) in samples.windows(2).enumerate() {
        let step = w[1].t_secs - w[0].t_secs;
        if (step - sample_period_secs).abs() > MAX_STEP_DEVIATION * sample_period_secs {
            return Err(format(
                k + 3,
                format!(
                    "time step {step:.6} s from the previous row, the file's mean is \
                     {sample_period_secs:.6} s: rows are missing or the rate changes; the \
                     filter needs a steady rate (resample the log first)"
                ),
            ));
        }
    }
    Ok(ImuLog {
        path: path.to_path_buf(),
        name,
        sample_period_secs,
        has_mag: cols.mag.is_some(),
        has_reference: cols.opt.is_some() && cols.movement.is_some(),
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write as _;

    const HEADER: &str = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z,opt_w,opt_x,opt_y,opt_z,movement";

    fn parse(text: &str) -> Result<ImuLog, ImuCsvError> {
        read_from(text.as_bytes(), Path::new("a.csv"), "a".into())
    }

    fn rows(n: usize) -> String {
        let mut s = format!("{HEADER}\n");
        for k in 0..n {
            s.push_str(&format!(
                "{},0.1,0.2,0.3,0,0,9.81,20,0,-40,1,0,0,0,{}\n",
                k as f64 * 0.01,
                k % 2
            ));
        }
        s
    }

    #[test]
    fn a_broad_layout_is_read_with_every_column() {
        let log = parse(&rows(5)).unwrap();
        assert_eq!(log.samples.len(), 5);
        assert!(log.has_mag && log.has_reference);
        assert!((log.sample_period_secs - 0.01).abs() < 1e-12);
        let s = log.samples[1];
        assert_eq!(s.gyro_rad_s, [0.1, 0.2, 0.3]);
        assert_eq!(s.accel_m_s2, [0.0, 0.0, 9.81]);
        assert_eq!(s.mag_ut, Some([20.0, 0.0, -40.0]));
        assert_eq!(s.truth_wxyz, [1.0, 0.0, 0.0, 0.0]);
        assert!(s.moving);
    }

    #[test]
    fn optional_columns_may_be_absent_and_columns_in_any_order() {
        let text = "acc_x,acc_y,acc_z,t_s,gyr_x,gyr_y,gyr_z\n0,0,9.8,0,1,2,3\n0,0,9.8,0.5,1,2,3\n";
        let log = parse(text).unwrap();
        assert!(!log.has_mag && !log.has_reference);
        assert_eq!(log.samples[1].t_secs, 0.5);
        assert_eq!(log.samples[0].gyro_rad_s, [1.0, 2.0, 3.0]);
        assert_eq!(log.samples[0].mag_ut, None);
        assert!(log.samples[0].truth_wxyz[0].is_nan());
    }

    fn message(r: Result<ImuLog, ImuCsvError>) -> String {
        r.err().map(|e| e.to_string()).unwrap_or_default()
    }

    #[test]
    fn faults_name_the_file_and_line() {
        let mut bad = rows(4);
        bad = bad.replacen("0.01,0.1", "0.01,abc", 1);
        assert!(
            message(parse(&bad)).starts_with("a.csv, line 3: field 2"),
            "{}",
            message(parse(&bad))
        );
        let nan = rows(4).replacen("0.02,0.1", "0.02,nan", 1);
        assert!(message(parse(&nan)).starts_with("a.csv, line 4: a gyro value is missing"));
        let short = rows(4).replacen(",1,0,0,0,1\n", ",1,0,0,0\n", 1);
        assert!(message(parse(&short)).starts_with("a.csv, line 3: 14 fields"));
        let back = rows(4).replacen("0.02,", "0.005,", 1);
        assert!(message(parse(&back)).starts_with("a.csv, line 4: t_s 0.005 is not after"));
        let no_gyro = "t_s,acc_x,acc_y,acc_z\n0,0,0,9.8\n";
        assert!(message(parse(no_gyro)).starts_with("a.csv, line 1: no column `gyr_x`"));
        assert!(message(parse("")).contains("empty file"));
        assert!(message(parse(&rows(1))).contains("fewer than two samples"));
        // A dropped row: the step at line 5 is twice the others.
        let mut gap: Vec<String> = rows(8).lines().map(str::to_owned).collect();
        gap.remove(4);
        let gap = gap.join("\n");
        assert!(
            message(parse(&gap)).starts_with("a.csv, line 5: time step"),
            "{}",
            message(parse(&gap))
        );
    }

    #[test]
    fn a_missing_optical_cell_is_a_gap_not_an_error() {
        let text = rows(3).replacen(
            "0.01,0.1,0.2,0.3,0,0,9.81,20,0,-40,1,0,0,0",
            "0.01,0.1,0.2,0.3,0,0,9.81,20,0,-40,,nan,,",
            1,
        );
        let log = parse(&text).unwrap();
        assert!(log.samples[1].truth_wxyz.iter().all(|v| v.is_nan()));
    }

    #[test]
    fn gzip_and_plain_files_read_alike() {
        let dir = std::env::temp_dir().join(format!("ubk-imu-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let plain = dir.join("t.csv");
        std::fs::write(&plain, rows(6)).unwrap();
        let gz = dir.join("t.csv.gz");
        let mut enc = flate2::write::GzEncoder::new(
            std::fs::File::create(&gz).unwrap(),
            flate2::Compression::fast(),
        );
        enc.write_all(rows(6).as_bytes()).unwrap();
        enc.finish().unwrap();
        let a = read(&plain).unwrap();
        let b = read(&gz).unwrap();
        assert_eq!(a.samples, b.samples);
        assert_eq!((a.name.as_str(), b.name.as_str()), ("t", "t"));
        let missing = read(&dir.join("none.csv")).unwrap_err().to_string();
        assert!(missing.contains("none.csv"), "{missing}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
