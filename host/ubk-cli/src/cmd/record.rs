//! `ubk record`: record every frame from one or more boards to a recording (RECORDING.md),
//! optionally after a live N-pose calibration (mounts, and every board's gyro bias).

use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use ubk_core::model::{BodyModel, Segment};
use ubk_host::calibration::describe_elbow;
use ubk_host::live::{
    BoardStatus, CalibrationPlan, CalibrationState, LinkState, LiveSession, PortAssignment,
    SourceConfig,
};
use ubk_host::serial::DEFAULT_STREAMS;
use ubk_proto::Streams;
use ubk_sim::motion::MotionScript;

/// Arguments of `ubk record`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["ports", "simulate"])))]
pub struct Args {
    /// A port to read, optionally with its segment: `PATH` or `PATH=forearm_r`. Repeat per
    /// board.
    #[arg(long = "port")]
    pub ports: Vec<String>,
    /// Six virtual boards playing this motion script instead of ports: a–e (the paper's
    /// experiments, e.g. `b` or `b-arm-still`) or random-N. Their subject follows the
    /// calibration (`--calibrate`): it takes each pose asked for and makes the elbow motion.
    #[arg(long, value_name = "SCRIPT")]
    pub simulate: Option<String>,
    /// Seed of the simulator's sensor errors, mounting errors, clocks and link faults
    /// (default 1).
    #[arg(long, conflicts_with = "ports")]
    pub seed: Option<u64>,
    /// Output recording (`.ubkrec`, the format of `ubk-host/RECORDING.md`); must not exist.
    #[arg(long)]
    pub out: PathBuf,
    /// Recording length, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub secs: f64,
    /// Baud rate (USB-serial adapters; ignored by Bluetooth SPP and ptys).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Calibrate before recording: the subject holds the N-pose still for this many seconds
    /// (0.5–60). The mounts found go into the recording's header, and every board measures
    /// its gyro bias during the hold. A failed calibration is reported and the recording
    /// goes ahead uncalibrated (`ubk solve --calibrate` can calibrate it later).
    #[arg(long, value_name = "SECS")]
    pub calibrate: Option<f64>,
    /// The calibration's steps (with `--calibrate`): `n` (the N-pose), `nt` (the N-pose,
    /// then the T-pose: also each arm sensor's heading offset), optionally `+functional`
    /// (then 10 s of bending and straightening both elbows: each elbow's hinge axis), e.g.
    /// `nt+functional`. Each step starts after a 3 s countdown printed on stderr.
    #[arg(long, default_value = "n", value_name = "STEPS", value_parser = parse_steps)]
    pub calibration: CalibrationPlan,
    /// Also record the boards' raw sensor stream, so that `ubk solve --refuse` can fuse the
    /// orientations again offline (e.g. with each gyro's scale corrected). Needs about 9 kB/s
    /// per board at 200 Hz, three quarters of a 115,200-baud link.
    #[arg(long)]
    pub raw: bool,
    /// How long every port may take to deliver its first sample before the recording is
    /// abandoned, seconds.
    #[arg(long, default_value_t = 3.0, value_name = "SECS")]
    pub connect_timeout: f64,
}

/// A board silent for longer than this at the end of the take was lost, seconds.
const LOST_AT_END_SECS: f64 = 1.0;

/// How long to wait for every board to stream before calibrating, seconds.
const CONNECT_TIMEOUT_SECS: f64 = 5.0;
/// How long after the hold to wait for the calibration and the boards' answers, seconds.
const ANSWER_TIMEOUT_SECS: f64 = 3.0;

/// `--calibration`'s value.
fn parse_steps(text: &str) -> Result<CalibrationPlan, String> {
    CalibrationPlan::parse_steps(text).ok_or_else(|| {
        format!("unknown calibration steps {text:?}: use n, t or nt, optionally with +functional (e.g. nt+functional)")
    })
}

/// One line per change of step: what the subject is to do now.
fn prompt(state: &CalibrationState) -> Option<String> {
    match state {
        CalibrationState::Countdown {
            step, index, steps, ..
        } => Some(format!(
            "calibrating, step {} of {steps} ({}): {}",
            index + 1,
            step.name(),
            step.instructions()
        )),
        CalibrationState::Collecting {
            step, index, steps, ..
        } => Some(format!(
            "  step {} of {steps}: {} now",
            index + 1,
            step.name()
        )),
        _ => None,
    }
}

/// Waits until every board streams (or the timeout), then runs `plan` (its hold
/// `hold_secs`) and prints the result; returns whether the calibration succeeded.
fn calibrate(
    session: &LiveSession,
    mut plan: CalibrationPlan,
    hold_secs: f64,
) -> anyhow::Result<bool> {
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < CONNECT_TIMEOUT_SECS {
        let boards = session.boards();
        if !boards.is_empty() && boards.iter().all(|b| b.link == LinkState::Ok) {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        session.drain_frames();
    }
    plan.hold_secs = hold_secs;
    // A single N-pose keeps the old prompt and starts at once, as before.
    if plan.steps().len() == 1 {
        plan.countdown_secs = 0.0;
        eprintln!(
            "calibrating: hold the {} still for {hold_secs:.1} s",
            plan.steps().first().map_or("pose", |s| s.name())
        );
    }
    session.calibrate_plan(plan)?;
    let steps = plan.steps();
    let poses = steps
        .iter()
        .filter(|s| matches!(s, ubk_host::live::CalibrationStep::Pose(_)))
        .count() as f64;
    // Each step's countdown (at least the simulator's settling time), its hold or motion.
    let deadline = steps.len() as f64
        * plan
            .countdown_secs
            .max(ubk_host::live::SIMULATOR_SETTLE_SECS)
        + poses * hold_secs
        + if plan.functional {
            plan.functional_secs
        } else {
            0.0
        }
        + ANSWER_TIMEOUT_SECS;
    let begun = Instant::now();
    let mut last_prompt = None;
    let state = loop {
        std::thread::sleep(Duration::from_millis(50));
        session.drain_frames();
        let state = session.calibration();
        if steps.len() > 1 {
            let p = prompt(&state);
            if p.is_some() && p != last_prompt {
                if let Some(text) = &p {
                    eprintln!("{text}");
                }
                last_prompt = p;
            }
        }
        let answered = session
            .boards()
            .iter()
            .all(|b| b.gyro_bias.is_none_or(|o| o.is_final()));
        let finished = matches!(
            state,
            CalibrationState::Done(_) | CalibrationState::Failed(_)
        );
        if (finished && answered) || begun.elapsed().as_secs_f64() > deadline {
            break state;
        }
    };
    let ok = match &state {
        CalibrationState::Done(report) => {
            eprintln!(
                "calibrated: subject heading {:.1}° ({}), largest motion {:.1}°/s, largest drift {:.1}°",
                report.heading_rad.to_degrees(),
                report.heading_source(),
                report.max_motion_rad_s.to_degrees(),
                report.largest_drift_rad.to_degrees()
            );
            if let Some(f) = &report.functional {
                for side in ubk_core::model::Side::ALL {
                    eprintln!("  functional: {}", describe_elbow(side, &f[side]));
                }
            }
            for seg in Segment::ALL {
                eprintln!(
                    "  {:<12} mount corrected by {:.1}°",
                    seg.name(),
                    report.mount_correction_rad[seg].to_degrees()
                );
            }
            true
        }
        CalibrationState::Failed(why) => {
            eprintln!("calibration failed ({why}); recording without it");
            false
        }
        CalibrationState::Idle
        | CalibrationState::Countdown { .. }
        | CalibrationState::Collecting { .. } => {
            eprintln!("calibration did not finish in time; recording without it");
            false
        }
    };
    for b in session.boards() {
        let outcome = b
            .gyro_bias
            .map_or_else(|| "not asked".to_string(), |o| o.to_string());
        eprintln!("  gyro bias {}: {outcome}", b.port);
    }
    Ok(ok)
}

/// Parses `PATH[=segment]`.
pub fn parse_port(spec: &str) -> anyhow::Result<PortAssignment> {
    let (path, segment) = match spec.rsplit_once('=') {
        Some((p, s)) => {
            let seg = Segment::ALL
                .into_iter()
                .find(|x| x.name() == s)
                .ok_or_else(|| anyhow::anyhow!("unknown segment {s:?}"))?;
            (p, Some(seg))
        }
        None => (spec, None),
    };
    Ok(PortAssignment {
        path: PathBuf::from(path),
        segment,
    })
}

/// Every check that can be made before the take: the length, the output file, the ports.
fn preflight(args: &Args) -> anyhow::Result<Vec<PortAssignment>> {
    anyhow::ensure!(
        args.secs.is_finite() && args.secs > 0.0,
        "--secs must be a positive number of seconds, got {}",
        args.secs
    );
    anyhow::ensure!(
        args.connect_timeout.is_finite() && args.connect_timeout > 0.0,
        "--connect-timeout must be a positive number of seconds, got {}",
        args.connect_timeout
    );
    if let Some(hold) = args.calibrate {
        anyhow::ensure!(
            (0.5..=60.0).contains(&hold),
            "--calibrate takes 0.5–60 seconds, got {hold}"
        );
    }
    let out = &args.out;
    anyhow::ensure!(
        std::fs::symlink_metadata(out).is_err(),
        "{} exists; choose another name or remove it",
        out.display()
    );
    let dir = match out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    anyhow::ensure!(
        dir.is_dir(),
        "{}: the folder {} does not exist",
        out.display(),
        dir.display()
    );
    let ports = args
        .ports
        .iter()
        .map(|p| parse_port(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    for (i, p) in ports.iter().enumerate() {
        check_port(&p.path)?;
        anyhow::ensure!(
            !ports[..i].iter().any(|q| q.path == p.path),
            "{}: given twice",
            p.path.display()
        );
    }
    Ok(ports)
}

/// A port path must name a character device (a serial adapter, an rfcomm binding, a pty).
fn check_port(path: &std::path::Path) -> anyhow::Result<()> {
    let meta = std::fs::metadata(path).map_err(|e| {
        anyhow::anyhow!(
            "{}: {} (is the board paired and bound, e.g. `rfcomm bind`? `ubk ports` lists the serial ports)",
            path.display(),
            if e.kind() == std::io::ErrorKind::NotFound {
                "no such device".to_string()
            } else {
                e.to_string()
            }
        )
    })?;
    let kind = if meta.is_dir() {
        Some("a directory")
    } else if meta.is_file() {
        Some("a regular file")
    } else {
        None
    };
    #[cfg(unix)]
    let kind = {
        use std::os::unix::fs::FileTypeExt;
        kind.or((!meta.file_type().is_char_device()).then_some("not a character device"))
    };
    match kind {
        Some(what) => anyhow::bail!("{}: is {what}, not a serial port", path.display()),
        None => Ok(()),
    }
}

/// Waits until every port has delivered a sample; an error names the ports that did not.
fn wait_for_samples(session: &LiveSession, timeout_secs: f64) -> anyhow::Result<()> {
    let start = Instant::now();
    loop {
        session.drain_frames();
        let boards = session.boards();
        let silent: Vec<_> = boards.iter().filter(|b| b.received_samples == 0).collect();
        if !boards.is_empty() && silent.is_empty() {
            return Ok(());
        }
        if start.elapsed().as_secs_f64() > timeout_secs {
            let names: Vec<String> = silent
                .iter()
                .map(|b| match &b.error {
                    Some(e) => format!("{} ({e})", b.port),
                    None => b.port.clone(),
                })
                .collect();
            anyhow::bail!(
                "{}: no valid sample in {timeout_secs:.1} s; is the board on, in range and at this baud rate? Nothing was recorded",
                names.join(", ")
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// One board's counters, one line.
fn summary_line(b: &BoardStatus) -> String {
    format!(
        "{}: {} {:.0} Hz, lost {} samples ({:.2} %), CRC errors {}, framing errors {}, reconnects {}",
        b.port,
        b.segment.map_or("?", |s| s.name()),
        b.rate_hz,
        b.lost_samples,
        100.0 * b.packet_loss,
        b.crc_errors,
        b.framing_errors,
        b.reconnects
    )
}

/// Records for `--secs` seconds.
pub fn run(args: Args) -> anyhow::Result<()> {
    let ports = preflight(&args)?;
    let model = BodyModel::from_height(1.75).map_err(|e| anyhow::anyhow!("{e}"))?;
    let streams = if args.raw {
        DEFAULT_STREAMS | Streams::RAW
    } else {
        DEFAULT_STREAMS
    };
    let source = match &args.simulate {
        Some(name) => SourceConfig::Simulator {
            script: MotionScript::parse(name).ok_or_else(|| {
                anyhow::anyhow!(
                    "--simulate {name:?}: unknown script (a–e, e.g. b-arm-still, or random-N)"
                )
            })?,
            seed: args.seed.unwrap_or(1),
        },
        None => SourceConfig::Serial {
            ports,
            baud: args.baud,
        },
    };
    let session = LiveSession::start_with_streams(source, model, streams)?;
    wait_for_samples(&session, args.connect_timeout)?;
    if let Some(hold) = args.calibrate {
        calibrate(&session, args.calibration, hold)?;
    }
    session
        .start_recording(&args.out)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.out.display()))?;
    let bar = ProgressBar::new((args.secs * 10.0) as u64);
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {elapsed_precise} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let start = Instant::now();
    let mut frames = 0usize;
    while start.elapsed().as_secs_f64() < args.secs {
        std::thread::sleep(Duration::from_millis(100));
        frames += session.drain_frames().len();
        if let Some(error) = session.recording().and_then(|r| r.error) {
            bar.finish_and_clear();
            for b in session.boards() {
                eprintln!("{}", summary_line(&b));
            }
            anyhow::bail!("{error}");
        }
        let ok = session
            .boards()
            .iter()
            .filter(|b| b.link == ubk_host::live::LinkState::Ok)
            .count();
        bar.set_position((start.elapsed().as_secs_f64() * 10.0) as u64);
        bar.set_message(format!("{ok} boards streaming, {frames} frames"));
    }
    let status = session.stop_recording();
    bar.finish_and_clear();
    let boards = session.boards();
    for b in &boards {
        eprintln!("{}", summary_line(b));
    }
    session.stop();
    let status = status?;
    let lost: Vec<String> = boards
        .iter()
        .filter(|b| {
            b.last_seen_secs_ago
                .is_none_or(|ago| ago > LOST_AT_END_SECS)
        })
        .map(|b| match &b.error {
            Some(e) => format!("{} ({e})", b.port),
            None => b.port.clone(),
        })
        .collect();
    anyhow::ensure!(
        lost.is_empty(),
        "{}: recorded {:.1} s, but {} sent nothing at the end of the take; the recording is kept",
        args.out.display(),
        status.elapsed_secs,
        lost.join(", ")
    );
    println!(
        "recorded {:.1} s, {} bytes, {frames} frames solved live -> {}",
        status.elapsed_secs,
        status.bytes,
        args.out.display()
    );
    Ok(())
}
