//! `ubk bench ik`: the paper's IK (ubk-core) over a smooth synthetic 100 Hz trajectory.
//!
//! The trajectory moves all eleven joint variables with incommensurate sinusoids inside
//! anatomical ranges (waist ≤ 23°, shoulders up to ~110°, elbows 15°–140°) while the pelvis
//! turns slowly; forward kinematics gives the six noise-free `world_from_sensor`
//! orientations (through non-trivial mounts). Each frame is then solved warm-started from the
//! previous one, as the host pipeline does, and timed on its own. The cold figure solves the
//! right arm of every frame from the neutral pose. Errors are against the trajectory's truth.
//!
//! Prints a table, then one JSON object as the last line.

use std::hint::black_box;
use std::time::Instant;

use anyhow::{Context, bail};
use ubk_core::ik::{IkConfig, IkSolver, solve_arm};
use ubk_core::kinematics::{JointVariables, forward};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use ubk_core::so3;
use ubk_core::types::{Quat, Vec3};

/// Arguments of `ubk bench ik`.
#[derive(clap::Args)]
pub struct Args {
    /// Frames of the 100 Hz trajectory.
    #[arg(long, default_value_t = 6000)]
    pub frames: usize,
    /// Timed passes over the trajectory (the first one also warms the caches up).
    #[arg(long, default_value_t = 5)]
    pub passes: usize,
    /// Body height of the model, m.
    #[arg(long, default_value_t = 1.75)]
    pub height_m: f64,
}

const RATE_HZ: f64 = 100.0;

/// The true joint variables and pelvis orientation at time `t_secs`.
fn truth(t_secs: f64) -> (Quat, JointVariables) {
    let w = |f_hz: f64, phase: f64| (std::f64::consts::TAU * f_hz * t_secs + phase).sin();
    let pelvis = so3::exp_quat(&Vec3::new(
        0.05 * w(0.11, 0.3),
        0.04 * w(0.07, 1.1),
        0.8 * w(0.03, 0.0),
    ));
    let shoulder = |s: f64| {
        Vec3::new(
            s * (0.6 * w(0.23, 0.2 * s) + 0.3),
            0.9 * w(0.17, 1.0 + s) - 0.4,
            0.7 * w(0.31, 2.0 - s),
        )
    };
    let q = JointVariables {
        waist: Vec3::new(0.2 * w(0.13, 0.5), 0.3 * w(0.19, 0.0), 0.25 * w(0.09, 2.0)),
        shoulder: Sides {
            right: shoulder(-1.0),
            left: shoulder(1.0),
        },
        elbow_rad: Sides {
            right: 1.35 + 1.1 * w(0.41, 0.0),
            left: 1.35 + 1.1 * w(0.37, 1.7),
        },
    };
    (pelvis, q)
}

/// Non-trivial sensor mounts, as a calibration would find them.
fn mounts() -> SegmentMap<Quat> {
    SegmentMap::from_fn(|s| {
        let i = s.index() as f64;
        so3::exp_quat(&Vec3::new(0.3 * i - 0.7, 0.5 - 0.2 * i, 0.9 * (i - 2.5)))
    })
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n == 0 {
        return f64::NAN;
    }
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// Largest difference between two sets of joint variables, rad.
fn max_error(a: &JointVariables, b: &JointVariables) -> f64 {
    a.to_array()
        .iter()
        .zip(b.to_array())
        .fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.frames < 2 || args.passes < 1 {
        bail!("need at least 2 frames and 1 pass");
    }
    let model = BodyModel::from_height(args.height_m)
        .context("body height")?
        .with_mounts(mounts());
    let frames: Vec<(SegmentMap<Quat>, JointVariables)> = (0..args.frames)
        .map(|k| {
            let (pelvis, q) = truth(k as f64 / RATE_HZ);
            (forward(&model, &pelvis, &q).world_from_sensor(&model), q)
        })
        .collect();
    let config = IkConfig::default();

    // Full-body frames, warm-started along the trajectory.
    let mut frame_ns = Vec::with_capacity(args.frames * args.passes);
    let mut iterations = 0u64;
    let mut arm_solves = 0u64;
    let mut max_err = 0.0f64;
    let mut max_residual_deg = 0.0f64;
    let mut not_converged = 0u64;
    for _ in 0..args.passes {
        let mut solver = IkSolver::new(config);
        // The first frame of a pass is cold: keep it out of the warm statistics.
        solver.solve(&model, &frames[0].0)?;
        for (sensors, q_true) in &frames[1..] {
            let t0 = Instant::now();
            let sol = solver.solve(&model, black_box(sensors));
            let dt = t0.elapsed();
            let sol = sol?;
            frame_ns.push(dt.as_nanos() as f64);
            iterations += u64::from(sol.iterations);
            arm_solves += 2;
            not_converged += u64::from(!sol.converged());
            max_err = max_err.max(max_error(&sol.joints, q_true));
            for (_, r) in sol.residual_rad.iter() {
                max_residual_deg = max_residual_deg.max(r.to_degrees());
            }
        }
    }

    // One arm, cold (from the neutral pose), every frame.
    let mut cold_ns = Vec::with_capacity(args.frames);
    let mut cold_iterations = 0u64;
    let mut cold_max_err = 0.0f64;
    let side = Side::Right;
    let arm = &model.arms[side];
    for (sensors, q_true) in &frames {
        let seg = |s: Segment| {
            model
                .world_from_segment(s, &sensors[s])
                .to_rotation_matrix()
        };
        let torso_from_world = seg(Segment::Torso).inverse();
        let a_u = torso_from_world * seg(side.upper_arm());
        let a_f = torso_from_world * seg(side.forearm());
        let t0 = Instant::now();
        let sol = solve_arm(
            arm,
            black_box(&a_u),
            black_box(&a_f),
            &Vec3::zeros(),
            0.0,
            &config,
        );
        let dt = t0.elapsed();
        cold_ns.push(dt.as_nanos() as f64);
        cold_iterations += u64::from(sol.status.iterations);
        cold_max_err = cold_max_err
            .max((sol.shoulder - q_true.shoulder[side]).amax())
            .max((sol.elbow_rad - q_true.elbow_rad[side]).abs());
    }

    let frame_median = median(&mut frame_ns);
    let frame_p99 = percentile(&frame_ns, 0.99);
    let cold_median = median(&mut cold_ns);
    let iterations_mean = iterations as f64 / arm_solves as f64;
    let cold_iterations_mean = cold_iterations as f64 / frames.len() as f64;

    println!(
        "ubk bench ik: {} frames at {RATE_HZ} Hz x {} passes, model height {} m",
        args.frames, args.passes, args.height_m
    );
    println!("{:<34} {:>14}", "figure", "value");
    println!(
        "{:<34} {:>14.0}",
        "frame_ns_median (warm, full body)", frame_median
    );
    println!("{:<34} {:>14.0}", "frame_ns_p99", frame_p99);
    println!(
        "{:<34} {:>14.2}",
        "iterations_mean (per arm, warm)", iterations_mean
    );
    println!("{:<34} {:>14.0}", "arm_cold_ns_median", cold_median);
    println!(
        "{:<34} {:>14.2}",
        "arm_cold_iterations_mean", cold_iterations_mean
    );
    println!("{:<34} {:>14.3e}", "max_joint_error_rad (warm)", max_err);
    println!("{:<34} {:>14.3e}", "arm_cold_max_error_rad", cold_max_err);
    println!("{:<34} {:>14.3e}", "max_residual_deg", max_residual_deg);
    println!("{:<34} {:>14}", "frames_not_converged", not_converged);
    let json = serde_json::json!({
        "bench": "ik",
        "frames": args.frames,
        "passes": args.passes,
        "frame_ns_median": frame_median,
        "frame_ns_p99": frame_p99,
        "iterations_mean": iterations_mean,
        "arm_cold_ns_median": cold_median,
        "arm_cold_iterations_mean": cold_iterations_mean,
        "max_joint_error_rad": max_err,
        "arm_cold_max_error_rad": cold_max_err,
        "max_residual_deg": max_residual_deg,
        "frames_not_converged": not_converged,
    });
    println!("{json}");
    Ok(())
}
