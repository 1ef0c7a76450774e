//! `ubk eval paper`: the paper's five experiments on the simulator, against ground truth.

use indicatif::ProgressBar;
use ubk_core::model::{BodyModel, Segment, Side};
use ubk_core::so3;
use ubk_host::capture::Capture;
use ubk_host::offline::solve_capture;
use ubk_sim::motion::{MotionScript, STATIC_SECS};
use ubk_sim::rig::{OfflineRun, RigConfig};
use ubk_sim::subject::nominal_placements;

/// Arguments of `ubk eval paper`.
#[derive(clap::Args)]
pub struct Args {
    /// Seed of the sensor errors, clocks, link faults and mounting errors.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// The result of one experiment.
pub struct ExperimentResult {
    /// Script name.
    pub name: String,
    /// RMS wrist position error per axis, cm (both wrists).
    pub wrist_rms_cm: [f64; 3],
    /// RMS joint-angle error, degrees (five joints: spherical joints by their rotation
    /// angle, elbows by their angle).
    pub joint_rms_deg: f64,
    /// Frames compared.
    pub frames: usize,
}

/// Runs one experiment: simulate with realistic errors, calibrate from the static neutral
/// window, solve, compare.
pub fn run_experiment(script: MotionScript, seed: u64) -> anyhow::Result<ExperimentResult> {
    let config = RigConfig::realistic(script, seed);
    let run = OfflineRun::generate(&config, None)
        .ok_or_else(|| anyhow::anyhow!("could not build the simulated rig"))?;
    let capture = Capture::from_simulation(&run);
    // The host knows the geometry and the nominal strap orientations (as a model file
    // would give them), not the mounting errors: calibration finds those.
    let mut host_model =
        BodyModel::from_height(config.height_m).map_err(|e| anyhow::anyhow!("{e}"))?;
    host_model =
        host_model.with_mounts(nominal_placements(&host_model).map(|_, p| p.segment_from_sensor));
    let (frames, calib) = solve_capture(
        &capture,
        &host_model,
        Some((0.5, STATIC_SECS - 0.5)),
        &mut |_| {},
    );
    if !calib.as_ref().is_some_and(|c| c.still) {
        anyhow::bail!("{}: calibration rejected", script.name());
    }
    // The mapped host time runs the link's minimum delay behind the truth.
    let lag_secs = config.link.delay_mean_secs;
    let dt = ubk_sim::board::SENSOR_PERIOD_SECS;
    let mut wrist_sq = [0.0; 3];
    let mut joint_sq = 0.0;
    let (mut n_wrist, mut n_joint) = (0usize, 0usize);
    let mut compared = 0;
    for f in &frames {
        let t_true = f.t_secs - lag_secs;
        if t_true < STATIC_SECS || f.any_gap() {
            continue;
        }
        // The truth is sampled at the sensor rate; the solve ticks fall between samples, so
        // interpolate linearly (exact to the motion's curvature over 5 ms) rather than take
        // the nearest sample, which is up to half a period off.
        let pos = t_true / dt;
        let idx = pos.floor() as usize;
        let (Some(t0), Some(t1)) = (run.truth.get(idx), run.truth.get(idx + 1)) else {
            continue;
        };
        let u = pos - idx as f64;
        let lerp_joints = {
            let (a, b) = (t0.pose.joints.to_array(), t1.pose.joints.to_array());
            let mut m = a;
            // A rotation vector flipping sign near π between samples: no interpolation.
            let flip = a.iter().zip(b).any(|(a, b)| (a - b).abs() > 0.5);
            for ((m, a), b) in m.iter_mut().zip(a).zip(b) {
                *m = if flip {
                    if u < 0.5 { a } else { b }
                } else {
                    a + u * (b - a)
                };
            }
            ubk_core::kinematics::JointVariables::from_array(&m)
        };
        compared += 1;
        for side in Side::ALL {
            let wrist_true =
                t0.body.wrist_in_world_m[side] * (1.0 - u) + t1.body.wrist_in_world_m[side] * u;
            let e = f.pose.wrist_in_world_m[side] - wrist_true;
            for k in 0..3 {
                wrist_sq[k] += e[k] * e[k];
            }
            n_wrist += 1;
        }
        let q = &f.joints;
        let tq = &lerp_joints;
        let angle = |a: &ubk_core::types::Vec3, b: &ubk_core::types::Vec3| {
            so3::exp_quat(a).angle_to(&so3::exp_quat(b))
        };
        let mut errs = vec![angle(&q.waist, &tq.waist)];
        for side in Side::ALL {
            errs.push(angle(&q.shoulder[side], &tq.shoulder[side]));
            errs.push((q.elbow_rad[side] - tq.elbow_rad[side]).abs());
        }
        for e in errs {
            joint_sq += e * e;
            n_joint += 1;
        }
    }
    let _ = Segment::ALL;
    if compared == 0 {
        anyhow::bail!("{}: no frame to compare", script.name());
    }
    Ok(ExperimentResult {
        name: script.name(),
        wrist_rms_cm: wrist_sq.map(|s| 100.0 * (s / n_wrist as f64).sqrt()),
        joint_rms_deg: (joint_sq / n_joint as f64).sqrt().to_degrees(),
        frames: compared,
    })
}

/// Runs the five experiments and prints the figures.
pub fn run(args: Args) -> anyhow::Result<()> {
    let bar = ProgressBar::new(MotionScript::PAPER.len() as u64);
    let mut results = Vec::new();
    for script in MotionScript::PAPER {
        results.push(run_experiment(script, args.seed)?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    println!("experiment                 frames   wrist RMS x / y / z (cm)   joint RMS (deg)");
    for r in &results {
        println!(
            "{:<26} {:>6}   {:>5.2} / {:>5.2} / {:>5.2}          {:>5.2}",
            r.name,
            r.frames,
            r.wrist_rms_cm[0],
            r.wrist_rms_cm[1],
            r.wrist_rms_cm[2],
            r.joint_rms_deg
        );
    }
    let max_wrist = results
        .iter()
        .flat_map(|r| r.wrist_rms_cm)
        .fold(0.0_f64, f64::max);
    let max_joint = results
        .iter()
        .map(|r| r.joint_rms_deg)
        .fold(0.0_f64, f64::max);
    let json = serde_json::json!({
        "experiments": results.iter().map(|r| serde_json::json!({
            "name": r.name,
            "wrist_rms_cm": r.wrist_rms_cm,
            "joint_rms_deg": r.joint_rms_deg,
        })).collect::<Vec<_>>(),
        "max_wrist_rms_cm": max_wrist,
        "max_joint_rms_deg": max_joint,
    });
    println!("{json}");
    Ok(())
}
