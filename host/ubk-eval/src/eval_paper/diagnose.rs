//! `ubk eval paper --diagnose`: where the joint-angle error of one experiment comes from.
//!
//! The chain sensor → fusion → calibration → IK is re-run at the boards' own sample instants
//! (no link, no clock mapping, no timeline) with parts replaced by the simulator's truth:
//!
//! - fused orientations with the calibration from them (the real chain, minus transport);
//! - true orientations with a calibration from them (the IK alone);
//! - true orientations with the calibration from the fused ones (the calibration alone);
//! - fused orientations with the true mounts (the fusion alone);
//! - 6D orientations (no magnetometer), each sensor's heading aligned once to the world in
//!   the static window, with the calibration from them (is the magnetometer heading the
//!   problem?).
//!
//! It prints, per case, the RMS per joint and per phase (still with the arms low, still with
//! an arm high, moving), the mean error vector of each shoulder (a constant offset points at
//! calibration or heading, a zero mean at dynamics), the per-sensor heading and inclination
//! errors of the fusion, and the calibrated mounts' errors. The truth is used only to
//! measure and to substitute, never to tune anything.

use super::{JOINT_NAMES, JointErrors};
use ubk_core::fusion::FusionConfig;
use ubk_core::kinematics::JointVariables;
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};
use ubk_host::calibration::CalibrationCollector;
use ubk_host::pipeline::{FrameSolver, SensorStates};
use ubk_sim::motion::{MotionScript, STATIC_SECS, T_POSE_PREFIX_SECS, T_POSE_WINDOW_SECS};
use ubk_sim::rig::{Rig, RigConfig};
use ubk_sim::sensors::ErrorLevel;
use ubk_sim::subject::{SubjectTruth, nominal_placements};

/// One tick of a recorded run: the truth and every board's streamed estimates.
struct Tick {
    truth: SubjectTruth,
    fused: SegmentMap<Quat>,
    fused_6d: SegmentMap<Quat>,
}

/// A run recorded at the boards (every board streams every tick).
struct Recorded {
    ticks: Vec<Tick>,
    /// Per board: accelerometer, gyroscope and magnetometer constant errors.
    errors: Vec<[ubk_sim::sensors::TriaxialErrors; 3]>,
    true_model: BodyModel,
}

fn record(config: &RigConfig) -> anyhow::Result<Recorded> {
    let mut config = config.clone();
    config.autostart = true;
    let mut rig = Rig::new(&config).ok_or_else(|| anyhow::anyhow!("could not build the rig"))?;
    let duration = rig.subject.motion().duration_secs();
    let mut ticks = Vec::new();
    while rig.now_secs() < duration {
        let (truth, samples) = rig.tick();
        let mut fused = SegmentMap::splat(Quat::identity());
        let mut fused_6d = SegmentMap::splat(Quat::identity());
        let mut complete = true;
        for (s, sample) in Segment::ALL.into_iter().zip(samples) {
            match sample {
                Some(x) => {
                    fused[s] = x.estimate;
                    fused_6d[s] = x.estimate_6d;
                }
                None => complete = false,
            }
        }
        if complete {
            ticks.push(Tick {
                truth,
                fused,
                fused_6d,
            });
        }
    }
    Ok(Recorded {
        errors: rig.boards.iter().map(|b| b.sensor_errors()).collect(),
        ticks,
        true_model: rig.subject.model,
    })
}

/// The calibration window, as `ubk eval paper` uses it.
const WINDOW: (f64, f64) = (0.5, STATIC_SECS - 0.5);

fn in_window(t: f64) -> bool {
    t >= WINDOW.0 && t <= WINDOW.1
}

/// The host's model before calibration: true geometry, nominal strap orientations.
fn host_model(height_m: f64) -> anyhow::Result<BodyModel> {
    let m = BodyModel::from_height(height_m).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(m.with_mounts(nominal_placements(&m).map(|_, p| p.segment_from_sensor)))
}

fn calibrate(
    ticks: &[Tick],
    model: &BodyModel,
    orientations: impl Fn(&Tick) -> SegmentMap<Quat>,
) -> anyhow::Result<BodyModel> {
    let mut c = CalibrationCollector::new(WINDOW.1 - WINDOW.0, ubk_core::calib::StaticPose::NPose);
    for t in ticks.iter().filter(|t| in_window(t.truth.t_secs)) {
        c.push(t.truth.t_secs, &orientations(t));
    }
    c.finish(model)
        .model
        .ok_or_else(|| anyhow::anyhow!("calibration rejected"))
}

/// What a subject is doing at an instant, for the per-phase breakdown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Phase {
    StillLow,
    StillHigh,
    Moving,
}

const PHASES: [Phase; 3] = [Phase::StillLow, Phase::StillHigh, Phase::Moving];

fn phase(ticks: &[Tick], i: usize) -> Phase {
    // Joint speed from the truth over ±10 ms; sway alone stays under ~6°/s.
    let (a, b) = (i.saturating_sub(2), (i + 2).min(ticks.len() - 1));
    let dt = ticks[b].truth.t_secs - ticks[a].truth.t_secs;
    let qa = ticks[a].truth.pose.joints.to_array();
    let qb = ticks[b].truth.pose.joints.to_array();
    let speed = qa
        .iter()
        .zip(qb)
        .map(|(a, b)| (b - a).abs() / dt.max(1e-9))
        .fold(0.0, f64::max);
    if speed > 15f64.to_radians() {
        return Phase::Moving;
    }
    let high = Side::ALL.into_iter().any(|side| {
        let down = ticks[i].truth.body.world_from_segment[side.upper_arm()] * -Vec3::z();
        // Elevation of the upper arm from hanging: > 120° is "high".
        down.z > (120f64.to_radians()).cos().abs()
    });
    if high {
        Phase::StillHigh
    } else {
        Phase::StillLow
    }
}

/// The joint errors of one case, overall, per phase and as mean shoulder error vectors.
struct CaseResult {
    all: JointErrors,
    by_phase: [JointErrors; 3],
    /// Mean of `log(exp(q_true)⁻¹ · exp(q_solved))` per shoulder (upper-arm frame), rad.
    shoulder_mean: [Vec3; 2],
    /// Mean of the signed elbow error per side, rad.
    elbow_mean: [f64; 2],
    /// RMS error per joint per second of the motion, degrees.
    per_second: Vec<[f64; 5]>,
}

fn solve_case(
    ticks: &[Tick],
    from_secs: f64,
    model: &BodyModel,
    orientations: impl Fn(&Tick) -> SegmentMap<Quat>,
) -> CaseResult {
    let mut solver = FrameSolver::new(*model);
    let mut all = JointErrors::default();
    let mut by_phase = [JointErrors::default(); 3];
    let mut shoulder_sum = [Vec3::zeros(); 2];
    let mut elbow_sum = [0.0; 2];
    let mut seconds: Vec<JointErrors> = Vec::new();
    for (i, t) in ticks.iter().enumerate() {
        let frame = solver.solve(t.truth.t_secs, &orientations(t), SensorStates::default());
        if t.truth.t_secs < from_secs {
            continue;
        }
        let truth = &t.truth.pose.joints;
        all.push(&frame.joints, truth);
        let p = PHASES
            .iter()
            .position(|p| *p == phase(ticks, i))
            .unwrap_or(0);
        by_phase[p].push(&frame.joints, truth);
        let sec = t.truth.t_secs as usize;
        if seconds.len() <= sec {
            seconds.resize(sec + 1, JointErrors::default());
        }
        seconds[sec].push(&frame.joints, truth);
        for (k, side) in Side::ALL.into_iter().enumerate() {
            shoulder_sum[k] += signed_shoulder_error(&frame.joints, truth, side);
            elbow_sum[k] += frame.joints.elbow_rad[side] - truth.elbow_rad[side];
        }
    }
    let n = all.frames().max(1) as f64;
    CaseResult {
        all,
        by_phase,
        shoulder_mean: shoulder_sum.map(|s| s / n),
        elbow_mean: elbow_sum.map(|s| s / n),
        per_second: seconds
            .iter()
            .skip(from_secs as usize)
            .map(JointErrors::per_joint_rms_deg)
            .collect(),
    }
}

fn signed_shoulder_error(solved: &JointVariables, truth: &JointVariables, side: Side) -> Vec3 {
    let t = so3::exp_quat(&truth.shoulder[side]);
    let s = so3::exp_quat(&solved.shoulder[side]);
    so3::log_quat(&(t.inverse() * s))
}

fn print_case(name: &str, r: &CaseResult) {
    let j = r.all.per_joint_rms_deg();
    println!(
        "  {name:<44} total {:>5.2}°  waist {:>5.2} sh_r {:>5.2} el_r {:>5.2} sh_l {:>5.2} el_l {:>5.2}",
        r.all.rms_deg(),
        j[0],
        j[1],
        j[2],
        j[3],
        j[4]
    );
    let phases: Vec<String> = PHASES
        .iter()
        .zip(&r.by_phase)
        .map(|(p, e)| format!("{p:?} {:.2}° ({} fr)", e.rms_deg(), e.frames()))
        .collect();
    println!("  {:<44} {}", "", phases.join(", "));
    let d = |v: &Vec3| v.map(f64::to_degrees);
    println!(
        "  {:<44} mean shoulder err r [{:+.2} {:+.2} {:+.2}]° l [{:+.2} {:+.2} {:+.2}]°, elbow r {:+.2}° l {:+.2}°",
        "",
        d(&r.shoulder_mean[0]).x,
        d(&r.shoulder_mean[0]).y,
        d(&r.shoulder_mean[0]).z,
        d(&r.shoulder_mean[1]).x,
        d(&r.shoulder_mean[1]).y,
        d(&r.shoulder_mean[1]).z,
        r.elbow_mean[0].to_degrees(),
        r.elbow_mean[1].to_degrees(),
    );
}

/// Heading (about world z) and inclination parts of the error `estimate · truth⁻¹`, rad.
fn heading_and_tilt(estimate: &Quat, truth: &Quat) -> (f64, f64) {
    let e = estimate * truth.inverse();
    let q = e.quaternion();
    let mut heading = 2.0 * q.k.atan2(q.w);
    if heading > core::f64::consts::PI {
        heading -= core::f64::consts::TAU;
    } else if heading < -core::f64::consts::PI {
        heading += core::f64::consts::TAU;
    }
    // Inclination: the angle between where each thinks "up" is, in the sensor frame.
    let up_est = estimate.inverse() * Vec3::z();
    let up_true = truth.inverse() * Vec3::z();
    let tilt = up_est.dot(&up_true).clamp(-1.0, 1.0).acos();
    (heading, tilt)
}

fn print_sensor_errors(ticks: &[Tick], label: &str, estimate: impl Fn(&Tick) -> SegmentMap<Quat>) {
    println!(
        "  per-sensor fusion error ({label}), t ≥ {STATIC_SECS} s: heading mean / rms / max, tilt rms / max (deg); window heading mean"
    );
    for s in Segment::ALL {
        let (mut hs, mut hsq, mut hmax, mut tsq, mut tmax, mut n) =
            (0.0, 0.0, 0.0_f64, 0.0, 0.0_f64, 0.0);
        let (mut wh, mut wn) = (0.0, 0.0_f64);
        let mut ph = [(0.0, 0.0_f64); 3];
        for (i, t) in ticks.iter().enumerate() {
            let (h, tilt) = heading_and_tilt(&estimate(t)[s], &t.truth.imu[s].world_from_sensor);
            if in_window(t.truth.t_secs) {
                wh += h;
                wn += 1.0;
            }
            if t.truth.t_secs < STATIC_SECS {
                continue;
            }
            let p = PHASES
                .iter()
                .position(|p| *p == phase(ticks, i))
                .unwrap_or(0);
            ph[p].0 += h;
            ph[p].1 += 1.0;
            hs += h;
            hsq += h * h;
            hmax = hmax.max(h.abs());
            tsq += tilt * tilt;
            tmax = tmax.max(tilt);
            n += 1.0;
        }
        let n = f64::max(n, 1.0);
        println!(
            "    {:<12} heading {:+6.2} / {:5.2} / {:5.2}   tilt {:5.2} / {:5.2}   window {:+6.2}  still-low {:+6.2} still-high {:+6.2} moving {:+6.2}",
            s.name(),
            (hs / n).to_degrees(),
            (hsq / n).sqrt().to_degrees(),
            hmax.to_degrees(),
            (tsq / n).sqrt().to_degrees(),
            tmax.to_degrees(),
            (wh / wn.max(1.0)).to_degrees(),
            (ph[0].0 / ph[0].1.max(1.0)).to_degrees(),
            (ph[1].0 / ph[1].1.max(1.0)).to_degrees(),
            (ph[2].0 / ph[2].1.max(1.0)).to_degrees(),
        );
    }
}

/// The held "arms spread" posture of `script` (a T-pose, elbows 5°), if it has one: the
/// second pose of a two-pose calibration.
fn t_pose_window(script: MotionScript, t_pose_prefix: bool) -> Option<(f64, f64)> {
    if t_pose_prefix {
        Some(T_POSE_WINDOW_SECS)
    } else {
        (script == MotionScript::ArmsOverHead).then_some((STATIC_SECS + 2.2, STATIC_SECS + 2.9))
    }
}

fn mean_orientation(
    ticks: &[Tick],
    (from, to): (f64, f64),
    orientations: &impl Fn(&Tick) -> SegmentMap<Quat>,
) -> SegmentMap<Quat> {
    // Mean on the manifold about the first sample (the spread within a hold is small).
    let mut sums = SegmentMap::splat(Vec3::zeros());
    let mut first: Option<SegmentMap<Quat>> = None;
    let mut n = 0.0;
    for t in ticks
        .iter()
        .filter(|t| t.truth.t_secs >= from && t.truth.t_secs <= to)
    {
        let q = orientations(t);
        let r = *first.get_or_insert(q);
        for s in Segment::ALL {
            sums[s] += so3::log_quat(&(r[s].inverse() * q[s]));
        }
        n += 1.0;
    }
    let r = first.unwrap_or(SegmentMap::splat(Quat::identity()));
    SegmentMap::from_fn(|s| r[s] * so3::exp_quat(&(sums[s] / f64::max(n, 1.0))))
}

fn two_pose(
    ticks: &[Tick],
    model: &BodyModel,
    second: (f64, f64),
    orientations: impl Fn(&Tick) -> SegmentMap<Quat>,
) -> anyhow::Result<ubk_core::calib::Calibration> {
    let n = mean_orientation(ticks, WINDOW, &orientations);
    let t = mean_orientation(ticks, second, &orientations);
    let psi = ubk_host::calibration::subject_heading(model, &n);
    ubk_core::calib::calibrate_two_poses(
        model,
        &n,
        &t,
        ubk_core::calib::Heading::Known {
            subject_heading_rad: psi,
        },
    )
    .map_err(|e| anyhow::anyhow!("{e}"))
}

/// 6D estimates with each sensor's heading turned once onto the world's, from the mean
/// heading error over the calibration window (diagnostic only: it uses the truth).
fn aligned(ticks: &[Tick], estimate: impl Fn(&Tick) -> SegmentMap<Quat>) -> SegmentMap<Quat> {
    SegmentMap::from_fn(|s| {
        let (mut sum, mut n) = (0.0, 0.0);
        for t in ticks.iter().filter(|t| in_window(t.truth.t_secs)) {
            sum += heading_and_tilt(&estimate(t)[s], &t.truth.imu[s].world_from_sensor).0;
            n += 1.0;
        }
        so3::exp_quat(&Vec3::new(0.0, 0.0, -sum / f64::max(n, 1.0)))
    })
}

/// When the experiment proper starts, seconds: after the static window, and after the
/// T-pose when the subject holds one.
fn experiment_start_secs(t_pose_prefix: bool) -> f64 {
    if t_pose_prefix {
        STATIC_SECS + T_POSE_PREFIX_SECS
    } else {
        STATIC_SECS
    }
}

/// Runs the decomposition of `script` with `seed` for each fusion configuration.
pub fn run(
    script: MotionScript,
    seed: u64,
    configs: &[(&str, FusionConfig)],
    per_sensor_errors: Option<[ErrorLevel; 3]>,
    t_pose_prefix: bool,
    t_pose_imprecision_deg: f64,
) -> anyhow::Result<()> {
    for (label, fusion) in configs {
        let mut config = RigConfig::realistic(script, seed);
        config.fusion = *fusion;
        config.per_sensor_errors = per_sensor_errors;
        config.t_pose_prefix = t_pose_prefix;
        config.t_pose_imprecision_deg = t_pose_imprecision_deg;
        let rec = record(&config)?;
        let nominal = host_model(config.height_m)?;
        println!(
            "{} seed {seed}, fusion {label} (accel lag {} ms, mag lag {} ms), sensor errors {:?}, {} ticks at the boards",
            script.name(),
            1e3 * fusion.accel_lag_secs,
            1e3 * fusion.mag_lag_secs,
            per_sensor_errors.unwrap_or([config.errors; 3]),
            rec.ticks.len()
        );
        diagnose_run(&rec, &nominal, script, t_pose_prefix)?;
    }
    Ok(())
}

/// The decomposition of one recorded run, printed: the cases, the calibrated mounts, the
/// second calibration window, the static tilt, the sensors' errors, the heading over time
/// and case A's and D's error per second.
fn diagnose_run(
    rec: &Recorded,
    nominal: &BodyModel,
    script: MotionScript,
    t_pose_prefix: bool,
) -> anyhow::Result<()> {
    let ticks = &rec.ticks;
    let from = experiment_start_secs(t_pose_prefix);
    let fused = |t: &Tick| t.fused;
    let truth = |t: &Tick| t.truth.imu.map(|_, i| i.world_from_sensor);
    let align = aligned(ticks, |t| t.fused_6d);
    let align_9d = aligned(ticks, fused);
    let nine = move |t: &Tick| SegmentMap::from_fn(|s| align_9d[s] * t.fused[s]);
    let calib_9d_aligned = calibrate(ticks, nominal, nine)?;
    let six = move |t: &Tick| SegmentMap::from_fn(|s| align[s] * t.fused_6d[s]);
    let calib_fused = calibrate(ticks, nominal, fused)?;
    let calib_truth = calibrate(ticks, nominal, truth)?;
    let calib_6d = calibrate(ticks, nominal, six)?;
    let cases = [
        (
            "A fused 9D + calibration(fused)",
            solve_case(ticks, from, &calib_fused, fused),
        ),
        (
            "B0 truth + true mounts        [IK alone]",
            solve_case(ticks, from, &rec.true_model, truth),
        ),
        (
            "B truth + calibration(truth)  [IK + ψ]",
            solve_case(ticks, from, &calib_truth, truth),
        ),
        (
            "C truth + calibration(fused)  [calib]",
            solve_case(ticks, from, &calib_fused, truth),
        ),
        (
            "D fused 9D + true mounts      [fusion]",
            solve_case(ticks, from, &rec.true_model, fused),
        ),
        (
            "E 6D aligned + calibration(6D)",
            solve_case(ticks, from, &calib_6d, six),
        ),
        (
            "F 6D aligned + true mounts",
            solve_case(ticks, from, &rec.true_model, six),
        ),
        (
            "G 9D aligned + calibration(9D aligned)",
            solve_case(ticks, from, &calib_9d_aligned, nine),
        ),
    ];
    for (name, r) in &cases {
        print_case(name, r);
    }
    print_mount_errors(&rec.true_model, &calib_fused, &calib_truth, nominal);
    if let Some(second) = t_pose_window(script, t_pose_prefix) {
        print_second_window(ticks, nominal, from, second)?;
    }
    print_static_tilt(rec);
    print_sensor_errors(ticks, "9D", fused);
    print_sensor_errors(ticks, "6D aligned", six);
    print_heading_series(ticks);
    print_per_second(&cases[0].1, &cases[4].1);
    Ok(())
}

/// Prints each calibrated mount's angle to the true mount, from the fused and from the true
/// orientations, and the nominal mount's.
fn print_mount_errors(
    true_model: &BodyModel,
    calib_fused: &BodyModel,
    calib_truth: &BodyModel,
    nominal: &BodyModel,
) {
    println!("  mount error after calibration (deg): fused / truth orientations");
    for s in Segment::ALL {
        let t = true_model.segment_from_sensor[s];
        println!(
            "    {:<12} {:5.2} / {:5.2}   (nominal {:5.2})",
            s.name(),
            calib_fused.segment_from_sensor[s].angle_to(&t).to_degrees(),
            calib_truth.segment_from_sensor[s].angle_to(&t).to_degrees(),
            nominal.segment_from_sensor[s].angle_to(&t).to_degrees(),
        );
    }
}

/// The largest sample-to-sample rotation rate of any fused orientation over `ticks`, rad/s.
fn largest_fused_rate(ticks: &[&Tick]) -> f64 {
    ticks
        .iter()
        .zip(ticks.iter().skip(1))
        .flat_map(|(a, b)| {
            let dt = b.truth.t_secs - a.truth.t_secs;
            Segment::ALL.map(|s| a.fused[s].angle_to(&b.fused[s]) / dt)
        })
        .fold(0.0, f64::max)
}

/// Prints the second (T-pose) calibration window's rates and the case solved with a
/// two-pose calibration from it, with the heading offsets it measured.
fn print_second_window(
    ticks: &[Tick],
    nominal: &BodyModel,
    from: f64,
    second: (f64, f64),
) -> anyhow::Result<()> {
    let in_second: Vec<&Tick> = ticks
        .iter()
        .filter(|t| t.truth.t_secs >= second.0 && t.truth.t_secs <= second.1)
        .collect();
    let true_rate = in_second
        .iter()
        .flat_map(|t| t.truth.imu.0.map(|i| i.omega_in_sensor_rad_s.norm()))
        .fold(0.0, f64::max);
    let fused_rate = largest_fused_rate(&in_second);
    println!(
        "  second window {second:?}: largest true rate {:.1}°/s, fused sample-to-sample {:.1}°/s",
        true_rate.to_degrees(),
        fused_rate.to_degrees()
    );
    let fused = |t: &Tick| t.fused;
    let calibration = two_pose(ticks, nominal, second, fused)?;
    let model = nominal.with_mounts(calibration.segment_from_sensor);
    let r = solve_case(ticks, from, &model, |t| calibration.align(&t.fused));
    print_case("T 9D + two-pose calibration (N, T)", &r);
    let h = calibration.heading_offset_rad();
    println!(
        "  {:<44} measured heading offsets (deg): {}",
        "",
        Segment::ALL
            .map(|s| format!("{} {:+.2}", s.name(), h[s].to_degrees()))
            .join(", ")
    );
    Ok(())
}

/// The tilt, rad, that an accelerometer with `errors` reads into a specific force `f` at
/// rest: the angle between `f` and what it measures.
fn implied_tilt_rad(f: &Vec3, errors: &ubk_sim::sensors::TriaxialErrors) -> f64 {
    let measured = f.component_mul(&(Vec3::repeat(1.0) + errors.scale_error)) + errors.bias;
    f.angle(&measured)
}

/// Prints, at t = 1.5 s (still), the tilt each board's accelerometer errors imply, the fused
/// tilt error and the gyro bias.
fn print_static_tilt(rec: &Recorded) {
    let Some(t) = rec.ticks.iter().find(|t| t.truth.t_secs >= 1.5) else {
        return;
    };
    println!(
        "  static tilt the accelerometer errors imply at t = 1.5 s, and the fused tilt error (deg); gyro bias (°/s)"
    );
    for (k, s) in Segment::ALL.into_iter().enumerate() {
        let [acc, gyro, _] = rec.errors[k];
        let f = t.truth.imu[s].specific_force_in_sensor_m_s2;
        let implied = implied_tilt_rad(&f, &acc).to_degrees();
        let fused_tilt = heading_and_tilt(&t.fused[s], &t.truth.imu[s].world_from_sensor)
            .1
            .to_degrees();
        let g = gyro.bias.map(f64::to_degrees);
        println!(
            "    {:<12} implied {implied:4.2}  fused {fused_tilt:4.2}   gyro bias [{:+.2} {:+.2} {:+.2}]",
            s.name(),
            g.x,
            g.y,
            g.z
        );
    }
}

/// Prints the 9D heading error of every sensor and the upper arms' tilt error every half
/// second (every 100th tick).
fn print_heading_series(ticks: &[Tick]) {
    println!(
        "  9D heading error per half second (deg), sensors in segment order; tilt of upper arms"
    );
    for t in ticks.iter().step_by(100).take(ticks.len() / 100) {
        let h = Segment::ALL.map(|s| {
            heading_and_tilt(&t.fused[s], &t.truth.imu[s].world_from_sensor)
                .0
                .to_degrees()
        });
        let tilt = |s| {
            heading_and_tilt(&t.fused[s], &t.truth.imu[s].world_from_sensor)
                .1
                .to_degrees()
        };
        println!(
            "    {:5.1}  {:+5.2} {:+5.2} {:+5.2} {:+5.2} {:+5.2} {:+5.2}   tilt ua_r {:4.2} ua_l {:4.2}",
            t.truth.t_secs,
            h[0],
            h[1],
            h[2],
            h[3],
            h[4],
            h[5],
            tilt(Segment::UpperArmR),
            tilt(Segment::UpperArmL)
        );
    }
}

/// Prints case A's joint errors per second of the motion beside case D's.
fn print_per_second(a: &CaseResult, d: &CaseResult) {
    println!("  case A per second: t  {}", JOINT_NAMES.join(" "));
    for (k, (row, d)) in a.per_second.iter().zip(&d.per_second).enumerate() {
        println!(
            "    {:>3}  {:5.2} {:5.2} {:5.2} {:5.2} {:5.2}   | D {:5.2} {:5.2} {:5.2} {:5.2} {:5.2}",
            k + STATIC_SECS as usize,
            row[0],
            row[1],
            row[2],
            row[3],
            row[4],
            d[0],
            d[1],
            d[2],
            d[3],
            d[4]
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_experiment_starts_after_the_t_pose_when_there_is_one() {
        assert_eq!(experiment_start_secs(false), STATIC_SECS);
        assert_eq!(
            experiment_start_secs(true),
            STATIC_SECS + T_POSE_PREFIX_SECS
        );
    }

    #[test]
    fn an_accelerometer_bias_across_gravity_implies_its_tilt() {
        let g = Vec3::new(0.0, 0.0, 9.81);
        let mut errors = ubk_sim::sensors::TriaxialErrors::none();
        assert!(implied_tilt_rad(&g, &errors) < 1e-12);
        // A scale error along gravity does not tilt it.
        errors.scale_error = Vec3::new(0.0, 0.0, 0.02);
        assert!(implied_tilt_rad(&g, &errors) < 1e-12);
        // A bias of g·tan 1° across it tilts it by 1°.
        errors.bias = Vec3::new(9.81 * 1.02 * 1f64.to_radians().tan(), 0.0, 0.0);
        assert!((implied_tilt_rad(&g, &errors).to_degrees() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn true_orientations_and_mounts_give_the_true_joints() {
        let config = RigConfig::realistic(MotionScript::ArmsOverHead, 1);
        let rec = record(&config).unwrap();
        let truth = |t: &Tick| t.truth.imu.map(|_, i| i.world_from_sensor);
        let r = solve_case(&rec.ticks, STATIC_SECS, &rec.true_model, truth);
        assert!(r.all.frames() > 3000);
        assert!(r.all.rms_deg() < 0.01, "{}°", r.all.rms_deg());
    }

    #[test]
    fn heading_and_tilt_split_a_yaw_from_a_tilt() {
        let truth = so3::exp_quat(&Vec3::new(0.3, -0.2, 1.0));
        let yawed = so3::exp_quat(&Vec3::new(0.0, 0.0, 0.05)) * truth;
        let (h, t) = heading_and_tilt(&yawed, &truth);
        assert!((h - 0.05).abs() < 1e-12 && t < 1e-9, "{h} {t}");
        let tilted = so3::exp_quat(&Vec3::new(0.04, 0.0, 0.0)) * truth;
        let (h, t) = heading_and_tilt(&tilted, &truth);
        assert!(h.abs() < 1e-9 && (t - 0.04).abs() < 1e-9, "{h} {t}");
    }
}
