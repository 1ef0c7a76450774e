//! `ubk solve`: a capture or an OpenSense `.sto` into joint angles and positions.

use anyhow::{Context, anyhow, bail};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::{Path, PathBuf};
use ubk_core::calib::hinge::HingeError;
use ubk_core::calib::{Heading, StaticPose, calibrate_static};
use ubk_core::model::{BodyModel, Segment, SegmentMap, Side, Sides};
use ubk_core::types::Quat;
use ubk_host::calibration::{
    AxisSource, CalibrationCollector, CalibrationOutcome, ElbowReport, Facing, MAX_STILL_DRIFT_RAD,
    describe_elbow_from, describe_heading, functional_calibration_with_rates, functional_elbows,
    functional_elbows_with_rates, raw_rates,
};
use ubk_host::capture::Capture;
use ubk_host::export::{ExportError, ExportFormat, ExportStream, GridPlan, export_file};
use ubk_host::offline::{
    SolvedWithInputs, solve_capture, solve_capture_parallel, solve_capture_parallel_with_inputs,
    solve_capture_with_inputs, solve_rows, solve_rows_each,
};
use ubk_host::pipeline::BodyFrame;
use ubk_host::refuse::{ScaleCorrection, refuse_capture};
use ubk_host::smooth::{BLOCK_NAMES, SmoothReport, SmootherConfig, smooth_frames};
use ubk_host::sto::{StoRow, UpAxis, default_sto_column, read_sto};

/// Arguments of `ubk solve`.
#[derive(clap::Args)]
pub struct Args {
    /// Input: a recording from `ubk record` (`.ubkrec`) or an OpenSense orientation `.sto`.
    pub input: PathBuf,
    /// Output, its format by its name: `.csv` (every solved value), `.mot` (OpenSim motion
    /// of the Rajagopal 2015 model's coordinates), `_joints.mot` (ubk's own joint variables
    /// as an OpenSim motion), `.sto` (OpenSense sensor orientations) or `.bvh`. See
    /// docs/EXPORTS.md.
    #[arg(long)]
    pub out: PathBuf,
    /// Body model TOML file (ubk-core's format); default: the recording's own (calibrated,
    /// unless `--calibrate` is given) model, else scaled from `--height`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Body height for the default model, m.
    #[arg(long)]
    pub height: Option<f64>,
    /// Calibrate the sensor mounts from a static neutral pose held in this window of the
    /// input, `START,END` seconds (e.g. `0.5,2.5`). The window must lie inside the take,
    /// and a window where the subject moved is refused (nothing is written). See
    /// docs/CALIBRATION.md.
    #[arg(long, value_parser = parse_window)]
    pub calibrate: Option<(f64, f64)>,
    /// With `--calibrate`: use the window even if the subject moved in it (the report says
    /// how much).
    #[arg(long, requires = "calibrate")]
    pub allow_motion: bool,
    /// With `--calibrate`: the way the subject faced during the window, a horizontal axis of
    /// the input's own world frame (`x`, `-x`, `y`, `-y`, `z`, `-z`). Default for an `.sto`:
    /// `x` (OpenSense's convention, the subject faces the ground's +X); for a recording the
    /// pelvis and torso sensors' mounts as the body model gives them.
    #[arg(long, requires = "calibrate", value_parser = ["x", "-x", "y", "-y", "z", "-z"])]
    pub facing: Option<String>,
    /// Skip the functional step (each elbow's hinge axis and the arm mounts estimated from
    /// the take's elbow motion, once the mounts are calibrated: `--calibrate`, `--model` or
    /// a recording's own calibration): keep the model's elbow axes.
    #[arg(long)]
    pub no_functional: bool,
    /// Write the model solved with (calibrated mounts, functional elbow axes) to this TOML
    /// file, to pass as `--model` next time.
    #[arg(long)]
    pub save_model: Option<PathBuf>,
    /// Up axis of a `.sto` input's world frame (OpenSim's ground is y up).
    #[arg(long, default_value = "y", value_parser = ["y", "z"])]
    pub up_axis: String,
    /// Map a segment to a `.sto` column, `segment=column` (e.g. `forearm_r=hand_r_imu`);
    /// repeatable. Defaults: pelvis_imu, torso_imu, humerus_r_imu, humerus_l_imu,
    /// radius_r_imu, radius_l_imu.
    #[arg(long = "map")]
    pub maps: Vec<String>,
    /// Solve a recording in this many time pieces at once (each starts cold after a few
    /// seconds of warm-up, so frames near piece starts may differ slightly from a one-thread
    /// solve, which reproduces the live pipeline exactly).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Fuse the orientations again from the boards' raw stream (a recording made with
    /// `ubk record --raw`) instead of using the boards' own, with the firmware's filter.
    #[arg(long)]
    pub refuse: bool,
    /// With `--refuse`: `estimate` measures each board's gyro scale errors from the
    /// recording's own readings (the recording must turn every board briskly about each of
    /// its axes) and corrects them; `none` re-fuses the readings as recorded.
    #[arg(long, default_value = "estimate", value_parser = ["estimate", "none"], requires = "refuse")]
    pub gyro_scale: String,
    /// Solve even if a segment's board never streamed (or never identified itself): warn
    /// for each such segment instead of refusing.
    #[arg(long)]
    pub allow_missing: bool,
    /// Solve every frame on its own, as the live pipeline does, instead of smoothing the
    /// whole take (the default: see docs/SMOOTHER.md). With `--threads 1` this reproduces
    /// the live pipeline's output bit for bit.
    #[arg(long)]
    pub per_frame: bool,
}

fn parse_window(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(',')
        .ok_or_else(|| "expected START,END".to_string())?;
    let a: f64 = a.trim().parse().map_err(|_| "bad START".to_string())?;
    let b: f64 = b.trim().parse().map_err(|_| "bad END".to_string())?;
    if b > a {
        Ok((a, b))
    } else {
        Err("END must be after START".into())
    }
}

/// Loads a body model from TOML or scales one from a height; errors name the model file.
pub fn load_model(path: Option<&Path>, height_m: f64) -> anyhow::Result<BodyModel> {
    match path {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("model {}", p.display()))?;
            let file: ubk_core::model::file::BodyModelFile = toml::from_str(&text)
                .map_err(|e| anyhow!("model {}: {}", p.display(), toml_message(&text, &e)))?;
            file.to_model()
                .map_err(|e| anyhow!("model {}: {e}", p.display()))
        }
        None => BodyModel::from_height(height_m).map_err(|e| anyhow!("--height {height_m} m: {e}")),
    }
}

/// A TOML error as one line with the line number of its place in `text` (the library's
/// own text is a multi-line source snippet).
fn toml_message(text: &str, error: &toml::de::Error) -> String {
    let message = error
        .message()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ");
    match error.span() {
        Some(span) => {
            let before = text.as_bytes().get(..span.start).unwrap_or(text.as_bytes());
            let line = before.iter().filter(|b| **b == b'\n').count() + 1;
            format!("line {line}: {message}")
        }
        None => message,
    }
}

fn bar(len: u64, what: &str) -> ProgressBar {
    let bar = ProgressBar::new(len);
    bar.set_style(
        ProgressStyle::with_template(&format!("{what} {{bar:40}} {{percent}}%"))
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar
}

/// What a solve gives: the frames, the calibration (if asked), the model solved with and the
/// functional step's report lines.
struct Solved {
    frames: Vec<BodyFrame>,
    calibration: Option<CalibrationOutcome>,
    model: BodyModel,
    functional: Vec<String>,
}

/// The heading (rad, ubk's z-up world) of a horizontal axis of an input's world frame.
fn facing_heading(axis: &str, up: UpAxis) -> anyhow::Result<f64> {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (sign, name) = match axis.strip_prefix('-') {
        Some(n) => (-1.0, n),
        None => (1.0, axis),
    };
    // OpenSim's y-up ground into ubk's z-up world: x stays, z_opensim = −y_ubk.
    let base = match (up, name) {
        (_, "x") => 0.0,
        (UpAxis::Z, "y") => FRAC_PI_2,
        (UpAxis::Y, "z") => -FRAC_PI_2,
        _ => {
            bail!("--facing {axis}: that is the vertical axis of the input; give a horizontal one")
        }
    };
    Ok(if sign < 0.0 { base + PI } else { base })
}

/// The mounts of a calibration window refused for motion, for `--allow-motion`.
fn mounts_despite_motion(
    model: &BodyModel,
    outcome: &CalibrationOutcome,
) -> anyhow::Result<BodyModel> {
    let c = calibrate_static(
        model,
        StaticPose::NPose,
        &outcome.mean_world_from_sensor,
        Heading::Known {
            subject_heading_rad: outcome.heading_rad,
        },
    )
    .map_err(|e| anyhow!("calibration: {e}"))?;
    Ok(model.with_mounts(c.segment_from_sensor))
}

/// The functional step over a take's sensor orientations: the model with the new elbow axes
/// and arm mounts, and one report line per arm.
fn functional_step<'a>(
    model: &BodyModel,
    frames: impl IntoIterator<Item = &'a SegmentMap<Quat>>,
) -> (BodyModel, Vec<String>) {
    let (model, reports) = functional_elbows(model, frames);
    functional_lines(
        model,
        &reports,
        &Sides::from_fn(|_| AxisSource::Orientations),
    )
}

/// The functional step's model and its report, one line per arm (with where its axes came
/// from).
fn functional_lines(
    model: BodyModel,
    reports: &Sides<Result<ElbowReport, HingeError>>,
    sources: &Sides<AxisSource>,
) -> (BodyModel, Vec<String>) {
    let lines = Side::ALL
        .into_iter()
        .map(|side| {
            format!(
                "functional: {}",
                describe_elbow_from(side, &reports[side], &sources[side])
            )
        })
        .collect();
    (model, lines)
}

/// Solves and exports; writes nothing unless every check passes.
pub fn run(args: Args) -> anyhow::Result<()> {
    let input = args.input.display().to_string();
    // A bad output name is refused before a long solve; the error names the file.
    ExportFormat::from_path(&args.out).map_err(|e| anyhow!("{e}"))?;
    let given = args.model.is_some() || args.height.is_some();
    let model = load_model(args.model.as_deref(), args.height.unwrap_or(1.75))?;
    let is_sto = args
        .input
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("sto"));
    if is_sto && args.per_frame && ExportFormat::from_path(&args.out).is_ok_and(|f| f.streams()) {
        return run_sto_streamed(&args, &model, &input);
    }
    let solving = bar(1000, "solve ");
    let mut progress = |f: f64| solving.set_position((f * 1000.0) as u64);
    let solved = if is_sto {
        solve_sto(&args, &model, &mut progress)
    } else {
        solve_recording(&args, model, given, &mut progress)
    };
    solving.finish_and_clear();
    let Solved {
        mut frames,
        calibration,
        model,
        functional,
    } = solved.with_context(|| input.clone())?;

    if frames.is_empty() {
        bail!(
            "{input}: no frames could be solved (no board streamed long enough to make one); \
             nothing was written"
        );
    }
    if let Some(f) = frames.iter().find(|f| !f.joints.is_finite()) {
        bail!(
            "{input}: the solver gave non-finite joint angles at {:.3} s; nothing was written",
            f.t_secs
        );
    }
    let coverage = Coverage::of(&frames);
    coverage
        .check(args.allow_missing)
        .with_context(|| input.clone())?;
    for w in coverage.warnings(args.allow_missing) {
        eprintln!("warning: {input}: {w}");
    }
    // Smoothed only once the input passed every check; reported once the output is written
    // (a refusal stays one line).
    let mut smoothed_summary = None;
    if !args.per_frame {
        let (smoothed, report) = smooth_frames(&frames, &model, &SmootherConfig::default());
        if let Some(f) = smoothed.iter().find(|f| !f.joints.is_finite()) {
            bail!(
                "{input}: the smoother gave non-finite joint angles at {:.3} s; nothing was \
                 written (--per-frame solves without it)",
                f.t_secs
            );
        }
        frames = smoothed;
        smoothed_summary = Some(smooth_summary(&report));
    }
    report_model(&args, calibration.as_ref(), &functional, &model)?;
    let used_model = model;
    let exporting = bar(1000, "export");
    let exported = export_file(&args.out, &frames, &used_model, &mut |f| {
        exporting.set_position((f * 1000.0) as u64)
    });
    exporting.finish_and_clear();
    exported.map_err(|e| export_failed(&args.out, e))?;
    if let Some(line) = smoothed_summary {
        eprintln!("{line}");
    }
    let gaps = frames.iter().filter(|f| f.any_gap()).count();
    println!(
        "{} frames ({} with gaps) -> {}",
        frames.len(),
        gaps,
        args.out.display()
    );
    if gaps > 0 {
        println!("gaps per segment: {}", coverage.gap_summary());
    }
    Ok(())
}

/// Reports the calibration and the functional step, and saves the model they gave when
/// `--save-model` asks for it.
fn report_model(
    args: &Args,
    calibration: Option<&CalibrationOutcome>,
    functional: &[String],
    model: &BodyModel,
) -> anyhow::Result<()> {
    if let Some(c) = calibration {
        let heading = if c.heading_from_trunk_sensors {
            "from the pelvis and torso sensors worn as the model says; pass --facing to state it"
        } else {
            "as stated"
        };
        let state = if c.still {
            "ok"
        } else {
            "used despite motion (--allow-motion)"
        };
        eprintln!(
            "calibration: {state} (largest drift {:.1}° of {:.1}° allowed, heading {:.1}° {heading})",
            c.motion_rad.to_degrees(),
            MAX_STILL_DRIFT_RAD.to_degrees(),
            c.heading_rad.to_degrees(),
        );
    }
    for line in functional {
        eprintln!("{line}");
    }
    if let Some(path) = &args.save_model {
        let file = ubk_core::model::file::BodyModelFile::from_model(
            args.height.unwrap_or(BodyModel::DEFAULT_HEIGHT_M),
            model,
        );
        let text = toml::to_string_pretty(&file).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        std::fs::write(path, text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
        eprintln!("model -> {}", path.display());
    }
    Ok(())
}

/// `ubk solve` of an `.sto` per frame into a format written as it goes
/// ([`ExportStream`]): each frame is exported as soon as it is solved and none is kept. The
/// same checks, messages and bytes as the whole-take path; a refusal writes nothing.
fn run_sto_streamed(args: &Args, model: &BodyModel, input: &str) -> anyhow::Result<()> {
    let PreparedSto {
        rows,
        calibration,
        model,
        functional,
    } = prepare_sto(args, model).with_context(|| input.to_string())?;
    report_model(args, calibration.as_ref(), &functional, &model)?;
    let out = args.out.display().to_string();
    let export_error = |e: ExportError| export_failed(&args.out, e);
    let times: Vec<f64> = rows.iter().map(|r| r.t_secs).collect();
    let plan = GridPlan::of_sorted_times(&times).map_err(export_error)?;
    let Some(mut stream) = ExportStream::create(&args.out, plan, &model).map_err(export_error)?
    else {
        bail!("{out}: this format is written from the whole take (not frame by frame)");
    };
    let mut coverage = Coverage::default();
    let mut gaps = 0usize;
    let solving = bar(1000, "solve ");
    let solved = solve_rows_each(
        &rows,
        &model,
        &mut |f: f64| solving.set_position((f * 1000.0) as u64),
        &mut |frame: BodyFrame| {
            if !frame.joints.is_finite() {
                bail!(
                    "{input}: the solver gave non-finite joint angles at {:.3} s; nothing was \
                     written",
                    frame.t_secs
                );
            }
            coverage.add(&frame);
            gaps += usize::from(frame.any_gap());
            stream.push(frame).map_err(export_error)
        },
    );
    solving.finish_and_clear();
    // On any refusal the stream is dropped unfinished: nothing is written.
    solved?;
    coverage
        .check(args.allow_missing)
        .with_context(|| input.to_string())?;
    for w in coverage.warnings(args.allow_missing) {
        eprintln!("warning: {input}: {w}");
    }
    stream.finish().map_err(export_error)?;
    println!("{} frames ({gaps} with gaps) -> {out}", coverage.frames);
    if gaps > 0 {
        println!("gaps per segment: {}", coverage.gap_summary());
    }
    Ok(())
}

/// The one line for a failed export to `out`. The export is atomic (a temporary file renamed
/// over `out` once complete), so nothing was written and a file already at `out` is as it
/// was: the line says so.
fn export_failed(out: &Path, e: ExportError) -> anyhow::Error {
    match e {
        // It names the file already.
        ExportError::Io { .. } => {
            anyhow!("{e}; nothing was written (a file already there is kept)")
        }
        _ => anyhow!("{}: {e}", out.display()),
    }
}

/// An `.sto` read, with the model its calibration and functional step gave.
struct PreparedSto {
    rows: Vec<StoRow>,
    calibration: Option<CalibrationOutcome>,
    model: BodyModel,
    functional: Vec<String>,
}

/// Reads and solves an OpenSense `.sto`; errors are about the input file.
fn solve_sto(
    args: &Args,
    model: &BodyModel,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<Solved> {
    let PreparedSto {
        rows,
        calibration,
        model,
        functional,
    } = prepare_sto(args, model)?;
    let (frames, _) = solve_rows(&rows, &model, None, progress);
    Ok(Solved {
        frames,
        calibration,
        model,
        functional,
    })
}

/// Reads an OpenSense `.sto` and runs its calibration and functional step; errors are about
/// the input file.
fn prepare_sto(args: &Args, model: &BodyModel) -> anyhow::Result<PreparedSto> {
    let mut columns = SegmentMap::from_fn(|s| default_sto_column(s).to_string());
    for m in &args.maps {
        let (seg, col) = m
            .split_once('=')
            .ok_or_else(|| anyhow!("--map wants segment=column, got {m:?}"))?;
        let s = Segment::ALL
            .into_iter()
            .find(|s| s.name() == seg)
            .ok_or_else(|| anyhow!("--map {m}: unknown segment {seg:?}"))?;
        columns[s] = col.to_string();
    }
    let up = if args.up_axis == "z" {
        UpAxis::Z
    } else {
        UpAxis::Y
    };
    let text = std::fs::read_to_string(&args.input)?;
    let rows = read_sto(&text, &columns, up)?;
    let mut model = *model;
    let mut calibration = None;
    if let (Some(window), Some(first), Some(last)) = (args.calibrate, rows.first(), rows.last()) {
        check_window(window, (first.t_secs, last.t_secs))?;
        let heading_rad = facing_heading(args.facing.as_deref().unwrap_or("x"), up)?;
        let mut c = CalibrationCollector::new(window.1 - window.0, StaticPose::NPose);
        for r in rows
            .iter()
            .filter(|r| r.t_secs >= window.0 && r.t_secs <= window.1)
        {
            c.push(r.t_secs, &r.world_from_sensor);
        }
        let outcome = c.finish_facing(&model, Facing::Known { heading_rad });
        model = accepted_model(window, &outcome, &model, args.allow_motion)?;
        calibration = Some(outcome);
    }
    let mut functional = Vec::new();
    if !args.no_functional && (calibration.is_some() || args.model.is_some()) {
        let (m, lines) = functional_step(&model, rows.iter().map(|r| &r.world_from_sensor));
        model = m;
        functional = lines;
    }
    Ok(PreparedSto {
        rows,
        calibration,
        model,
        functional,
    })
}

/// The calibrated model of an outcome, or the refusal (`allow_motion` takes the mounts of a
/// window that moved).
fn accepted_model(
    window: (f64, f64),
    outcome: &CalibrationOutcome,
    model: &BodyModel,
    allow_motion: bool,
) -> anyhow::Result<BodyModel> {
    match (outcome.model, check_calibration(window, Some(outcome))) {
        (Some(m), Ok(())) => Ok(m),
        (_, Err(e)) if allow_motion && outcome.subwindows >= 2 => {
            mounts_despite_motion(model, outcome).map_err(|_| e)
        }
        (_, Err(e)) => Err(e),
        (None, Ok(())) => bail!("calibration gave no model"),
    }
}

/// Reads (and re-fuses, if asked) and solves a recording; errors are about the input file.
fn solve_recording(
    args: &Args,
    model: BodyModel,
    given: bool,
    progress: &mut dyn FnMut(f64),
) -> anyhow::Result<Solved> {
    let input = args.input.display();
    let capture = Capture::read(&args.input)?;
    for d in &capture.damage {
        eprintln!("warning: {input}: {d}");
    }
    let capture = if args.refuse {
        let correction = if args.gyro_scale == "none" {
            ScaleCorrection::None
        } else {
            ScaleCorrection::Estimate
        };
        let (refused, reports) = refuse_capture(&capture, correction);
        for r in &reports {
            eprintln!("re-fusion: {r}");
        }
        anyhow::ensure!(
            reports.iter().any(|r| r.rate_hz.is_some()),
            "no raw stream to re-fuse: record it with `ubk record --raw`"
        );
        refused
    } else {
        capture
    };
    let (Some(first), Some(last)) = (capture.chunks.first(), capture.chunks.last()) else {
        bail!("the recording holds no frames");
    };
    if let Some(window) = args.calibrate {
        check_window(window, (first.arrival_secs, last.arrival_secs))?;
    }
    let recorded = if args.calibrate.is_some() {
        capture.body_model
    } else {
        capture.calibrated_model.or(capture.body_model)
    };
    let model = match recorded {
        Some(m) if !given => m,
        _ => model,
    };
    // The functional step turns the arm mounts of a static pose: it needs calibrated ones
    // (a window here, the recording's own calibration, or a model the user gave).
    let calibrated = args.calibrate.is_some()
        || args.model.is_some()
        || (!given && capture.calibrated_model.is_some());
    let functional_runs = !args.no_functional && calibrated;
    let solve = |model: &BodyModel, window, keep, progress: &mut dyn FnMut(f64)| {
        let (frames, calibration) = match (args.threads > 1, keep) {
            (true, true) => {
                return solve_capture_parallel_with_inputs(&capture, model, window, args.threads);
            }
            (false, true) => return solve_capture_with_inputs(&capture, model, window, progress),
            (true, false) => solve_capture_parallel(&capture, model, window, args.threads),
            (false, false) => solve_capture(&capture, model, window, progress),
        };
        SolvedWithInputs {
            frames,
            inputs: Vec::new(),
            calibration,
        }
    };
    let SolvedWithInputs {
        mut frames,
        inputs,
        mut calibration,
    } = solve(&model, args.calibrate, functional_runs, progress);
    let mut used = model;
    if let Some(window) = args.calibrate {
        let outcome = calibration.as_ref();
        let Some(o) = outcome else {
            check_calibration(window, None)?;
            bail!("calibration gave no outcome");
        };
        let stated = match &args.facing {
            Some(axis) => Some(facing_heading(axis, UpAxis::Z)?),
            None => None,
        };
        let accepted = accepted_model(window, o, &model, args.allow_motion)?;
        let redo = stated.is_some() || o.model.is_none();
        if redo {
            // A stated heading (or an override of the stillness check) changes the mounts:
            // solve again with them, without the window.
            let mut o = o.clone();
            if let Some(h) = stated {
                o.heading_rad = h;
                o.heading_from_trunk_sensors = false;
            }
            used = mounts_despite_motion(&model, &o)?;
            frames = solve(&used, None, false, progress).frames;
            calibration = Some(o);
        } else {
            used = accepted;
        }
    }
    let functional = if args.no_functional {
        Vec::new()
    } else if !functional_runs {
        vec![
            "functional: not run: the mounts are not calibrated (no --calibrate, no \
             calibration in the recording, no --model); the model's elbow axes are used"
                .to_string(),
        ]
    } else {
        // From the very orientations the solve gave the IK, each arm skipping its gaps, and
        // from the boards' raw gyros where the recording has them (on the solve's clock
        // mapping), which need no common heading.
        let frames_with_gaps = inputs.iter().map(|f| (&f.world_from_sensor, &f.gaps));
        let rates = raw_rates(&capture, &used);
        let (m, lines) = match calibration.as_ref() {
            // With this take's static window, the elbows also tell the subject's heading.
            Some(outcome) => {
                let f = functional_calibration_with_rates(
                    &used,
                    outcome,
                    frames_with_gaps,
                    Some(&rates),
                );
                let (m, mut lines) = functional_lines(f.model, &f.elbows, &f.sources);
                lines.push(format!("functional: {}", describe_heading(&f.heading)));
                (m, lines)
            }
            None => {
                let (m, reports, sources) =
                    functional_elbows_with_rates(&used, frames_with_gaps, Some(&rates));
                functional_lines(m, &reports, &sources)
            }
        };
        if m != used {
            used = m;
            frames = solve(&used, None, false, progress).frames;
        }
        lines
    };
    Ok(Solved {
        frames,
        calibration,
        model: used,
        functional,
    })
}

/// The smoother's line for the user: the noise it measured per block.
fn smooth_summary(report: &SmoothReport) -> String {
    let blocks: Vec<String> = BLOCK_NAMES
        .iter()
        .zip(report.sigma_rad)
        .map(|(name, s)| match s {
            Some(s) => format!("{name} {:.3}°", s.to_degrees()),
            None => format!("{name} per-frame (too few frames)"),
        })
        .collect();
    format!(
        "smoother: {} frames smoothed; orientation noise measured from the take: {} \
         (--per-frame to solve each frame on its own)",
        report.frames_smoothed,
        blocks.join(", ")
    )
}

/// Seconds for a message: one decimal when that is exact (`30.0`), else in full (`0.25`).
fn secs(x: f64) -> String {
    let short = format!("{x:.1}");
    if short.parse::<f64>() == Ok(x) {
        short
    } else {
        format!("{x}")
    }
}

/// A window edge this close outside the take's first or last frame still counts as inside,
/// seconds: a recording's first frame comes a few milliseconds after 0, and `--calibrate
/// 0,2` means "from the start". (The calibration uses the frames inside the window.) Any
/// real miss is larger, and shows in the message's two decimals.
const WINDOW_EDGE_TOLERANCE_SECS: f64 = 0.05;

/// The calibration window must lie inside the take's span (seconds, first to last), within
/// [`WINDOW_EDGE_TOLERANCE_SECS`].
fn check_window((start, end): (f64, f64), (first, last): (f64, f64)) -> anyhow::Result<()> {
    if start >= first - WINDOW_EDGE_TOLERANCE_SECS && end <= last + WINDOW_EDGE_TOLERANCE_SECS {
        return Ok(());
    }
    let how = if end < first || start > last {
        "lies outside"
    } else {
        "is not inside"
    };
    bail!(
        "calibration window {}–{} s {how} the take ({first:.2}–{last:.2} s)",
        secs(start),
        secs(end)
    )
}

/// A calibration asked for must have been done and accepted (the subject still).
fn check_calibration(
    (start, end): (f64, f64),
    outcome: Option<&CalibrationOutcome>,
) -> anyhow::Result<()> {
    let window = format!("calibration window {}–{} s", secs(start), secs(end));
    let Some(o) = outcome else {
        bail!(
            "{window} gave no calibration (the solved data did not cover it); \
             pick a window well inside the take, or solve without --calibrate"
        );
    };
    if o.still {
        return Ok(());
    }
    if o.motion_rad > MAX_STILL_DRIFT_RAD {
        let who = o.moving_segment.map_or("a sensor", |s| s.name());
        bail!(
            "{window} rejected: the subject moved ({who} turned {:.1}° within the window, \
             low-passed rate up to {:.1}°/s; still is at most {:.1}°); pick a window where \
             the subject holds still, pass --allow-motion to use it anyway, or solve without \
             --calibrate",
            o.motion_rad.to_degrees(),
            o.max_rate_rad_s.to_degrees(),
            MAX_STILL_DRIFT_RAD.to_degrees()
        );
    }
    bail!(
        "{window} rejected: it gives no calibration (under {:.1} s of samples, or a pose that \
         is not the neutral one); pick a window of at least 0.5 s where the subject holds \
         the neutral pose, or solve without --calibrate",
        2.0 * ubk_host::calibration::SUBWINDOW_SECS
    )
}

/// How many solved frames had data for each segment.
#[derive(Default)]
struct Coverage {
    frames: usize,
    with_data: SegmentMap<usize>,
}

impl Coverage {
    fn of(frames: &[BodyFrame]) -> Self {
        let mut coverage = Self::default();
        for f in frames {
            coverage.add(f);
        }
        coverage
    }

    /// Counts one more frame.
    fn add(&mut self, frame: &BodyFrame) {
        self.frames += 1;
        for s in Segment::ALL {
            if !frame.gaps[s] {
                self.with_data[s] += 1;
            }
        }
    }

    /// The segments with no data in any frame.
    fn missing(&self) -> Vec<Segment> {
        Segment::ALL
            .into_iter()
            .filter(|s| self.with_data[*s] == 0)
            .collect()
    }

    /// Refuses missing segments unless `allow_missing`.
    fn check(&self, allow_missing: bool) -> anyhow::Result<()> {
        let missing = self.missing();
        if missing.is_empty() || allow_missing {
            return Ok(());
        }
        let names: Vec<&str> = missing.iter().map(|s| s.name()).collect();
        let why = if missing.len() == 1 {
            "its board never streamed or never identified itself"
        } else {
            "their boards never streamed or never identified themselves"
        };
        bail!(
            "no data for {} ({why}); pass --allow-missing to solve the rest",
            names.join(", ")
        )
    }

    /// One warning per missing segment (when allowed) and per segment with data in fewer
    /// than half the frames.
    fn warnings(&self, allow_missing: bool) -> Vec<String> {
        let mut out = Vec::new();
        for s in Segment::ALL {
            let n = self.with_data[s];
            if n == 0 && allow_missing {
                out.push(format!(
                    "no data for {} (its board never streamed or never identified itself); \
                     solving the rest without it",
                    s.name()
                ));
            } else if n > 0 && 2 * n < self.frames {
                out.push(format!(
                    "{} has data in only {} of {} frames ({:.0}%)",
                    s.name(),
                    n,
                    self.frames,
                    100.0 * n as f64 / self.frames as f64
                ));
            }
        }
        out
    }

    /// The segments with gaps and in how many frames, e.g. `upper_arm_l 1200, torso 3`.
    fn gap_summary(&self) -> String {
        Segment::ALL
            .into_iter()
            .filter(|s| self.with_data[*s] < self.frames)
            .map(|s| format!("{} {}", s.name(), self.frames - self.with_data[s]))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_window_must_lie_inside_the_span() {
        assert!(check_window((0.5, 2.5), (0.0, 12.4)).is_ok());
        let e = check_window((30.0, 32.0), (0.0, 12.4)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "calibration window 30.0–32.0 s lies outside the take (0.00–12.40 s)"
        );
        let e = check_window((12.0, 12.75), (0.0, 12.4)).unwrap_err();
        assert!(e.to_string().contains("12.0–12.75 s is not inside"), "{e}");
        assert!(check_window((-0.5, 1.0), (0.0, 12.4)).is_err());
        // A recording's first frame a few milliseconds after 0: `--calibrate 0,1.5` is the
        // start of the take (it was refused as "not inside the take (0.00–15.03 s)").
        assert!(check_window((0.0, 1.5), (0.004, 15.03)).is_ok());
        assert!(check_window((13.5, 15.05), (0.004, 15.03)).is_ok());
        assert!(check_window((0.0, 1.5), (0.2, 15.03)).is_err());
    }

    #[test]
    fn a_toml_error_is_one_line_with_its_line_number() {
        let text = "height_m = 1.7\nupper_arm = [1, 2\n";
        let e = toml::from_str::<ubk_core::model::file::BodyModelFile>(text).unwrap_err();
        let m = toml_message(text, &e);
        assert!(m.starts_with("line 2: "), "{m}");
        assert!(!m.contains('\n'), "{m}");
    }
}
