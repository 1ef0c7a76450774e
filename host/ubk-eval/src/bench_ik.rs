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

/// Refuses a run too short to time: a pass needs a cold first frame and at least one warm one.
fn check_args(args: &Args) -> anyhow::Result<()> {
    if args.frames < 2 || args.passes < 1 {
        bail!("need at least 2 frames and 1 pass");
    }
    Ok(())
}

/// The model (with [`mounts`]) and the trajectory's frames: the six sensors' noise-free
/// `world_from_sensor` orientations and the true joint variables.
type Trajectory = (BodyModel, Vec<(SegmentMap<Quat>, JointVariables)>);

/// Builds the inputs: the model of `height_m` and `frames` frames of [`truth`] at
/// [`RATE_HZ`] through forward kinematics.
fn trajectory(height_m: f64, frames: usize) -> anyhow::Result<Trajectory> {
    let model = BodyModel::from_height(height_m)
        .context("body height")?
        .with_mounts(mounts());
    let frames = (0..frames)
        .map(|k| {
            let (pelvis, q) = truth(k as f64 / RATE_HZ);
            (forward(&model, &pelvis, &q).world_from_sensor(&model), q)
        })
        .collect();
    Ok((model, frames))
}

/// What the warm full-body solves measured, over every pass.
#[derive(Debug, Default)]
struct Warm {
    /// Each warm frame's solve time, ns.
    frame_ns: Vec<f64>,
    /// Iterations summed over the arm solves.
    iterations: u64,
    /// Arm solves (two per frame).
    arm_solves: u64,
    /// Largest joint-variable error against the truth, rad.
    max_error_rad: f64,
    /// Largest sensor residual, degrees.
    max_residual_deg: f64,
    /// Frames whose solve did not converge.
    not_converged: u64,
}

/// Solves every frame after the first, warm-started along the trajectory as the host
/// pipeline does, `passes` times, each frame timed on its own.
fn measure_warm(
    model: &BodyModel,
    frames: &[(SegmentMap<Quat>, JointVariables)],
    passes: usize,
    config: IkConfig,
) -> anyhow::Result<Warm> {
    let mut warm = Warm {
        frame_ns: Vec::with_capacity(frames.len() * passes),
        ..Warm::default()
    };
    let Some(((first, _), rest)) = frames.split_first() else {
        return Ok(warm);
    };
    for _ in 0..passes {
        let mut solver = IkSolver::new(config);
        // The first frame of a pass is cold: keep it out of the warm statistics.
        solver.solve(model, first)?;
        for (sensors, q_true) in rest {
            let t0 = Instant::now();
            let sol = solver.solve(model, black_box(sensors));
            let dt = t0.elapsed();
            let sol = sol?;
            warm.frame_ns.push(dt.as_nanos() as f64);
            warm.iterations += u64::from(sol.iterations);
            warm.arm_solves += 2;
            warm.not_converged += u64::from(!sol.converged());
            warm.max_error_rad = warm.max_error_rad.max(max_error(&sol.joints, q_true));
            for (_, r) in sol.residual_rad.iter() {
                warm.max_residual_deg = warm.max_residual_deg.max(r.to_degrees());
            }
        }
    }
    Ok(warm)
}

/// What the cold one-arm solves measured.
#[derive(Debug, Default)]
struct Cold {
    /// Each solve's time, ns.
    arm_ns: Vec<f64>,
    /// Iterations summed over the solves.
    iterations: u64,
    /// Largest joint-variable error against the truth, rad.
    max_error_rad: f64,
}

/// Solves the right arm of every frame from the neutral pose, each solve timed on its own.
fn measure_cold(
    model: &BodyModel,
    frames: &[(SegmentMap<Quat>, JointVariables)],
    config: IkConfig,
) -> Cold {
    let mut cold = Cold {
        arm_ns: Vec::with_capacity(frames.len()),
        ..Cold::default()
    };
    let side = Side::Right;
    let arm = &model.arms[side];
    for (sensors, q_true) in frames {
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
        cold.arm_ns.push(dt.as_nanos() as f64);
        cold.iterations += u64::from(sol.status.iterations);
        cold.max_error_rad = cold
            .max_error_rad
            .max((sol.shoulder - q_true.shoulder[side]).amax())
            .max((sol.elbow_rad - q_true.elbow_rad[side]).abs());
    }
    cold
}

/// The figures the benchmark prints.
#[derive(Debug)]
struct Figures {
    frame_ns_median: f64,
    frame_ns_p99: f64,
    iterations_mean: f64,
    arm_cold_ns_median: f64,
    arm_cold_iterations_mean: f64,
    max_joint_error_rad: f64,
    arm_cold_max_error_rad: f64,
    max_residual_deg: f64,
    frames_not_converged: u64,
}

impl Figures {
    /// The figures from the two measurements (their timings sorted in place).
    fn new(mut warm: Warm, mut cold: Cold) -> Self {
        let frame_ns_median = median(&mut warm.frame_ns);
        let cold_solves = cold.arm_ns.len();
        Self {
            frame_ns_median,
            frame_ns_p99: percentile(&warm.frame_ns, 0.99),
            iterations_mean: warm.iterations as f64 / warm.arm_solves as f64,
            arm_cold_ns_median: median(&mut cold.arm_ns),
            arm_cold_iterations_mean: cold.iterations as f64 / cold_solves as f64,
            max_joint_error_rad: warm.max_error_rad,
            arm_cold_max_error_rad: cold.max_error_rad,
            max_residual_deg: warm.max_residual_deg,
            frames_not_converged: warm.not_converged,
        }
    }
}

/// Prints the table.
fn print_table(args: &Args, f: &Figures) {
    println!(
        "ubk bench ik: {} frames at {RATE_HZ} Hz x {} passes, model height {} m",
        args.frames, args.passes, args.height_m
    );
    println!("{:<34} {:>14}", "figure", "value");
    println!(
        "{:<34} {:>14.0}",
        "frame_ns_median (warm, full body)", f.frame_ns_median
    );
    println!("{:<34} {:>14.0}", "frame_ns_p99", f.frame_ns_p99);
    println!(
        "{:<34} {:>14.2}",
        "iterations_mean (per arm, warm)", f.iterations_mean
    );
    println!(
        "{:<34} {:>14.0}",
        "arm_cold_ns_median", f.arm_cold_ns_median
    );
    println!(
        "{:<34} {:>14.2}",
        "arm_cold_iterations_mean", f.arm_cold_iterations_mean
    );
    println!(
        "{:<34} {:>14.3e}",
        "max_joint_error_rad (warm)", f.max_joint_error_rad
    );
    println!(
        "{:<34} {:>14.3e}",
        "arm_cold_max_error_rad", f.arm_cold_max_error_rad
    );
    println!("{:<34} {:>14.3e}", "max_residual_deg", f.max_residual_deg);
    println!(
        "{:<34} {:>14}",
        "frames_not_converged", f.frames_not_converged
    );
}

/// The last line: one JSON object with the run's settings and every figure.
fn json(args: &Args, f: &Figures) -> serde_json::Value {
    serde_json::json!({
        "bench": "ik",
        "frames": args.frames,
        "passes": args.passes,
        "frame_ns_median": f.frame_ns_median,
        "frame_ns_p99": f.frame_ns_p99,
        "iterations_mean": f.iterations_mean,
        "arm_cold_ns_median": f.arm_cold_ns_median,
        "arm_cold_iterations_mean": f.arm_cold_iterations_mean,
        "max_joint_error_rad": f.max_joint_error_rad,
        "arm_cold_max_error_rad": f.arm_cold_max_error_rad,
        "max_residual_deg": f.max_residual_deg,
        "frames_not_converged": f.frames_not_converged,
    })
}

/// Runs the benchmark.
pub fn run(args: Args) -> anyhow::Result<()> {
    check_args(&args)?;
    let (model, frames) = trajectory(args.height_m, args.frames)?;
    let config = IkConfig::default();
    let warm = measure_warm(&model, &frames, args.passes, config)?;
    let cold = measure_cold(&model, &frames, config);
    let figures = Figures::new(warm, cold);
    print_table(&args, &figures);
    println!("{}", json(&args, &figures));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(frames: usize, passes: usize) -> Args {
        Args {
            frames,
            passes,
            height_m: 1.75,
        }
    }

    #[test]
    fn too_few_frames_or_no_pass_is_refused() {
        assert!(check_args(&args(1, 5)).is_err());
        assert!(check_args(&args(100, 0)).is_err());
        assert!(check_args(&args(2, 1)).is_ok());
    }

    #[test]
    fn median_and_percentile_of_known_values() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&mut []).is_nan());
        let sorted: Vec<f64> = (0..=100).map(f64::from).collect();
        assert_eq!(percentile(&sorted, 0.99), 99.0);
        assert_eq!(percentile(&sorted, 0.0), 0.0);
    }

    #[test]
    fn noise_free_frames_are_solved_to_the_truth_warm_and_cold() {
        let (model, frames) = trajectory(1.75, 20).unwrap();
        let config = IkConfig::default();
        let warm = measure_warm(&model, &frames, 2, config).unwrap();
        // Two passes over every frame but the first, two arms each.
        assert_eq!(warm.frame_ns.len(), 2 * 19);
        assert_eq!(warm.arm_solves, 2 * 2 * 19);
        assert_eq!(warm.not_converged, 0);
        assert!(warm.max_error_rad < 1e-6, "{}", warm.max_error_rad);
        let cold = measure_cold(&model, &frames, config);
        assert_eq!(cold.arm_ns.len(), 20);
        assert!(cold.max_error_rad < 1e-6, "{}", cold.max_error_rad);
        assert!(
            cold.iterations > 20,
            "a cold solve takes more than one iteration"
        );
    }

    #[test]
    fn figures_are_means_and_medians_of_the_measurements() {
        let warm = Warm {
            frame_ns: vec![300.0, 100.0, 200.0],
            iterations: 12,
            arm_solves: 6,
            max_error_rad: 1e-9,
            max_residual_deg: 2e-7,
            not_converged: 1,
        };
        let cold = Cold {
            arm_ns: vec![50.0, 70.0],
            iterations: 9,
            max_error_rad: 3e-9,
        };
        let f = Figures::new(warm, cold);
        assert_eq!(f.frame_ns_median, 200.0);
        assert_eq!(f.frame_ns_p99, 300.0);
        assert_eq!(f.iterations_mean, 2.0);
        assert_eq!(f.arm_cold_ns_median, 60.0);
        assert_eq!(f.arm_cold_iterations_mean, 4.5);
        assert_eq!(f.frames_not_converged, 1);
        let json = json(&args(4, 1), &f);
        let keys: Vec<&str> = json
            .as_object()
            .unwrap()
            .keys()
            .map(String::as_str)
            .collect();
        for key in [
            "bench",
            "frames",
            "passes",
            "frame_ns_median",
            "frame_ns_p99",
            "iterations_mean",
            "arm_cold_ns_median",
            "arm_cold_iterations_mean",
            "max_joint_error_rad",
            "arm_cold_max_error_rad",
            "max_residual_deg",
            "frames_not_converged",
        ] {
            assert!(keys.contains(&key), "{key} missing from {json}");
        }
        assert_eq!(keys.len(), 12);
        assert_eq!(json["bench"], "ik");
        assert_eq!(json["arm_cold_iterations_mean"], 4.5);
    }
}
