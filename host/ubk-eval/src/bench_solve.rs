//! `ubk bench solve`: what an offline solve costs, and what the smoother buys.
//!
//! * **Cost** (one thread, process start excluded): the library calls `ubk solve` makes —
//!   read the input, solve every frame, write a CSV to a temporary file — on a generated
//!   `.sto` (100 Hz; each frame exported as it is solved, as `ubk solve --per-frame` does for
//!   an `.sto`) and on a simulated recording (200 Hz), per-frame mode; and the
//!   smoother's own cost per frame ([`ubk_host::smooth::smooth_frames`], everything included:
//!   unwrap, noise estimate, the three blocks, forward kinematics).
//! * **Accuracy**: synthetic takes made by forward kinematics of simulator motion at 100 Hz
//!   (through non-trivial sensor mounts), with white orientation noise of σ = 0, 1, 2, 5° per
//!   axis on every sensor, or with slowly varying (drift-like) errors of the same rms per axis
//!   (each sensor's error a sum of three sinusoids per axis with periods of 4–30 s), solved
//!   per frame and smoothed; RMS errors against the truth: elbows (angle), shoulders (angle
//!   of the rotation between solved and true), wrists (cm, 3D). Motions: the simulator's
//!   random script 1, the fastest of the simulator's scripts (by peak joint speed), and
//!   real motion from BROAD (each shoulder moves as a trial's optically measured sensor
//!   orientation, at its own 285.7 Hz) when `../shared/data/broad` is there.
//!
//! Deterministic (fixed seeds). Prints a table, then one JSON object as the last line.

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, anyhow, bail};
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};
use ubk_host::capture::Capture;
use ubk_host::export::{ExportStream, GridPlan, export_file};
use ubk_host::offline::{solve_capture, solve_rows, solve_rows_each};
use ubk_host::pipeline::{BodyFrame, FrameSolver, SensorStates};
use ubk_host::smooth::{SmootherConfig, smooth_frames};
use ubk_host::sto::{StoRow, UpAxis, default_sto_column, read_sto};
use ubk_sim::motion::{Motion, MotionScript};
use ubk_sim::rig::{OfflineRun, RigConfig};
use ubk_sim::rng::SimRng;

/// Arguments of `ubk bench solve`.
#[derive(clap::Args)]
pub struct Args {
    /// Frames of the generated `.sto` (100 Hz).
    #[arg(long, default_value_t = 30_000)]
    pub frames: usize,
    /// Seconds of the simulated recording (200 Hz: 100 s is 20,000 frames).
    #[arg(long, default_value_t = 100.0)]
    pub recording_secs: f64,
    /// Directory of the BROAD trials (skipped if absent).
    #[arg(long, default_value = "../shared/data/broad")]
    pub broad: PathBuf,
}

const RATE_HZ: f64 = 100.0;

/// Non-trivial sensor mounts, as a calibration would find them.
pub fn mounts() -> SegmentMap<Quat> {
    SegmentMap::from_fn(|s| {
        let i = s.index() as f64;
        so3::exp_quat(&Vec3::new(0.3 * i - 0.7, 0.5 - 0.2 * i, 0.9 * (i - 2.5)))
    })
}

/// A take's truth: times, pelvis orientations and joint variables.
struct Truth {
    name: String,
    t_secs: Vec<f64>,
    pelvis: Vec<Quat>,
    joints: Vec<JointVariables>,
}

/// `frames` of a simulator script at 100 Hz.
fn script_truth(script: MotionScript, frames: usize) -> Truth {
    let motion = Motion::new(script);
    let mut t = Truth {
        name: script.name(),
        t_secs: Vec::new(),
        pelvis: Vec::new(),
        joints: Vec::new(),
    };
    for k in 0..frames {
        let time = k as f64 / RATE_HZ;
        let p = motion.pose_at(time);
        t.t_secs.push(time);
        t.pelvis.push(p.world_from_pelvis);
        t.joints.push(p.joints);
    }
    t
}

/// Peak joint speed of a script (rad/s, any variable).
fn peak_speed(script: MotionScript) -> f64 {
    let motion = Motion::new(script);
    let dt = 0.01;
    let mut peak = 0.0_f64;
    let mut prev = motion.pose_at(0.0).joints.to_array();
    let mut t = dt;
    while t < motion.duration_secs() {
        let q = motion.pose_at(t).joints.to_array();
        for (a, b) in q.iter().zip(prev) {
            peak = peak.max((a - b).abs() / dt);
        }
        prev = q;
        t += dt;
    }
    peak
}

/// Real motion: each shoulder turns as a BROAD trial's optical reference orientation
/// (relative to its first valid sample), the elbows and waist as the random script's.
fn broad_truth(dir: &Path, right: &str, left: &str, frames: usize) -> anyhow::Result<Truth> {
    let read = |name: &str| {
        let path = dir.join(format!("{name}.csv.gz"));
        crate::broad::read_trial(&path).map_err(|e| anyhow!("{}: {e}", path.display()))
    };
    let (r, l) = (read(right)?, read(left)?);
    let valid = |s: &crate::broad::BroadSample| s.truth_wxyz.iter().all(|v| v.is_finite());
    let to_quat = |w: &[f64; 4]| {
        let mut q = Quat::identity().into_inner();
        (q.w, q.i, q.j, q.k) = (w[0], w[1], w[2], w[3]);
        Quat::from_quaternion(q)
    };
    let (Some(r0), Some(l0)) = (
        r.samples.iter().find(|s| valid(s)),
        l.samples.iter().find(|s| valid(s)),
    ) else {
        bail!("BROAD trials {right}, {left}: no optical reference");
    };
    let (r0, l0) = (to_quat(&r0.truth_wxyz), to_quat(&l0.truth_wxyz));
    // A hanging arm: the trial's rotation applied about the relaxed shoulder pose.
    let base = Vec3::new(0.0, -0.35, 0.0);
    let other = Motion::new(MotionScript::Random { seed: 1 });
    let mut t = Truth {
        name: format!("broad {right} / {left}"),
        t_secs: Vec::new(),
        pelvis: Vec::new(),
        joints: Vec::new(),
    };
    let mut last_r = Vec3::zeros();
    let mut last_l = Vec3::zeros();
    for (a, b) in r.samples.iter().zip(&l.samples) {
        if t.t_secs.len() >= frames {
            break;
        }
        if !valid(a) || !valid(b) {
            continue;
        }
        let time = a.t_secs;
        let p = other.pose_at(3.0 + time);
        let mut q = p.joints;
        let sr = so3::log_quat(&(so3::exp_quat(&base) * r0.inverse() * to_quat(&a.truth_wxyz)));
        let sl = so3::log_quat(&(so3::exp_quat(&base) * l0.inverse() * to_quat(&b.truth_wxyz)));
        last_r = ubk_core::smooth::unwrap_rotvec(&sr, &last_r);
        last_l = ubk_core::smooth::unwrap_rotvec(&sl, &last_l);
        q.shoulder = Sides {
            right: last_r,
            left: last_l,
        };
        t.t_secs.push(time);
        t.pelvis.push(p.world_from_pelvis);
        t.joints.push(q);
    }
    Ok(t)
}

/// An error on the sensors.
#[derive(Debug, Clone, Copy)]
enum Noise {
    /// White, σ per axis (rad).
    White(f64),
    /// Slowly varying, rms per axis (rad).
    Drift(f64),
}

impl Noise {
    fn label(&self) -> String {
        match self {
            Noise::White(s) => format!("white {:.0}°", s.to_degrees()),
            Noise::Drift(s) => format!("drift {:.0}°", s.to_degrees()),
        }
    }
}

/// The drift-like error of one sensor: per axis three sinusoids (periods 4–30 s, random
/// phases), scaled to an rms of `rms` per axis.
struct Drift {
    terms: [[(f64, f64); 3]; 3],
}

impl Drift {
    fn new(rng: &mut SimRng) -> Self {
        Self {
            terms: std::array::from_fn(|_| {
                std::array::from_fn(|_| {
                    (
                        std::f64::consts::TAU / rng.range(4.0, 30.0),
                        rng.range(0.0, std::f64::consts::TAU),
                    )
                })
            }),
        }
    }

    fn at(&self, t: f64, rms: f64) -> Vec3 {
        // Three unit sinusoids have an rms of √(3/2).
        let k = rms / 1.5f64.sqrt();
        Vec3::from_fn(|i, _| {
            k * self.terms[i]
                .iter()
                .map(|(w, p)| (w * t + p).sin())
                .sum::<f64>()
        })
    }
}

/// Per-frame and smoothed RMS errors of one take.
#[derive(Debug, Clone, Copy, Default)]
struct Errors {
    elbow_deg: f64,
    shoulder_deg: f64,
    wrist_cm: f64,
}

fn errors(frames: &[BodyFrame], truth: &Truth, model: &BodyModel) -> Errors {
    let (mut e, mut s, mut w) = (0.0, 0.0, 0.0);
    for ((f, q), pelvis) in frames.iter().zip(&truth.joints).zip(&truth.pelvis) {
        let true_pose = forward(model, pelvis, q);
        for side in Side::ALL {
            e += (f.joints.elbow_rad[side] - q.elbow_rad[side]).powi(2);
            s += so3::exp_quat(&f.joints.shoulder[side])
                .angle_to(&so3::exp_quat(&q.shoulder[side]))
                .powi(2);
            w += (f.pose.wrist_in_world_m[side] - true_pose.wrist_in_world_m[side]).norm_squared();
        }
    }
    let n = (2 * frames.len().max(1)) as f64;
    Errors {
        elbow_deg: (e / n).sqrt().to_degrees(),
        shoulder_deg: (s / n).sqrt().to_degrees(),
        wrist_cm: 100.0 * (w / n).sqrt(),
    }
}

/// One accuracy row.
struct Row {
    take: String,
    noise: String,
    per_frame: Errors,
    smoothed: Errors,
}

fn accuracy(truth: &Truth, noise: Noise, model: &BodyModel, seed: u64) -> Row {
    let mut rng = SimRng::new(seed);
    let drifts: Vec<Drift> = Segment::ALL.iter().map(|_| Drift::new(&mut rng)).collect();
    let mut solver = FrameSolver::new(*model);
    let no = SensorStates::default();
    let frames: Vec<BodyFrame> = (0..truth.t_secs.len())
        .map(|k| {
            let t = truth.t_secs[k];
            let clean = forward(model, &truth.pelvis[k], &truth.joints[k]).world_from_sensor(model);
            let sensors = SegmentMap::from_fn(|s| {
                let e = match noise {
                    Noise::White(sigma) => rng.normal3(sigma),
                    Noise::Drift(rms) => drifts[s.index()].at(t, rms),
                };
                clean[s] * so3::exp_quat(&e)
            });
            solver.solve(t, &sensors, no)
        })
        .collect();
    let (smoothed, _) = smooth_frames(&frames, model, &SmootherConfig::default());
    Row {
        take: truth.name.clone(),
        noise: noise.label(),
        per_frame: errors(&frames, truth, model),
        smoothed: errors(&smoothed, truth, model),
    }
}

/// A 100 Hz `.sto` of `frames` rows (y up) of the random script with 1° of white noise, through
/// `model`'s mounts: what `ubk bench solve` times (and `examples/solve_stages.rs` too).
pub fn sto_text(model: &BodyModel, frames: usize) -> String {
    let truth = script_truth(MotionScript::Random { seed: 1 }, frames);
    let mut rng = SimRng::new(5);
    let y_from_z = so3::exp_quat(&Vec3::new(-std::f64::consts::FRAC_PI_2, 0.0, 0.0));
    let columns: Vec<&str> = Segment::ALL
        .iter()
        .map(|s| default_sto_column(*s))
        .collect();
    let mut text = format!(
        "DataRate=100.000000\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.4\nendheader\ntime\t{}\n",
        columns.join("\t")
    );
    for k in 0..frames {
        let pose = forward(model, &truth.pelvis[k], &truth.joints[k]);
        text.push_str(&format!("{:.5}", truth.t_secs[k]));
        for s in Segment::ALL {
            let w = y_from_z
                * model.world_from_sensor(s, &pose.world_from_segment[s])
                * so3::exp_quat(&rng.normal3(1f64.to_radians()));
            text.push_str(&format!("\t{:.9},{:.9},{:.9},{:.9}", w.w, w.i, w.j, w.k));
        }
        text.push('\n');
    }
    text
}

/// Removes the last pass's output `path` before a timed pass, so that every pass writes a
/// new file, as a solve into a new output name does.
///
/// Replacing an existing file makes the kernel free the old file's cached pages when the new
/// one is renamed over it: 15–16 ms for a cached 22 MB file on this machine (Python's
/// `os.unlink` of one took as long), half a microsecond per frame of the 30,000-frame `.sto`.
/// That is the file system discarding the last result, not the solve's read, solve and
/// write, and only the passes after the first would pay it.
pub fn fresh_output(path: &Path) -> anyhow::Result<()> {
    match std::fs::remove_file(path) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
            Err(anyhow!("{}: {e}", path.display()))
        }
        _ => Ok(()),
    }
}

/// Microseconds per frame of `f`, which returns the frames it handled (best of `passes`),
/// each pass into a new file at `output` if it writes one ([`fresh_output`]).
fn time_per_frame(
    passes: usize,
    output: Option<&Path>,
    mut f: impl FnMut() -> anyhow::Result<usize>,
) -> anyhow::Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..passes {
        if let Some(path) = output {
            fresh_output(path)?;
        }
        let t0 = Instant::now();
        let n = f()?;
        let dt = t0.elapsed().as_secs_f64();
        best = best.min(1e6 * dt / n.max(1) as f64);
    }
    Ok(best)
}

/// Refuses a `.sto` or a recording too short to time.
fn check_args(args: &Args) -> anyhow::Result<()> {
    if args.frames < 100 || args.recording_secs.is_nan() || args.recording_secs < 5.0 {
        bail!("need at least 100 frames and 5 s of recording");
    }
    Ok(())
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_args(&args)?;
    let model = BodyModel::from_height(1.75)
        .context("body height")?
        .with_mounts(mounts());
    let tmp = std::env::temp_dir().join(format!("ubk-bench-solve-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).with_context(|| tmp.display().to_string())?;
    let result = bench(&args, &model, &tmp);
    let _ = std::fs::remove_dir_all(&tmp);
    result
}

/// What the cost measurements found, µs per frame (best of their passes).
struct Cost {
    sto_frames: usize,
    sto_us: f64,
    smooth_us: f64,
    recording_frames: usize,
    recording_us: f64,
}

/// Times `ubk solve`'s library calls on a generated `.sto` of `frames` rows, per frame (read,
/// parse, solve each frame and write it to a CSV as it goes, as `ubk solve --per-frame`
/// does: [`sto_per_frame`]), and the smoother on its frames, in `tmp`.
fn measure_sto(model: &BodyModel, tmp: &Path, frames: usize) -> anyhow::Result<(usize, f64, f64)> {
    let sto_path = tmp.join("take.sto");
    std::fs::write(&sto_path, sto_text(model, frames))
        .with_context(|| sto_path.display().to_string())?;
    let csv = tmp.join("out.csv");
    let sto_us = time_per_frame(STO_PASSES, Some(&csv), || {
        sto_per_frame(&sto_path, &csv, model)
    })?;
    let (sto_frames, _) = solve_rows(&bench_rows(&sto_path)?, model, None, &mut |_| {});
    let smooth_us = time_per_frame(3, None, || {
        let (f, _) = smooth_frames(black_box(&sto_frames), model, &SmootherConfig::default());
        Ok(f.len())
    })?;
    Ok((sto_frames.len(), sto_us, smooth_us))
}

/// Timed passes over the `.sto` (best of them is reported): its passes take a tenth of a
/// second each, and this machine's wall times swing by ±10 % from one to the next.
const STO_PASSES: usize = 5;

/// The rows of the bench's `.sto` at `path` (its default columns, Y up).
fn bench_rows(path: &Path) -> anyhow::Result<Vec<StoRow>> {
    let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
    let names = SegmentMap::from_fn(|s| default_sto_column(s).to_string());
    read_sto(&text, &names, UpAxis::Y).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// What `ubk solve take.sto --per-frame --out take.csv` does once the model is known: read
/// and parse the `.sto`, solve each frame and write it to the CSV as it goes
/// ([`ExportStream`]); the frames solved.
pub fn sto_per_frame(sto: &Path, csv: &Path, model: &BodyModel) -> anyhow::Result<usize> {
    let rows = bench_rows(sto)?;
    let times: Vec<f64> = rows.iter().map(|r| r.t_secs).collect();
    let plan = GridPlan::of_sorted_times(&times).map_err(|e| anyhow!("{e}"))?;
    let mut stream = ExportStream::create(csv, plan, model)
        .map_err(|e| anyhow!("{e}"))?
        .ok_or_else(|| anyhow!("{}: not a format written as it goes", csv.display()))?;
    let mut n = 0;
    solve_rows_each(&rows, model, &mut |_| {}, &mut |frame| {
        n += 1;
        stream.push(frame)
    })
    .map_err(|e| anyhow!("{e}"))?;
    stream.finish().map_err(|e| anyhow!("{e}"))?;
    Ok(n)
}

/// Times `ubk solve`'s library calls on a simulated recording of `secs` (read, solve, write
/// a CSV), in `tmp`: the frames solved and µs per frame.
fn measure_recording(model: &BodyModel, tmp: &Path, secs: f64) -> anyhow::Result<(usize, f64)> {
    let config = RigConfig::realistic(MotionScript::Random { seed: 1 }, 3);
    let sim = OfflineRun::generate(&config, Some(secs))
        .ok_or_else(|| anyhow!("could not build the simulated rig"))?;
    let rec_path = tmp.join("take.ubkrec");
    Capture::from_simulation(&sim)
        .write(&rec_path)
        .map_err(|e| anyhow!("{}: {e}", rec_path.display()))?;
    let csv = tmp.join("out.csv");
    let mut recording_frames = 0;
    let recording_us = time_per_frame(2, Some(&csv), || {
        let capture = Capture::read(&rec_path).map_err(|e| anyhow!("{e}"))?;
        let m = capture
            .calibrated_model
            .or(capture.body_model)
            .unwrap_or(*model);
        let (frames, _) = solve_capture(&capture, &m, None, &mut |_| {});
        export_file(&csv, &frames, &m, &mut |_| {}).map_err(|e| anyhow!("{e}"))?;
        recording_frames = frames.len();
        Ok(frames.len())
    })?;
    Ok((recording_frames, recording_us))
}

/// The fastest by peak joint speed of the paper's scripts and random scripts 1–5: its peak
/// speed (rad/s) and the script.
fn fastest_script() -> (f64, MotionScript) {
    let candidates = MotionScript::PAPER
        .into_iter()
        .chain((1..=5).map(|seed| MotionScript::Random { seed }));
    candidates
        .map(|s| (peak_speed(s), s))
        .fold((0.0, MotionScript::ForearmRaise), |a, b| {
            if b.0 > a.0 { b } else { a }
        })
}

/// The accuracy rows: random script 1 with white and drift errors, the `fastest` script with
/// 2° of each, and the BROAD motion with 2° of each when `broad_dir` is a folder (the second
/// value says whether it was).
fn accuracy_rows(
    model: &BodyModel,
    fastest: MotionScript,
    broad_dir: &Path,
) -> anyhow::Result<(Vec<Row>, bool)> {
    let take_frames = 6000;
    let random = script_truth(MotionScript::Random { seed: 1 }, take_frames);
    let fastest_truth = script_truth(fastest, take_frames);
    let mut rows = Vec::new();
    let deg = f64::to_radians;
    for sigma in [0.0, 1.0, 2.0, 5.0] {
        rows.push(accuracy(&random, Noise::White(deg(sigma)), model, 10));
    }
    for rms in [1.0, 2.0, 5.0] {
        rows.push(accuracy(&random, Noise::Drift(deg(rms)), model, 11));
    }
    for noise in [Noise::White(deg(2.0)), Noise::Drift(deg(2.0))] {
        rows.push(accuracy(&fastest_truth, noise, model, 12));
    }
    if !broad_dir.is_dir() {
        eprintln!(
            "warning: {}: no BROAD trials there; the real-motion rows are left out",
            broad_dir.display()
        );
        return Ok((rows, false));
    }
    let b = broad_truth(
        broad_dir,
        "21_undisturbed_fast_combined",
        "07_undisturbed_fast_rotation_B",
        12_000,
    )?;
    for noise in [Noise::White(deg(2.0)), Noise::Drift(deg(2.0))] {
        rows.push(accuracy(&b, noise, model, 13));
    }
    Ok((rows, true))
}

/// Prints the cost figures and the accuracy table.
fn print_table(args: &Args, cost: &Cost, fastest: (f64, MotionScript), rows: &[Row]) {
    println!(
        "ubk bench solve: .sto {} frames at {RATE_HZ} Hz, recording {} frames ({} s at 200 Hz), one thread",
        cost.sto_frames, cost.recording_frames, args.recording_secs
    );
    println!("{:<34} {:>10}", "figure", "value");
    println!(
        "{:<34} {:>10.2}",
        "sto_us_per_frame (per-frame)", cost.sto_us
    );
    println!(
        "{:<34} {:>10.2}",
        "recording_us_per_frame (per-frame)", cost.recording_us
    );
    println!("{:<34} {:>10.2}", "smooth_us_per_frame", cost.smooth_us);
    println!(
        "fastest simulator script: {} (peak joint speed {:.1} rad/s)",
        fastest.1.name(),
        fastest.0
    );
    println!();
    println!(
        "{:<44} {:<9} {:>21}   {:>21}",
        "take", "error", "per-frame el/sh/wr", "smoothed el/sh/wr"
    );
    println!(
        "{:<44} {:<9} {:>21}   {:>21}",
        "", "", "(°, °, cm)", "(°, °, cm)"
    );
    for r in rows {
        let f = |e: &Errors| {
            format!(
                "{:>5.2} {:>5.2} {:>5.2}",
                e.elbow_deg, e.shoulder_deg, e.wrist_cm
            )
        };
        println!(
            "{:<44} {:<9} {:>21}   {:>21}",
            r.take,
            r.noise,
            f(&r.per_frame),
            f(&r.smoothed)
        );
    }
}

/// The last line: one JSON object with the cost figures and every accuracy row.
fn json(cost: &Cost, fastest: MotionScript, broad: bool, rows: &[Row]) -> serde_json::Value {
    let json_errors = |e: &Errors| {
        serde_json::json!({
            "elbow_rms_deg": e.elbow_deg,
            "shoulder_rms_deg": e.shoulder_deg,
            "wrist_rms_cm": e.wrist_cm,
        })
    };
    serde_json::json!({
        "bench": "solve",
        "sto_frames": cost.sto_frames,
        "recording_frames": cost.recording_frames,
        "sto_us_per_frame": cost.sto_us,
        "recording_us_per_frame": cost.recording_us,
        "smooth_us_per_frame": cost.smooth_us,
        "fastest_script": fastest.name(),
        "broad": broad,
        "accuracy": rows.iter().map(|r| serde_json::json!({
            "take": r.take,
            "error": r.noise,
            "per_frame": json_errors(&r.per_frame),
            "smoothed": json_errors(&r.smoothed),
        })).collect::<Vec<_>>(),
    })
}

/// Measures, then prints the table and the JSON line; temporary files go to `tmp`.
fn bench(args: &Args, model: &BodyModel, tmp: &Path) -> anyhow::Result<()> {
    let (sto_frames, sto_us, smooth_us) = measure_sto(model, tmp, args.frames)?;
    let (recording_frames, recording_us) = measure_recording(model, tmp, args.recording_secs)?;
    let cost = Cost {
        sto_frames,
        sto_us,
        smooth_us,
        recording_frames,
        recording_us,
    };
    let fastest = fastest_script();
    let (rows, broad) = accuracy_rows(model, fastest.1, &args.broad)?;
    print_table(args, &cost, fastest, &rows);
    println!("{}", json(&cost, fastest.1, broad, &rows));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> BodyModel {
        BodyModel::from_height(1.75).unwrap().with_mounts(mounts())
    }

    #[test]
    fn a_short_take_or_recording_is_refused() {
        let args = |frames, recording_secs| Args {
            frames,
            recording_secs,
            broad: PathBuf::from("nowhere"),
        };
        assert!(check_args(&args(100, 5.0)).is_ok());
        for a in [args(99, 5.0), args(100, 4.9), args(100, f64::NAN)] {
            let e = check_args(&a).unwrap_err().to_string();
            assert!(e.contains("at least 100 frames and 5 s"), "{e}");
        }
    }

    #[test]
    fn drift_has_the_asked_rms_per_axis() {
        let drift = Drift::new(&mut SimRng::new(3));
        let rms = 0.02;
        // Long enough for the slowest period (30 s) to average out.
        let n = 200_000;
        let mut sum = Vec3::zeros();
        for k in 0..n {
            let e = drift.at(k as f64 * 0.01, rms);
            sum += e.component_mul(&e);
        }
        for axis in 0..3 {
            let measured = (sum[axis] / n as f64).sqrt();
            assert!(
                (measured - rms).abs() < 0.1 * rms,
                "axis {axis}: {measured}"
            );
        }
    }

    #[test]
    fn noise_free_sensors_solve_to_the_truth_and_noise_costs_accuracy() {
        let model = model();
        let truth = script_truth(MotionScript::Random { seed: 1 }, 400);
        let clean = accuracy(&truth, Noise::White(0.0), &model, 10);
        assert_eq!(clean.noise, "white 0°");
        for e in [clean.per_frame, clean.smoothed] {
            assert!(e.elbow_deg < 1e-6 && e.shoulder_deg < 1e-6 && e.wrist_cm < 1e-6);
        }
        let noisy = accuracy(&truth, Noise::White(2f64.to_radians()), &model, 10);
        assert_eq!(noisy.noise, "white 2°");
        assert!(noisy.per_frame.elbow_deg > 1.0, "{:?}", noisy.per_frame);
        // White noise is what the smoother removes.
        assert!(noisy.smoothed.elbow_deg < noisy.per_frame.elbow_deg);
        assert!(noisy.smoothed.wrist_cm < noisy.per_frame.wrist_cm);
    }

    #[test]
    fn the_fastest_script_is_at_least_as_fast_as_every_candidate() {
        let (speed, script) = fastest_script();
        assert_eq!(peak_speed(script), speed);
        for s in MotionScript::PAPER {
            assert!(peak_speed(s) <= speed, "{}", s.name());
        }
    }

    #[test]
    fn the_json_has_the_cost_figures_and_a_row_per_take() {
        let cost = Cost {
            sto_frames: 100,
            sto_us: 5.0,
            smooth_us: 8.0,
            recording_frames: 1000,
            recording_us: 17.0,
        };
        let errors = Errors {
            elbow_deg: 1.0,
            shoulder_deg: 2.0,
            wrist_cm: 3.0,
        };
        let row = Row {
            take: "random-1".into(),
            noise: "white 1°".into(),
            per_frame: errors,
            smoothed: Errors::default(),
        };
        let json = json(&cost, MotionScript::Random { seed: 3 }, false, &[row]);
        assert_eq!(json.as_object().unwrap().len(), 9);
        assert_eq!(json["bench"], "solve");
        assert_eq!(json["fastest_script"], "random-3");
        assert_eq!(json["broad"], false);
        assert_eq!(json["recording_us_per_frame"], 17.0);
        let rows = json["accuracy"].as_array().unwrap();
        assert_eq!(rows.len(), 1);
        assert_eq!(rows[0]["take"], "random-1");
        assert_eq!(rows[0]["per_frame"]["shoulder_rms_deg"], 2.0);
        assert_eq!(rows[0]["smoothed"]["wrist_rms_cm"], 0.0);
    }
}
