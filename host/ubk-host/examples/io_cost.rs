//! Where the time of an offline solve goes: reading, solving and writing each export format,
//! in µs per frame, for an OpenSense `.sto` and for a recording (`.ubkrec`).
//!
//! ```text
//! cargo run --release -p ubk-host --example io_cost [sto_rows] [recording_secs]
//! ```
//!
//! The `.sto` is synthetic (a smooth motion through the model's forward kinematics, written
//! as OpenSense writes it: nine decimals per component); the recording comes from the
//! simulator's random script. Files go to the system's temporary directory and are removed,
//! unless `UBK_IO_COST_KEEP` names a directory to keep the exports in (to compare the bytes
//! two builds write).
//! Each stage runs a few times and the fastest pass is kept: the machine is shared, and the
//! fastest pass is the one least disturbed by other work. Two columns: wall clock, and the
//! thread's own CPU time (`CLOCK_THREAD_CPUTIME_ID`), which a loaded machine
//! disturbs less but which leaves out waiting for the disk (an export's `fsync`).

use std::path::{Path, PathBuf};
use std::time::Instant;
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Sides};
use ubk_core::so3;
use ubk_core::types::Vec3;
use ubk_host::capture::Capture;
use ubk_host::export::{export_file, write_bvh, write_csv, write_joints_mot, write_mot, write_sto};
use ubk_host::offline::{solve_capture, solve_rows};
use ubk_host::pipeline::BodyFrame;
use ubk_host::sto::{UpAxis, default_sto_column, read_sto};
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{OfflineRun, RigConfig};

/// Passes per stage; the fastest is kept.
const PASSES: usize = 3;

/// The export formats timed, by the file name ending that selects each.
const FORMATS: [&str; 5] = [".csv", ".mot", "_joints.mot", ".sto", ".bvh"];

/// A smooth motion within the joint limits.
fn motion_at(t_secs: f64) -> JointVariables {
    JointVariables {
        waist: Vec3::new(
            0.1 * (0.7 * t_secs).sin(),
            0.2 * (0.5 * t_secs).sin(),
            0.15 * t_secs.sin(),
        ),
        shoulder: Sides::from_fn(|side| {
            let k = if side == ubk_core::model::Side::Right {
                1.0
            } else {
                -1.0
            };
            Vec3::new(
                k * 0.4 * (0.9 * t_secs).sin(),
                -0.6 * (0.6 * t_secs).sin(),
                0.2 * t_secs.sin(),
            )
        }),
        elbow_rad: Sides::from_fn(|_| 0.9 * (1.0 - (0.8 * t_secs).cos())),
    }
}

/// An OpenSense orientation file of `rows` rows at 100 Hz, y up, as OpenSense writes one.
fn sto_text(model: &BodyModel, rows: usize) -> String {
    let y_from_z = so3::exp_quat(&Vec3::new(-core::f64::consts::FRAC_PI_2, 0.0, 0.0));
    let columns: Vec<&str> = Segment::ALL.map(default_sto_column).to_vec();
    let mut text = format!(
        "DataRate=100.000000\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.4\nendheader\ntime\t{}\n",
        columns.join("\t")
    );
    let facing = so3::exp_quat(&Vec3::new(0.0, 0.0, 0.4));
    for i in 0..rows {
        let t = i as f64 * 0.01;
        let pose = forward(model, &facing, &motion_at(t));
        text.push_str(&format!("{t:.6}"));
        for s in Segment::ALL {
            let q = y_from_z * model.world_from_sensor(s, &pose.world_from_segment[s]);
            text.push_str(&format!("\t{:.9},{:.9},{:.9},{:.9}", q.w, q.i, q.j, q.k));
        }
        text.push('\n');
    }
    text
}

/// What a stage cost, seconds: wall clock, and the thread's own time on a CPU (which leaves
/// out the time other processes had the CPU, and the time spent waiting for the disk).
#[derive(Debug, Clone, Copy)]
struct Cost {
    wall_secs: f64,
    cpu_secs: f64,
}

impl std::ops::Add for Cost {
    type Output = Cost;
    fn add(self, other: Cost) -> Cost {
        Cost {
            wall_secs: self.wall_secs + other.wall_secs,
            cpu_secs: self.cpu_secs + other.cpu_secs,
        }
    }
}

/// This thread's time on a CPU so far, seconds (`CLOCK_THREAD_CPUTIME_ID`); NaN if the
/// clock cannot be read.
fn thread_cpu_secs() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec for the duration of the call.
    let status = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut t) };
    if status == 0 {
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    } else {
        f64::NAN
    }
}

/// Runs `f` [`PASSES`] times; the fastest pass's cost (wall and CPU each the least of the
/// passes) and the last result.
fn fastest<T>(mut f: impl FnMut() -> T) -> (Cost, T) {
    let mut best = Cost {
        wall_secs: f64::INFINITY,
        cpu_secs: f64::INFINITY,
    };
    let mut result = None;
    for _ in 0..PASSES {
        let cpu0 = thread_cpu_secs();
        let t0 = Instant::now();
        let r = f();
        best.wall_secs = best.wall_secs.min(t0.elapsed().as_secs_f64());
        best.cpu_secs = best.cpu_secs.min(thread_cpu_secs() - cpu0);
        result = Some(r);
    }
    match result {
        Some(r) => (best, r),
        None => unreachable!("PASSES is not zero"),
    }
}

/// One row of the table.
fn line(stage: &str, cost: Cost, frames: usize) {
    let per_frame = |secs: f64| secs * 1e6 / frames.max(1) as f64;
    println!(
        "  {stage:<30} {:>9.3} {:>9.3}   ({:.1} ms wall)",
        per_frame(cost.wall_secs),
        per_frame(cost.cpu_secs),
        cost.wall_secs * 1e3
    );
}

/// The table's column heads.
fn head(title: &str) {
    println!(
        "{title}\n  {:<30} {:>9} {:>9}   µs/frame",
        "stage", "wall", "cpu"
    );
}

/// Writes the export of `ending`'s format to `out` (no file: the cost of the text alone).
fn write_to(
    ending: &str,
    out: &mut dyn std::io::Write,
    frames: &[BodyFrame],
    model: &BodyModel,
) -> Result<(), ubk_host::export::ExportError> {
    match ending {
        ".csv" => write_csv(out, frames, &mut |_| {}),
        ".mot" => write_mot(out, frames, &mut |_| {}),
        "_joints.mot" => write_joints_mot(out, frames, &mut |_| {}),
        ".sto" => write_sto(out, frames, model, &mut |_| {}),
        _ => write_bvh(out, frames, model, &mut |_| {}),
    }
}

/// Times every export of `frames` into `dir` (named `stem` + each format's ending); returns
/// the CSV's cost.
fn time_exports(dir: &Path, stem: &str, frames: &[BodyFrame], model: &BodyModel) -> Cost {
    let mut csv = Cost {
        wall_secs: f64::NAN,
        cpu_secs: f64::NAN,
    };
    for ending in FORMATS {
        let path: PathBuf = dir.join(format!("{stem}{ending}"));
        let (secs, result) = fastest(|| export_file(&path, frames, model, &mut |_| {}));
        if let Err(e) = result {
            eprintln!("export {}: {e}", path.display());
            std::process::exit(1);
        }
        let size = std::fs::metadata(&path).map_or(0, |m| m.len());
        line(
            &format!("write {ending} ({:.1} MB)", size as f64 / 1e6),
            secs,
            frames.len(),
        );
        let (text_secs, _) = fastest(|| write_to(ending, &mut std::io::sink(), frames, model));
        line("  of which text (no file)", text_secs, frames.len());
        if ending == ".csv" {
            csv = secs;
        }
        match std::env::var_os("UBK_IO_COST_KEEP") {
            Some(keep) => {
                let kept = Path::new(&keep).join(format!("{stem}{ending}"));
                if let Err(e) = std::fs::rename(&path, &kept) {
                    eprintln!("{}: {e}", kept.display());
                }
            }
            None => {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
    csv
}

fn main() {
    let mut args = std::env::args().skip(1);
    let rows: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(50_000);
    let recording_secs: f64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(60.0);
    let Ok(model) = BodyModel::from_height(1.75) else {
        eprintln!("no model for 1.75 m");
        std::process::exit(1);
    };
    let dir = std::env::temp_dir().join(format!("ubk-io-cost-{}", std::process::id()));
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("{}: {e}", dir.display());
        std::process::exit(1);
    }

    // The .sto.
    let sto_path = dir.join("take.sto");
    let text = sto_text(&model, rows);
    if let Err(e) = std::fs::write(&sto_path, &text) {
        eprintln!("{}: {e}", sto_path.display());
        std::process::exit(1);
    }
    head(&format!(
        ".sto: {rows} rows, six sensors ({:.1} MB)",
        text.len() as f64 / 1e6
    ));
    let names = SegmentMap::from_fn(|s| default_sto_column(s).to_string());
    let (read_secs, read) = fastest(|| {
        std::fs::read_to_string(&sto_path)
            .map_err(|e| e.to_string())
            .and_then(|t| read_sto(&t, &names, UpAxis::Y).map_err(|e| e.to_string()))
    });
    let sto_rows = match read {
        Ok(r) => r,
        Err(e) => {
            eprintln!("{}: {e}", sto_path.display());
            std::process::exit(1);
        }
    };
    line("read (file + parse)", read_secs, rows);
    let (parse_secs, _) = fastest(|| read_sto(&text, &names, UpAxis::Y).map(|r| r.len()));
    line("  of which parse (in memory)", parse_secs, rows);
    let (solve_secs, (frames, _)) = fastest(|| solve_rows(&sto_rows, &model, None, &mut |_| {}));
    line("solve (per frame, 1 thread)", solve_secs, rows);
    let csv = time_exports(&dir, "sto-out", &frames, &model);
    line(
        "end to end (read+solve+csv)",
        read_secs + solve_secs + csv,
        rows,
    );
    let _ = std::fs::remove_file(&sto_path);

    // The recording.
    let Some(run) = OfflineRun::generate(
        &RigConfig::realistic(MotionScript::Random { seed: 9 }, 9),
        Some(recording_secs),
    ) else {
        eprintln!("could not build the simulated rig");
        std::process::exit(1);
    };
    let rec_path = dir.join("take.ubkrec");
    if let Err(e) = Capture::from_simulation(&run).write(&rec_path) {
        eprintln!("{}: {e}", rec_path.display());
        std::process::exit(1);
    }
    let size = std::fs::metadata(&rec_path).map_or(0, |m| m.len());
    let (read_secs, capture) = fastest(|| Capture::read(&rec_path));
    let capture = match capture {
        Ok(c) => c,
        Err(e) => {
            eprintln!("{}: {e}", rec_path.display());
            std::process::exit(1);
        }
    };
    let (solve_secs, (frames, _)) = fastest(|| solve_capture(&capture, &model, None, &mut |_| {}));
    let n = frames.len();
    head(&format!(
        "recording: {recording_secs} s simulated, {} chunks, {n} body frames ({:.1} MB)",
        capture.chunks.len(),
        size as f64 / 1e6
    ));
    line("read (file + decode)", read_secs, n);
    line("solve (pipeline, 1 thread)", solve_secs, n);
    let csv = time_exports(&dir, "rec-out", &frames, &model);
    line(
        "end to end (read+solve+csv)",
        read_secs + solve_secs + csv,
        n,
    );
    let _ = std::fs::remove_file(&rec_path);
    let _ = std::fs::remove_dir(&dir);
}
