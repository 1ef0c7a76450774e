//! `ubk eval paper`: the paper's five experiments on the simulator, against ground truth.
//!
//! The subject stands in the neutral pose, from which the host calibrates the mounts, then
//! performs the experiment. With `--two-pose` the subject also holds a T-pose and the host
//! calibrates from both poses (mounts, and the arm sensors' heading offsets that one pose
//! cannot see: see `ubk_host::calibration::two_pose_outcome`). The hidden `--diagnose`
//! decomposes one experiment's joint error (module `diagnose`).

mod diagnose;

use indicatif::ProgressBar;
use ubk_core::fusion::FusionConfig;
use ubk_core::kinematics::JointVariables;
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use ubk_core::so3;
use ubk_core::types::Quat;
use ubk_core::types::Vec3;
use ubk_host::capture::Capture;
use ubk_host::offline::{solve_capture, solve_capture_two_pose};
use ubk_host::pipeline::BodyFrame;
use ubk_sim::motion::{
    FUNCTIONAL_PREFIX_SECS, MotionScript, STATIC_SECS, T_POSE_PREFIX_SECS, T_POSE_WINDOW_SECS,
};
use ubk_sim::rig::{OfflineRun, Rig, RigConfig};
use ubk_sim::sensors::ErrorLevel;
use ubk_sim::subject::{SubjectTruth, nominal_placements};

/// Arguments of `ubk eval paper`.
#[derive(clap::Args)]
pub struct Args {
    /// Seed of the sensor errors, clocks, link faults and mounting errors.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The subject also holds a T-pose after the neutral pose, and the host calibrates from
    /// both (mounts and the arm sensors' heading offsets). It helps only if the T-pose is
    /// held within a degree or two of the ideal: see `--t-pose-imprecision-deg`.
    #[arg(long)]
    pub two_pose: bool,
    /// With `--two-pose`: how far the simulated subject's T-pose is from the ideal one the
    /// calibration assumes, degrees rms per joint angle.
    #[arg(long, default_value_t = ubk_sim::rig::T_POSE_IMPRECISION_DEG)]
    pub t_pose_imprecision_deg: f64,
    /// The simulated subject holds its calibration pose off by this many degrees at every
    /// joint (spherical joints about a random axis, elbows flexed).
    #[arg(long, default_value_t = 0.0)]
    pub pose_error_deg: f64,
    /// Leave out the functional step. By default the subject bends and straightens both
    /// elbows for 10 s after the neutral pose, as the tracker's wizard and docs/CALIBRATION.md
    /// ask, and the host estimates each elbow's hinge axis, the arm mounts and the subject's
    /// heading from it (`ubk_host::calibration::functional_calibration`); with this flag the
    /// heading comes from the trunk sensors' nominal mounts and nothing is estimated from
    /// motion.
    #[arg(long)]
    pub no_functional: bool,
    /// The boards' own sensor calibration: `calibrated` (the default) simulates boards with
    /// their raw hard/soft iron and accelerometer errors that were calibrated the way the
    /// README tells users (`ubk calibrate-boards`: a 20 s tumble each, fitted on the host and
    /// stored on the board); `uncalibrated` simulates boards nobody calibrated, with the
    /// smaller residual errors of a factory trim only (the figures before board calibration
    /// existed).
    #[arg(long, value_enum, default_value_t = Boards::Calibrated)]
    pub boards: Boards,
    /// Smooth each solved take (`ubk solve`'s default for offline input, see
    /// docs/SMOOTHER.md) before comparing it with the truth, instead of the per-frame solve.
    #[arg(long)]
    pub smooth: bool,
    /// Instead of the figures, decompose the joint error of one experiment (`--script`):
    /// the chain re-run at the boards with parts replaced by the simulator's truth.
    #[arg(long, hide = true)]
    pub diagnose: bool,
    /// The experiment `--diagnose` looks at (a name or its letter).
    #[arg(long, default_value = "c", hide = true)]
    pub script: String,
    /// With `--diagnose`: also try a few other fusion time constants.
    #[arg(long, hide = true)]
    pub sweep: bool,
    /// With `--diagnose`: make these sensors ideal (`accel`, `gyro`, `mag` or `all`; repeat
    /// or comma-separate) to isolate the others' errors.
    #[arg(long, value_delimiter = ',', hide = true)]
    pub ideal: Vec<String>,
    /// With `--diagnose`: the subject holds a T-pose after the neutral window, and a
    /// two-pose calibration (N, T) is tried as well.
    #[arg(long, hide = true)]
    pub t_pose: bool,
}

/// How the simulated boards' own sensors are calibrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Boards {
    /// Raw sensor errors, calibrated by the board-calibration procedure.
    Calibrated,
    /// Factory-trim residual errors, no board calibration.
    Uncalibrated,
}

impl Boards {
    /// The rig's sensor errors and stored calibrations for `seed` (the same for every
    /// experiment: the boards are the same units).
    pub fn configure(self, seed: u64) -> anyhow::Result<BoardSetup> {
        match self {
            Boards::Uncalibrated => Ok(BoardSetup {
                errors: ubk_sim::sensors::ErrorLevel::Realistic,
                calibrations: Vec::new(),
            }),
            Boards::Calibrated => {
                let mut config = RigConfig::realistic(MotionScript::ArmStill, seed);
                config.errors = ubk_sim::sensors::ErrorLevel::Uncalibrated;
                let calibrations =
                    ubk_host::board_calibration::simulated::calibrate_rig_boards(&config)
                        .map_err(|e| anyhow::anyhow!("board calibration on the simulator: {e}"))?;
                Ok(BoardSetup {
                    errors: config.errors,
                    calibrations,
                })
            }
        }
    }
}

/// The boards' sensor errors and what each has stored.
#[derive(Debug, Clone)]
pub struct BoardSetup {
    /// The sensors' error level.
    pub errors: ubk_sim::sensors::ErrorLevel,
    /// Each board's stored calibration ([`RigConfig::board_calibrations`]).
    pub calibrations: Vec<Option<ubk_proto::SensorCalibration>>,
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
    /// RMS error per joint, degrees, in [`JOINT_NAMES`] order.
    pub per_joint_rms_deg: [f64; 5],
    /// Frames compared.
    pub frames: usize,
}

/// The five joints the joint-angle error is taken over, in [`JointErrors`] order.
pub const JOINT_NAMES: [&str; 5] = ["waist", "shoulder_r", "elbow_r", "shoulder_l", "elbow_l"];

/// Squared joint-angle errors summed per joint: spherical joints by the angle of the rotation
/// between the solved and the true joint rotation, elbows by their angle difference.
#[derive(Debug, Clone, Copy, Default)]
pub struct JointErrors {
    sq: [f64; 5],
    n: usize,
}

impl JointErrors {
    /// The error of each joint of one frame, rad, in [`JOINT_NAMES`] order.
    pub fn errors(solved: &JointVariables, truth: &JointVariables) -> [f64; 5] {
        let angle = |a: &Vec3, b: &Vec3| so3::exp_quat(a).angle_to(&so3::exp_quat(b));
        let (s, t) = (solved, truth);
        [
            angle(&s.waist, &t.waist),
            angle(&s.shoulder.right, &t.shoulder.right),
            (s.elbow_rad.right - t.elbow_rad.right).abs(),
            angle(&s.shoulder.left, &t.shoulder.left),
            (s.elbow_rad.left - t.elbow_rad.left).abs(),
        ]
    }

    /// Adds one frame.
    pub fn push(&mut self, solved: &JointVariables, truth: &JointVariables) {
        for (sq, e) in self.sq.iter_mut().zip(Self::errors(solved, truth)) {
            *sq += e * e;
        }
        self.n += 1;
    }

    /// Frames added.
    pub fn frames(&self) -> usize {
        self.n
    }

    /// RMS over every joint and frame, degrees (0 with no frame).
    pub fn rms_deg(&self) -> f64 {
        let total: f64 = self.sq.iter().sum();
        (total / (5 * self.n.max(1)) as f64).sqrt().to_degrees()
    }

    /// RMS per joint, degrees.
    pub fn per_joint_rms_deg(&self) -> [f64; 5] {
        self.sq
            .map(|sq| (sq / self.n.max(1) as f64).sqrt().to_degrees())
    }
}

/// How the subject is calibrated before an experiment.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// The neutral pose (N-pose) window only.
    OnePose,
    /// The N-pose window, then a T-pose held before the experiment: measures the arm
    /// sensors' heading offsets (see `ubk_host::calibration::two_pose_outcome`).
    TwoPose,
}

/// Runs one experiment: simulate with realistic errors, calibrate from the static window(s)
/// of `protocol`, solve, compare from the start of the experiment's movement.
// Each argument is one of `ubk eval paper`'s own settings, passed through as given.
#[allow(clippy::too_many_arguments)]
pub fn run_experiment(
    script: MotionScript,
    seed: u64,
    protocol: Protocol,
    t_pose_imprecision_deg: f64,
    pose_error_deg: f64,
    functional: bool,
    boards: &BoardSetup,
    smooth: bool,
) -> anyhow::Result<ExperimentResult> {
    let mut config = RigConfig::realistic(script, seed);
    config.errors = boards.errors;
    config.board_calibrations = boards.calibrations.clone();
    config.t_pose_prefix = protocol == Protocol::TwoPose;
    config.functional_prefix = functional;
    config.t_pose_imprecision_deg = t_pose_imprecision_deg;
    config.calibration_pose_error_deg = pose_error_deg;
    let run = OfflineRun::generate(&config, None)
        .ok_or_else(|| anyhow::anyhow!("could not build the simulated rig"))?;
    let capture = Capture::from_simulation(&run);
    // The functional step comes right after the neutral window; a T-pose after it.
    let step_secs = if functional {
        FUNCTIONAL_PREFIX_SECS
    } else {
        0.0
    };
    let (frames, solved_with) =
        calibrate_and_solve(script, &config, &capture, protocol, step_secs)?;
    let frames = if smooth {
        let config = ubk_host::smooth::SmootherConfig::default();
        ubk_host::smooth::smooth_frames(&frames, &solved_with, &config).0
    } else {
        frames
    };
    let compare_from = step_secs
        + match protocol {
            Protocol::OnePose => STATIC_SECS,
            Protocol::TwoPose => STATIC_SECS + T_POSE_PREFIX_SECS,
        };
    // The mapped host time runs the link's minimum delay behind the truth.
    let mut comparison = Comparison::default();
    for f in &frames {
        let t_true = f.t_secs - config.link.delay_mean_secs;
        if t_true < compare_from || f.any_gap() {
            continue;
        }
        if let Some((joints, wrists)) = truth_at(&run.truth, t_true) {
            comparison.push(f, &joints, &wrists);
        }
    }
    comparison.result(script.name())
}

/// The host's model before calibration: it knows the geometry and the nominal strap
/// orientations (as a model file would give them), not the mounting errors: calibration
/// finds those.
fn nominal_host_model(height_m: f64) -> anyhow::Result<BodyModel> {
    let model = BodyModel::from_height(height_m).map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(model.with_mounts(nominal_placements(&model).map(|_, p| p.segment_from_sensor)))
}

/// Calibrates from the static window(s) of `protocol` (and the functional step of
/// `step_secs` after the neutral window, when the rig has one) and solves the capture: the
/// solved frames and the model they were solved with. An error if the calibration was not
/// still.
fn calibrate_and_solve(
    script: MotionScript,
    config: &RigConfig,
    capture: &Capture,
    protocol: Protocol,
    step_secs: f64,
) -> anyhow::Result<(Vec<BodyFrame>, BodyModel)> {
    let host_model = nominal_host_model(config.height_m)?;
    let n_window = (0.5, STATIC_SECS - 0.5);
    let (frames, calib) = match protocol {
        Protocol::OnePose => solve_capture(capture, &host_model, Some(n_window), &mut |_| {}),
        Protocol::TwoPose => solve_capture_two_pose(
            capture,
            &host_model,
            n_window,
            (
                T_POSE_WINDOW_SECS.0 + step_secs,
                T_POSE_WINDOW_SECS.1 + step_secs,
            ),
            &mut |_| {},
        ),
    };
    if !calib.as_ref().is_some_and(|c| c.still) {
        anyhow::bail!(rejected(script, calib.as_ref().map(|c| c.max_rate_rad_s)));
    }
    let calibrated = calib.as_ref().and_then(|c| c.model);
    Ok(
        match (config.functional_prefix, calibrated, calib.as_ref()) {
            (true, Some(calibrated), Some(outcome)) => {
                // The step's own seconds, as the wizard collects them (the experiment after it
                // is not part of the calibration).
                let streamed = streamed_orientations(config, STATIC_SECS + step_secs)?;
                let f = ubk_host::calibration::functional_calibration(
                    &calibrated,
                    outcome,
                    ubk_host::calibration::without_gaps(&streamed),
                );
                (
                    solve_capture(capture, &f.model, None, &mut |_| {}).0,
                    f.model,
                )
            }
            _ => (frames, calibrated.unwrap_or(host_model)),
        },
    )
}

/// Why an experiment's calibration was refused: the script and the largest rotation rate in
/// the window (when the calibration got that far).
fn rejected(script: MotionScript, max_rate_rad_s: Option<f64>) -> String {
    let rate = max_rate_rad_s.map_or("unknown: no calibration outcome".to_string(), |r| {
        format!("{:.1}°/s", r.to_degrees())
    });
    format!(
        "{}: calibration rejected (largest rotation rate {rate})",
        script.name()
    )
}

/// The joint variables `u` of the way from `a` to `b`, linearly per variable; the nearer
/// of the two when a rotation vector flips sign near π between them (no interpolation
/// across a flip).
fn lerp_joints(a: &JointVariables, b: &JointVariables, u: f64) -> JointVariables {
    let (a, b) = (a.to_array(), b.to_array());
    let flip = a.iter().zip(b).any(|(a, b)| (a - b).abs() > 0.5);
    let mut m = a;
    for ((m, a), b) in m.iter_mut().zip(a).zip(b) {
        *m = if flip {
            if u < 0.5 { a } else { b }
        } else {
            a + u * (b - a)
        };
    }
    JointVariables::from_array(&m)
}

/// The true joint variables and wrist positions at `t_secs`, interpolated between the
/// truth's samples at the sensor rate; `None` past the truth's end.
fn truth_at(truth: &[SubjectTruth], t_secs: f64) -> Option<(JointVariables, Sides<Vec3>)> {
    // The solve ticks fall between the sensor-rate samples: interpolate linearly (exact to
    // the motion's curvature over 5 ms) rather than take the nearest sample, which is up to
    // half a period off.
    let pos = t_secs / ubk_sim::board::SENSOR_PERIOD_SECS;
    let idx = pos.floor() as usize;
    let (t0, t1) = (truth.get(idx)?, truth.get(idx + 1)?);
    let u = pos - idx as f64;
    let joints = lerp_joints(&t0.pose.joints, &t1.pose.joints, u);
    let wrist = |side: Side| {
        t0.body.wrist_in_world_m[side] * (1.0 - u) + t1.body.wrist_in_world_m[side] * u
    };
    Some((
        joints,
        Sides {
            right: wrist(Side::Right),
            left: wrist(Side::Left),
        },
    ))
}

/// Solved frames against the truth: squared errors summed.
#[derive(Debug, Default)]
struct Comparison {
    /// Wrist position error squared per world axis, m², both wrists.
    wrist_sq: [f64; 3],
    /// Wrist positions compared (two per frame).
    wrists: usize,
    joint_errors: JointErrors,
    /// Frames compared.
    frames: usize,
}

impl Comparison {
    /// Adds one solved frame against the truth at its time.
    fn push(&mut self, frame: &BodyFrame, joints: &JointVariables, wrists: &Sides<Vec3>) {
        self.frames += 1;
        for side in Side::ALL {
            let e = frame.pose.wrist_in_world_m[side] - wrists[side];
            for k in 0..3 {
                self.wrist_sq[k] += e[k] * e[k];
            }
            self.wrists += 1;
        }
        self.joint_errors.push(&frame.joints, joints);
    }

    /// The experiment's figures; an error naming it when no frame was compared.
    fn result(&self, name: String) -> anyhow::Result<ExperimentResult> {
        if self.frames == 0 {
            anyhow::bail!("{name}: no frame to compare");
        }
        Ok(ExperimentResult {
            name,
            wrist_rms_cm: self
                .wrist_sq
                .map(|s| 100.0 * (s / self.wrists as f64).sqrt()),
            joint_rms_deg: self.joint_errors.rms_deg(),
            per_joint_rms_deg: self.joint_errors.per_joint_rms_deg(),
            frames: self.frames,
        })
    }
}

/// Every board's streamed orientation at every tick up to `until_secs` where all six
/// streamed (the same run again at the boards, without the link): what the functional step
/// reads.
fn streamed_orientations(
    config: &RigConfig,
    until_secs: f64,
) -> anyhow::Result<Vec<SegmentMap<Quat>>> {
    let mut config = config.clone();
    config.autostart = true;
    let mut rig = Rig::new(&config).ok_or_else(|| anyhow::anyhow!("could not build the rig"))?;
    let duration = rig.subject.motion().duration_secs().min(until_secs);
    let mut out = Vec::new();
    while rig.now_secs() < duration {
        let (_, samples) = rig.tick();
        let mut q = SegmentMap::splat(Quat::identity());
        let mut complete = true;
        for (s, sample) in Segment::ALL.into_iter().zip(samples) {
            match sample {
                Some(x) => q[s] = x.estimate,
                None => complete = false,
            }
        }
        if complete {
            out.push(q);
        }
    }
    Ok(out)
}

/// The fusion configurations `--diagnose` compares: the default and without sensor lags,
/// and with `sweep` a few other time constants (without lags).
fn diagnose_configs(sweep: bool) -> Vec<(&'static str, FusionConfig)> {
    let default = FusionConfig::DEFAULT;
    let no_lag = FusionConfig {
        accel_lag_secs: 0.0,
        mag_lag_secs: 0.0,
        ..default
    };
    let mut configs = vec![("default", default), ("lags 0", no_lag)];
    if sweep {
        configs.extend([
            (
                "tau_accel 1",
                FusionConfig {
                    tau_accel_secs: 1.0,
                    ..no_lag
                },
            ),
            (
                "tau_accel 5",
                FusionConfig {
                    tau_accel_secs: 5.0,
                    ..no_lag
                },
            ),
            (
                "tau_heading 5",
                FusionConfig {
                    tau_heading_secs: 5.0,
                    ..no_lag
                },
            ),
            (
                "tau_heading 60",
                FusionConfig {
                    tau_heading_secs: 60.0,
                    ..no_lag
                },
            ),
        ]);
    }
    configs
}

/// The error level of the accelerometer, gyro and magnetometer for `--ideal`: `None` when
/// no sensor is named (the rig's own levels), else ideal for the sensors named (`all`: every
/// one) and realistic for the others. An unknown name is refused.
fn ideal_levels(ideal: &[String]) -> anyhow::Result<Option<[ErrorLevel; 3]>> {
    const SENSORS: [&str; 3] = ["accel", "gyro", "mag"];
    if let Some(bad) = ideal
        .iter()
        .find(|s| !SENSORS.contains(&s.as_str()) && *s != "all")
    {
        anyhow::bail!("--ideal takes accel, gyro, mag or all, not {bad:?}");
    }
    if ideal.is_empty() {
        return Ok(None);
    }
    let level = |name: &str| {
        if ideal.iter().any(|s| s == name || s == "all") {
            ErrorLevel::Ideal
        } else {
            ErrorLevel::Realistic
        }
    };
    Ok(Some(SENSORS.map(level)))
}

/// `--diagnose`: the decomposition of one experiment's joint error.
fn run_diagnose(args: &Args) -> anyhow::Result<()> {
    let script = MotionScript::parse(&args.script)
        .ok_or_else(|| anyhow::anyhow!("unknown script {:?}", args.script))?;
    diagnose::run(
        script,
        args.seed,
        &diagnose_configs(args.sweep),
        ideal_levels(&args.ideal)?,
        args.t_pose,
        args.t_pose_imprecision_deg,
    )
}

/// The calibration protocol's name, as printed and in the JSON.
fn protocol_name(protocol: Protocol) -> &'static str {
    match protocol {
        Protocol::OnePose => "one-pose (N)",
        Protocol::TwoPose => "two-pose (N, T)",
    }
}

/// Prints the settings the experiments ran with.
fn print_settings(args: &Args, protocol: Protocol) {
    println!(
        "boards: {}",
        match args.boards {
            Boards::Calibrated => "raw sensor errors, calibrated by a simulated 20 s tumble each",
            Boards::Uncalibrated => "factory-trim residual errors, no board calibration",
        }
    );
    println!(
        "calibration pose error {}° per joint, functional step {}, {}",
        args.pose_error_deg,
        if args.no_functional {
            "off (heading from the trunk sensors)"
        } else {
            "on (elbow axes, arm mounts and heading from 10 s of elbow motion)"
        },
        if args.smooth {
            "smoothed (offline smoother)"
        } else {
            "per-frame solve"
        }
    );
    let name = protocol_name(protocol);
    match protocol {
        Protocol::OnePose => println!("calibration: {name}, seed {}", args.seed),
        Protocol::TwoPose => println!(
            "calibration: {name}, T-pose imprecision {}° rms, seed {}",
            args.t_pose_imprecision_deg, args.seed
        ),
    }
}

/// Prints one row per experiment.
fn print_table(results: &[ExperimentResult]) {
    println!("experiment                 frames   wrist RMS x / y / z (cm)   joint RMS (deg)");
    for r in results {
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
}

/// The last line: one JSON object with every experiment, the worst figures and the settings.
fn json(args: &Args, protocol: Protocol, results: &[ExperimentResult]) -> serde_json::Value {
    let max_wrist = results
        .iter()
        .flat_map(|r| r.wrist_rms_cm)
        .fold(0.0_f64, f64::max);
    let max_joint = results
        .iter()
        .map(|r| r.joint_rms_deg)
        .fold(0.0_f64, f64::max);
    serde_json::json!({
        "experiments": results.iter().map(|r| serde_json::json!({
            "name": r.name,
            "wrist_rms_cm": r.wrist_rms_cm,
            "joint_rms_deg": r.joint_rms_deg,
            "joint_rms_deg_by_joint": JOINT_NAMES
                .iter()
                .zip(r.per_joint_rms_deg)
                .map(|(n, v)| ((*n).to_string(), serde_json::json!(v)))
                .collect::<serde_json::Map<_, _>>(),
        })).collect::<Vec<_>>(),
        "max_wrist_rms_cm": max_wrist,
        "max_joint_rms_deg": max_joint,
        "calibration": protocol_name(protocol),
        "pose_error_deg": args.pose_error_deg,
        "functional": !args.no_functional,
        "smoothed": args.smooth,
        "boards": match args.boards {
            Boards::Calibrated => "calibrated",
            Boards::Uncalibrated => "uncalibrated",
        },
    })
}

/// Runs the five experiments and prints the figures.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.diagnose {
        return run_diagnose(&args);
    }
    let boards = args.boards.configure(args.seed)?;
    let bar = ProgressBar::new(MotionScript::PAPER.len() as u64);
    let mut results = Vec::new();
    let protocol = if args.two_pose {
        Protocol::TwoPose
    } else {
        Protocol::OnePose
    };
    for script in MotionScript::PAPER {
        results.push(run_experiment(
            script,
            args.seed,
            protocol,
            args.t_pose_imprecision_deg,
            args.pose_error_deg,
            !args.no_functional,
            &boards,
            args.smooth,
        )?);
        bar.inc(1);
    }
    bar.finish_and_clear();
    print_settings(&args, protocol);
    print_table(&results);
    println!("{}", json(&args, protocol, &results));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// `ubk eval paper`'s arguments from a command line.
    #[derive(clap::Parser)]
    struct Cli {
        #[command(flatten)]
        args: Args,
    }

    fn args(line: &[&str]) -> Args {
        Cli::parse_from(std::iter::once("paper").chain(line.iter().copied())).args
    }

    fn joints(values: [f64; JointVariables::COUNT]) -> JointVariables {
        JointVariables::from_array(&values)
    }

    #[test]
    fn joints_are_interpolated_per_variable_but_not_across_a_flip() {
        let a = joints([0.0; JointVariables::COUNT]);
        let b = joints([0.2; JointVariables::COUNT]);
        let m = lerp_joints(&a, &b, 0.25).to_array();
        assert!(m.iter().all(|v| (v - 0.05).abs() < 1e-12), "{m:?}");
        // One variable jumps by more than 0.5 rad (a rotation vector flipping near π): the
        // nearer sample, whole.
        let mut far = [0.2; JointVariables::COUNT];
        far[3] = 3.0;
        let flipped = joints(far);
        assert_eq!(lerp_joints(&a, &flipped, 0.25).to_array(), a.to_array());
        assert_eq!(
            lerp_joints(&a, &flipped, 0.75).to_array(),
            flipped.to_array()
        );
    }

    #[test]
    fn no_frame_compared_is_an_error_naming_the_experiment() {
        let e = Comparison::default()
            .result("b-arm-still".into())
            .err()
            .map(|e| e.to_string());
        assert_eq!(e.as_deref(), Some("b-arm-still: no frame to compare"));
    }

    #[test]
    fn a_rejected_calibration_says_its_rate_or_that_there_is_none_never_nan() {
        let script = MotionScript::ArmStill;
        assert_eq!(
            rejected(script, Some(1f64.to_radians() * 12.34)),
            "b-arm-still: calibration rejected (largest rotation rate 12.3°/s)"
        );
        let none = rejected(script, None);
        assert!(!none.contains("NaN"), "{none}");
        assert!(none.contains("no calibration outcome"), "{none}");
    }

    #[test]
    fn ideal_sensors_are_named_and_an_unknown_one_refused() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(ideal_levels(&[]).unwrap(), None);
        assert_eq!(
            ideal_levels(&names(&["gyro"])).unwrap(),
            Some([
                ErrorLevel::Realistic,
                ErrorLevel::Ideal,
                ErrorLevel::Realistic
            ])
        );
        assert_eq!(
            ideal_levels(&names(&["all"])).unwrap(),
            Some([ErrorLevel::Ideal; 3])
        );
        let e = ideal_levels(&names(&["accel", "magnet"])).unwrap_err();
        assert!(e.to_string().contains("not \"magnet\""), "{e}");
    }

    #[test]
    fn the_sweep_adds_four_configurations_without_lags() {
        assert_eq!(diagnose_configs(false).len(), 2);
        let sweep = diagnose_configs(true);
        assert_eq!(sweep.len(), 6);
        for (name, config) in &sweep[1..] {
            assert_eq!(config.mag_lag_secs, 0.0, "{name}");
        }
    }

    #[test]
    fn the_json_has_each_experiment_the_worst_figures_and_the_settings() {
        let result = |name: &str, wrist: [f64; 3], joint: f64| ExperimentResult {
            name: name.into(),
            wrist_rms_cm: wrist,
            joint_rms_deg: joint,
            per_joint_rms_deg: [joint; 5],
            frames: 100,
        };
        let results = [
            result("a", [0.5, 0.9, 0.1], 1.3),
            result("b", [0.2, 0.2, 0.3], 0.7),
        ];
        let json = json(
            &args(&["--smooth", "--boards", "uncalibrated"]),
            Protocol::TwoPose,
            &results,
        );
        assert_eq!(json.as_object().unwrap().len(), 8);
        assert_eq!(json["max_wrist_rms_cm"], 0.9);
        assert_eq!(json["max_joint_rms_deg"], 1.3);
        assert_eq!(json["calibration"], "two-pose (N, T)");
        assert_eq!(json["smoothed"], true);
        assert_eq!(json["functional"], true);
        assert_eq!(json["boards"], "uncalibrated");
        let experiments = json["experiments"].as_array().unwrap();
        assert_eq!(experiments.len(), 2);
        assert_eq!(experiments[1]["name"], "b");
        let by_joint = experiments[0]["joint_rms_deg_by_joint"]
            .as_object()
            .unwrap();
        let mut names: Vec<&str> = by_joint.keys().map(String::as_str).collect();
        names.sort_unstable();
        let mut expected = JOINT_NAMES;
        expected.sort_unstable();
        assert_eq!(names, expected);
    }
}
