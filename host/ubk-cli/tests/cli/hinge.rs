//! `ubk hinge` and `ubk fuse` on synthetic IMU logs: two sensors on a hinge with random mount
//! axes, their gyro, accelerometer and magnetometer signals computed exactly from the known
//! orientation trajectory, plus white noise.

use crate::support;
use std::path::Path;
use std::process::{Command, Output};
use support::workdir;
use ubk_sim::rng::Lcg;

use ubk_core::fusion::FusionQuat;
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};

/// Gravity's specific force at rest, world up (m/s²).
const UP_M_S2: [f64; 3] = [0.0, 0.0, 9.81];
/// The earth's field, world ENU (µT): north and down.
const FIELD_UT: [f64; 3] = [0.0, 20.0, -40.0];
/// Seconds still at the start (the angle's zero).
const STILL_SECS: f64 = 3.0;

/// A hinge: A's mount, the axis in A, B's mount relative to A, and the motion's phases.
struct Hinge {
    world_from_a0: Quat,
    axis_in_a: Vec3,
    a_from_b0: Quat,
    phase: [f64; 3],
    /// Moving at all (false: both segments still throughout).
    moves: bool,
}

impl Hinge {
    fn random(seed: u64) -> Self {
        let mut rng = Lcg(seed);
        let world_from_a0 = so3::exp_quat(&(rng.unit() * (rng.uniform() * 3.0)));
        let axis_in_a = rng.unit();
        let a_from_b0 = so3::exp_quat(&(rng.unit() * (rng.uniform() * 3.0)));
        let phase = [
            rng.uniform() * 6.0,
            rng.uniform() * 6.0,
            rng.uniform() * 6.0,
        ];
        Self {
            world_from_a0,
            axis_in_a,
            a_from_b0,
            phase,
            moves: true,
        }
    }

    fn axis_in_b(&self) -> Vec3 {
        self.a_from_b0.inverse() * self.axis_in_a
    }

    /// 0 while still, rising smoothly to 1 over the second after.
    fn ramp(&self, t: f64) -> f64 {
        if !self.moves {
            return 0.0;
        }
        let x = ((t - STILL_SECS) / 1.0).clamp(0.0, 1.0);
        x * x * (3.0 - 2.0 * x)
    }

    /// The true hinge angle (rad), 0 while still, flexion positive.
    fn angle_rad(&self, t: f64) -> f64 {
        let s = self.ramp(t);
        let u = (t - STILL_SECS).max(0.0);
        s * (0.75 * (1.0 - (1.3 * u).cos()) + 0.2 * (1.0 - (0.45 * u).cos()))
    }

    fn world_from_a(&self, t: f64) -> Quat {
        let s = self.ramp(t);
        let p = self.phase;
        let wander = Vec3::new(
            0.5 * ((0.6 * t + p[0]).sin() - p[0].sin()),
            0.4 * ((0.8 * t + p[1]).sin() - p[1].sin()),
            0.9 * ((0.3 * t + p[2]).sin() - p[2].sin()),
        );
        self.world_from_a0 * so3::exp_quat(&(wander * s))
    }

    fn world_from_b(&self, t: f64) -> Quat {
        self.world_from_a(t) * so3::exp_quat(&(self.axis_in_a * self.angle_rad(t))) * self.a_from_b0
    }
}

/// Writes the IMU log of the sensor whose orientation is `q(t)`, `n` rows `dt` apart from
/// `t0`, in the documented layout (no optical columns).
fn write_log(path: &Path, q: &dyn Fn(f64) -> Quat, t0: f64, dt: f64, n: usize, seed: u64) {
    let mut rng = Lcg(seed);
    let up = Vec3::from(UP_M_S2);
    let field = Vec3::from(FIELD_UT);
    let mut text = String::from("t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,mag_x,mag_y,mag_z\n");
    for k in 0..n {
        let t = t0 + k as f64 * dt;
        let h = 1e-5;
        let gyro = so3::log_quat(&(q(t - h).inverse() * q(t + h))) / (2.0 * h) + rng.normal3(0.01);
        let acc = q(t).inverse() * up + rng.normal3(0.05);
        let mag = q(t).inverse() * field + rng.normal3(0.3);
        text.push_str(&format!(
            "{t:.6},{:.6},{:.6},{:.6},{:.5},{:.5},{:.5},{:.4},{:.4},{:.4}\n",
            gyro.x, gyro.y, gyro.z, acc.x, acc.y, acc.z, mag.x, mag.y, mag.z
        ));
    }
    std::fs::write(path, text).expect("write log");
}

/// Both logs of `hinge`, A at `dt_a`, B at `dt_b` (B starting `offset_b` s later).
fn write_pair(dir: &Path, hinge: &Hinge, secs: f64, dt_a: f64, dt_b: f64, offset_b: f64) {
    write_log(
        &dir.join("a.csv"),
        &|t| hinge.world_from_a(t),
        0.0,
        dt_a,
        (secs / dt_a) as usize,
        11,
    );
    write_log(
        &dir.join("b.csv"),
        &|t| hinge.world_from_b(t),
        offset_b,
        dt_b,
        (secs / dt_b) as usize,
        12,
    );
}

fn ubk(args: &[&str], dir: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_ubk"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run ubk")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// The vector after `label` in stdout (`hinge axis in A: x y z`).
fn printed_axis(out: &Output, label: &str) -> Vec3 {
    let stdout = text(&out.stdout);
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix(label))
        .unwrap_or_else(|| panic!("no {label:?} in {stdout}"));
    let v: Vec<f64> = line
        .split_whitespace()
        .map(|s| s.parse().expect("axis component"))
        .collect();
    Vec3::new(v[0], v[1], v[2])
}

/// The angle between two directions (atan2: exact near zero, and the printed axes, rounded
/// to five decimals, are not exactly unit, which would clamp an acos to 0).
fn axis_error_deg(a: &Vec3, b: &Vec3) -> f64 {
    a.cross(b).norm().atan2(a.dot(b)).to_degrees()
}

/// The rows of an output CSV: time and the other cells as text.
fn read_rows(path: &Path, header: &str) -> Vec<(f64, Vec<String>)> {
    let body = std::fs::read_to_string(path).expect("output file");
    let mut lines = body.lines();
    assert_eq!(lines.next(), Some(header));
    assert!(
        !body.to_lowercase().contains("nan"),
        "a NaN in {}",
        path.display()
    );
    lines
        .map(|l| {
            let mut cells = l.split(',');
            let t = cells.next().and_then(|c| c.parse().ok()).expect("t_s");
            (t, cells.map(str::to_owned).collect())
        })
        .collect()
}

fn ok(out: &Output) {
    assert!(
        out.status.success(),
        "ubk failed: {}{}",
        text(&out.stdout),
        text(&out.stderr)
    );
}

/// Runs the batch estimate on `hinge`; checks the axes and returns the angle's RMS error (°).
fn check_batch(dir: &Path, hinge: &Hinge, extra: &[&str], axis_tol_deg: f64) -> f64 {
    let mut args = vec!["hinge", "a.csv", "b.csv", "--out", "angle.csv"];
    args.extend_from_slice(extra);
    let out = ubk(&args, dir);
    ok(&out);
    let ea = axis_error_deg(&printed_axis(&out, "hinge axis in A:"), &hinge.axis_in_a);
    let eb = axis_error_deg(&printed_axis(&out, "hinge axis in B:"), &hinge.axis_in_b());
    let rows = read_rows(&dir.join("angle.csv"), "t_s,angle_deg");
    let sq: f64 = rows
        .iter()
        .map(|(t, c)| {
            let a: f64 = c[0].parse().expect("angle");
            (a - hinge.angle_rad(*t).to_degrees()).powi(2)
        })
        .sum();
    let rms = (sq / rows.len() as f64).sqrt();
    eprintln!(
        "{extra:?}: axis error {ea:.4}° in A, {eb:.4}° in B; angle RMS error {rms:.2}° over {} rows\n{}",
        rows.len(),
        text(&out.stdout)
    );
    assert!(
        ea < axis_tol_deg && eb < axis_tol_deg,
        "axis errors {ea}° {eb}°"
    );
    rms
}

#[test]
fn the_axis_and_angle_of_random_hinges_are_recovered() {
    for seed in [1, 2, 3, 10, 11, 12] {
        let dir = workdir(&format!("batch{seed}"));
        let hinge = Hinge::random(seed);
        write_pair(&dir, &hinge, 30.0, 0.01, 0.01, 0.0);
        let rms = check_batch(&dir, &hinge, &[], 3.0);
        assert!(rms < 3.0, "seed {seed}: angle RMS error {rms}°");
    }
}

#[test]
fn without_a_still_period_the_zero_is_the_first_sample() {
    let dir = workdir("hinge_moving");
    let hinge = Hinge::random(9);
    // Both logs start 5 s in, mid-motion.
    let t0 = 5.0;
    write_log(
        &dir.join("a.csv"),
        &|t| hinge.world_from_a(t),
        t0,
        0.01,
        2500,
        1,
    );
    write_log(
        &dir.join("b.csv"),
        &|t| hinge.world_from_b(t),
        t0,
        0.01,
        2500,
        2,
    );
    let out = ubk(&["hinge", "a.csv", "b.csv", "--out", "angle.csv"], &dir);
    ok(&out);
    assert!(text(&out.stdout).contains("first sample: no still period found"));
    let rows = read_rows(&dir.join("angle.csv"), "t_s,angle_deg");
    let zero = hinge.angle_rad(rows[0].0);
    let truth: Vec<f64> = rows
        .iter()
        .map(|(t, _)| (hinge.angle_rad(*t) - zero).to_degrees())
        .collect();
    let (max, min) = truth
        .iter()
        .fold((0.0f64, 0.0f64), |(hi, lo), a| (hi.max(*a), lo.min(*a)));
    let sign = if -min > max { -1.0 } else { 1.0 };
    let sq: f64 = rows
        .iter()
        .zip(&truth)
        .map(|((_, c), a)| (c[0].parse::<f64>().expect("angle") - sign * a).powi(2))
        .sum();
    let rms = (sq / rows.len() as f64).sqrt();
    eprintln!("no still period: angle RMS error {rms:.2}°");
    assert!(rms < 3.0, "angle RMS error {rms}°");
}

#[test]
fn b_at_another_rate_and_start_is_interpolated_onto_a() {
    let dir = workdir("rates");
    let hinge = Hinge::random(4);
    // B at 60 Hz, starting 0.5 s later: only the overlap is written.
    write_pair(&dir, &hinge, 30.0, 0.01, 1.0 / 60.0, 0.5);
    let rms = check_batch(&dir, &hinge, &[], 3.0);
    assert!(rms < 3.0, "angle RMS error {rms}°");
    let rows = read_rows(&dir.join("angle.csv"), "t_s,angle_deg");
    assert!(rows[0].0 >= 0.5 - 1e-9, "first row at {}", rows[0].0);
}

#[test]
fn six_d_fusion_gives_the_axis_from_rates() {
    let dir = workdir("6d");
    let hinge = Hinge::random(5);
    write_pair(&dir, &hinge, 30.0, 0.01, 0.01, 0.0);
    let rms = check_batch(&dir, &hinge, &["--no-mag"], 3.0);
    assert!(rms < 4.0, "angle RMS error {rms}°");
}

#[test]
fn the_causal_angle_agrees_with_the_batch_after_warm_up() {
    let dir = workdir("causal");
    let hinge = Hinge::random(6);
    write_pair(&dir, &hinge, 30.0, 0.01, 0.01, 0.0);
    ok(&ubk(
        &["hinge", "a.csv", "b.csv", "--out", "batch.csv"],
        &dir,
    ));
    let out = ubk(
        &["hinge", "a.csv", "b.csv", "--out", "online.csv", "--causal"],
        &dir,
    );
    ok(&out);
    let batch = read_rows(&dir.join("batch.csv"), "t_s,angle_deg");
    let online = read_rows(&dir.join("online.csv"), "t_s,angle_deg,axis_ready");
    assert_eq!(batch.len(), online.len());
    let ready = online
        .iter()
        .position(|(_, c)| c[1] == "1")
        .expect("the online axis became ready");
    // Before it is ready the angle cell is empty; after, every row has one.
    assert!(
        online[..ready]
            .iter()
            .all(|(_, c)| c[0].is_empty() && c[1] == "0")
    );
    assert!(
        online[ready..]
            .iter()
            .all(|(_, c)| !c[0].is_empty() && c[1] == "1")
    );
    let warm_up = ready + 500;
    assert!(warm_up + 1000 < online.len(), "ready too late: row {ready}");
    let sq: f64 = online[warm_up..]
        .iter()
        .zip(&batch[warm_up..])
        .map(|((_, o), (_, b))| {
            let d = o[0].parse::<f64>().expect("online") - b[0].parse::<f64>().expect("batch");
            d * d
        })
        .sum();
    let rms = (sq / (online.len() - warm_up) as f64).sqrt();
    eprintln!(
        "causal: ready at row {ready} (t = {} s); RMS difference to the batch angle 5 s after: {rms:.5}°\n{}",
        online[ready].0,
        text(&out.stdout)
    );
    assert!(rms < 1.0, "causal vs batch RMS {rms}°");
}

/// Exit 1, one line `ubk: ...` containing every one of `needles`, no output file.
fn refused(out: &Output, dir: &Path, needles: &[&str]) {
    let err = text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}{}", text(&out.stdout));
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.starts_with("ubk: "), "{err}");
    for n in needles {
        assert!(err.contains(n), "{n:?} not in {err}");
    }
    assert!(!dir.join("angle.csv").exists());
    assert!(
        !text(&out.stdout).contains("wrote"),
        "{}",
        text(&out.stdout)
    );
}

#[test]
fn bad_input_is_refused_with_the_file_named() {
    let dir = workdir("errors");
    let hinge = Hinge::random(7);
    write_pair(&dir, &hinge, 12.0, 0.01, 0.01, 0.0);
    let args = |a: &'static str, b: &'static str| ["hinge", a, b, "--out", "angle.csv"];

    refused(&ubk(&args("a.csv", "none.csv"), &dir), &dir, &["none.csv"]);

    let good = std::fs::read_to_string(dir.join("b.csv")).expect("b.csv");
    let mut lines: Vec<String> = good.lines().map(str::to_owned).collect();
    lines[40] = lines[40].replacen(',', ",x", 1);
    std::fs::write(dir.join("bad.csv"), lines.join("\n")).expect("bad.csv");
    refused(
        &ubk(&args("a.csv", "bad.csv"), &dir),
        &dir,
        &["bad.csv, line 41"],
    );

    write_log(
        &dir.join("late.csv"),
        &|t| hinge.world_from_b(t),
        100.0,
        0.01,
        1200,
        3,
    );
    refused(
        &ubk(&args("a.csv", "late.csv"), &dir),
        &dir,
        &["do not overlap", "late.csv"],
    );

    refused(
        &ubk(
            &[
                "hinge",
                "a.csv",
                "b.csv",
                "--out",
                "angle.csv",
                "--causal",
                "--no-mag",
            ],
            &dir,
        ),
        &dir,
        &["--causal needs the magnetometers", "drop --no-mag"],
    );

    // A log without magnetometer columns needs --no-mag for 9D to be refused plainly.
    let six: String = good
        .lines()
        .map(|l| l.splitn(8, ',').take(7).collect::<Vec<_>>().join(","))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(dir.join("six.csv"), six).expect("six.csv");
    refused(
        &ubk(&args("a.csv", "six.csv"), &dir),
        &dir,
        &["six.csv: no magnetometer columns", "pass --no-mag"],
    );

    let still = Hinge {
        moves: false,
        ..Hinge::random(8)
    };
    write_log(
        &dir.join("sa.csv"),
        &|t| still.world_from_a(t),
        0.0,
        0.01,
        1200,
        1,
    );
    write_log(
        &dir.join("sb.csv"),
        &|t| still.world_from_b(t),
        0.0,
        0.01,
        1200,
        2,
    );
    refused(
        &ubk(&args("sa.csv", "sb.csv"), &dir),
        &dir,
        &[
            "sa.csv",
            "sb.csv",
            " usable sample pairs of",
            "bend and straighten",
        ],
    );
}

#[test]
fn fuse_writes_gravity_aligned_orientations_row_for_row() {
    let dir = workdir("fuse");
    let world_from_sensor = so3::exp_quat(&Vec3::new(0.4, -0.7, 2.0));
    write_log(
        &dir.join("still.csv"),
        &|_| world_from_sensor,
        5.0,
        0.005,
        1000,
        9,
    );
    for extra in [&[][..], &["--no-mag"][..]] {
        let mut args = vec!["fuse", "still.csv", "--out", "q.csv"];
        args.extend_from_slice(extra);
        ok(&ubk(&args, &dir));
        let rows = read_rows(&dir.join("q.csv"), "t_s,w,x,y,z");
        // The rows before the filter's first accelerometer window (0.025 s) are left out.
        let skipped = 1000 - rows.len();
        assert!((1..=5).contains(&skipped), "{skipped} rows left out");
        for (k, (t, c)) in rows.iter().enumerate() {
            let t_in = 5.0 + (k + skipped) as f64 * 0.005;
            assert!((t - t_in).abs() < 1e-9, "row {k}: t {t}, input {t_in}");
            let v: Vec<f64> = c.iter().map(|s| s.parse().expect("number")).collect();
            let norm = v.iter().map(|c| c * c).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-5, "row {k}: |q| = {norm}");
            let q = Quat::from(FusionQuat {
                w: v[0] as f32,
                x: v[1] as f32,
                y: v[2] as f32,
                z: v[3] as f32,
            });
            // Inclination: the sensor's measured up turned into the world is world up.
            let up_in_sensor = world_from_sensor.inverse() * Vec3::z();
            let tilt = axis_error_deg(&(q * up_in_sensor), &Vec3::z());
            assert!(tilt < 1.0, "row {k} {extra:?}: tilt {tilt}°");
            if extra.is_empty() && k > 100 {
                // 9D: the heading too (the field is exact up to noise).
                let err = (q.inverse() * world_from_sensor).angle().to_degrees();
                assert!(err < 2.0, "row {k}: orientation error {err}°");
            }
        }
    }
    let out = ubk(&["fuse", "none.csv", "--out", "q2.csv"], &dir);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("none.csv"));
    assert!(!dir.join("q2.csv").exists());
}
