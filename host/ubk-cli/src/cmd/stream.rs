//! `ubk stream`: solve live boards (or the simulator) and send every newest frame out over
//! UDP as VMC (`--vmc HOST:PORT`, for avatars) or plain OSC (`--osc HOST:PORT`, joint angles
//! by name), for `--secs` or until Ctrl-C. Prints the datagrams sent, the achieved rate and
//! the added latency; the last line is one JSON object.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};
use ubk_core::model::BodyModel;
use ubk_host::live::{CalibrationState, LiveSession, SourceConfig};
use ubk_host::stream::sender::DEFAULT_RATE_HZ;
use ubk_host::stream::{StreamConfig, StreamFormat, StreamSender, resolve_target};
use ubk_sim::motion::MotionScript;

/// Arguments of `ubk stream`.
#[derive(clap::Args)]
#[command(group(clap::ArgGroup::new("target").required(true).args(["vmc", "osc"])))]
#[command(group(clap::ArgGroup::new("source").required(true).args(["ports", "simulate"])))]
pub struct Args {
    /// Send VMC (bones for an avatar: VSeeFace, Warudo, EVMC4U…) to this receiver, e.g.
    /// 127.0.0.1:39539 (the VMC default port).
    #[arg(long, value_name = "HOST:PORT")]
    pub vmc: Option<String>,
    /// Send plain OSC (`/ubk/joint/<name> f`, clinical angles in degrees and the joint
    /// variables in radians) to this receiver.
    #[arg(long, value_name = "HOST:PORT")]
    pub osc: Option<String>,
    /// A port to read, optionally with its segment: `PATH` or `PATH=forearm_r`. Repeat per
    /// board.
    #[arg(long = "port")]
    pub ports: Vec<String>,
    /// Six virtual boards playing this motion script instead of ports: a–e (the paper's
    /// experiments, e.g. `a` or `a-forearm-raise`) or random-N.
    #[arg(long, value_name = "SCRIPT")]
    pub simulate: Option<String>,
    /// Seed of the simulator's sensor errors, clocks and link faults.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub secs: Option<f64>,
    /// Datagrams per second (1–1000).
    #[arg(long, default_value_t = DEFAULT_RATE_HZ)]
    pub rate: f64,
    /// Baud rate (USB-serial adapters; ignored by Bluetooth SPP and ptys).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
    /// Smooth the solved joints live with a fixed lag of N frames (0: the causal filter, no
    /// frame added; at most 32). Off by default. The added latency is printed.
    #[arg(long, value_name = "N")]
    pub smooth_lag: Option<usize>,
    /// How long the source may take to deliver its first solved frame, seconds.
    #[arg(long, default_value_t = 10.0, value_name = "SECS")]
    pub connect_timeout: f64,
}

/// The source, the target and the format, checked before anything starts.
struct Plan {
    source: SourceConfig,
    format: StreamFormat,
    target_text: String,
    target: std::net::SocketAddr,
}

fn plan(args: &Args) -> anyhow::Result<Plan> {
    if let Some(secs) = args.secs {
        anyhow::ensure!(
            secs.is_finite() && secs > 0.0,
            "--secs must be a positive number of seconds, got {secs}"
        );
    }
    anyhow::ensure!(
        args.rate.is_finite() && (1.0..=1000.0).contains(&args.rate),
        "--rate must be 1–1000 Hz, got {}",
        args.rate
    );
    anyhow::ensure!(
        args.connect_timeout.is_finite() && args.connect_timeout > 0.0,
        "--connect-timeout must be a positive number of seconds, got {}",
        args.connect_timeout
    );
    let (format, target_text) = match (&args.vmc, &args.osc) {
        (Some(t), None) => (StreamFormat::Vmc, t.clone()),
        (None, Some(t)) => (StreamFormat::Osc, t.clone()),
        _ => anyhow::bail!("give one of --vmc HOST:PORT or --osc HOST:PORT"),
    };
    if let Some(lag) = args.smooth_lag {
        anyhow::ensure!(
            lag <= ubk_host::smooth::live::MAX_LAG,
            "--smooth-lag must be 0–{} frames, got {lag}",
            ubk_host::smooth::live::MAX_LAG
        );
    }
    let target = resolve_target(&target_text)?;
    let source = match &args.simulate {
        Some(name) => SourceConfig::Simulator {
            script: MotionScript::parse(name).ok_or_else(|| {
                anyhow::anyhow!("unknown script {name:?} (a–e, e.g. a-forearm-raise, or random-N)")
            })?,
            seed: args.seed,
        },
        None => SourceConfig::Serial {
            ports: args
                .ports
                .iter()
                .map(|p| super::record::parse_port(p))
                .collect::<anyhow::Result<Vec<_>>>()?,
            baud: args.baud,
        },
    };
    Ok(Plan {
        source,
        format,
        target_text,
        target,
    })
}

/// What the live smoother adds, for the user.
fn smooth_lag_text(lag: usize) -> String {
    let ms = ubk_host::live::smooth_lag_latency_secs(lag) * 1e3;
    if lag == 0 {
        format!(
            "live smoother: causal filter, 0 frames added (no steady lag on a ramp; a step is within 10 % after about 6 frames, {:.0} ms)",
            6.0 * ubk_host::live::smooth_lag_latency_secs(1) * 1e3
        )
    } else {
        format!("live smoother: fixed lag of {lag} frames, adds {ms:.1} ms")
    }
}

/// Streams until `--secs` or Ctrl-C.
pub fn run(args: Args) -> anyhow::Result<()> {
    let plan = plan(&args)?;
    let interrupted = Arc::new(AtomicBool::new(false));
    let flag = interrupted.clone();
    ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed))
        .map_err(|e| anyhow::anyhow!("cannot install the Ctrl-C handler: {e}"))?;
    let model = BodyModel::default();
    let sender = StreamSender::start(StreamConfig {
        target: plan.target,
        rate_hz: args.rate,
        format: plan.format,
        model,
        body_height_m: BodyModel::DEFAULT_HEIGHT_M,
    })?;
    let session = LiveSession::start(plan.source, model)?;
    if let Some(lag) = args.smooth_lag {
        session.set_smooth_lag(Some(lag))?;
        eprintln!("{}", smooth_lag_text(lag));
    }
    // The session calls this after new frames: the loop below wakes at once instead of
    // polling, so a frame is handed to the sender as soon as it exists.
    let woken = Arc::new((Mutex::new(false), Condvar::new()));
    let w = woken.clone();
    session.set_waker(Box::new(move || {
        if let Ok(mut flag) = w.0.lock() {
            *flag = true;
            w.1.notify_one();
        }
    }));
    let what = match plan.format {
        StreamFormat::Vmc => "VMC",
        StreamFormat::Osc => "OSC",
    };
    eprintln!(
        "streaming {what} to {} at {} Hz{}",
        plan.target,
        args.rate,
        match args.secs {
            Some(s) => format!(" for {s} s"),
            None => " until Ctrl-C".to_string(),
        }
    );
    let begun = Instant::now();
    let mut first_frame: Option<Instant> = None;
    let mut frames = 0u64;
    loop {
        if interrupted.load(Ordering::Relaxed) {
            break;
        }
        if let (Some(secs), Some(first)) = (args.secs, first_frame)
            && first.elapsed().as_secs_f64() >= secs
        {
            break;
        }
        if first_frame.is_none() && begun.elapsed().as_secs_f64() > args.connect_timeout {
            let boards: Vec<String> = session
                .boards()
                .iter()
                .map(|b| match &b.error {
                    Some(e) => format!("{} ({e})", b.port),
                    None => b.port.clone(),
                })
                .collect();
            sender.stop();
            session.stop();
            anyhow::bail!(
                "{}: no frame solved in {:.1} s (is every board on, in range and streaming?); nothing was sent",
                if boards.is_empty() {
                    "the source".to_string()
                } else {
                    boards.join(", ")
                },
                args.connect_timeout
            );
        }
        {
            let (lock, cv) = &*woken;
            let mut flag = lock.lock().unwrap_or_else(|e| e.into_inner());
            if !*flag {
                flag = match cv.wait_timeout(flag, Duration::from_millis(50)) {
                    Ok((g, _)) => g,
                    Err(e) => e.into_inner().0,
                };
            }
            *flag = false;
        }
        let mut drained = session.drain_frames();
        frames += drained.len() as u64;
        if let Some(frame) = drained.pop() {
            sender.publish(frame);
            first_frame.get_or_insert_with(Instant::now);
            sender.set_calibrated(matches!(session.calibration(), CalibrationState::Done(_)));
        }
        for e in session.drain_errors() {
            eprintln!("{e}");
        }
    }
    let streamed_secs = first_frame.map_or(0.0, |f| f.elapsed().as_secs_f64());
    let stats = sender.stop();
    session.stop();
    let ms = |v: Option<f64>| v.map_or(0.0, |s| s * 1e3);
    let rate = stats.rate_hz().unwrap_or(0.0);
    println!(
        "{what} to {}: {} datagrams sent, {} failed, {frames} frames solved in {streamed_secs:.1} s; {rate:.2} Hz achieved",
        plan.target, stats.sent, stats.failed
    );
    println!(
        "added latency (frame available -> send_to returned): median {:.3} ms, p99 {:.3} ms",
        ms(stats.latency_median_secs()),
        ms(stats.latency_p99_secs())
    );
    if let Some(lag) = args.smooth_lag {
        println!("{}", smooth_lag_text(lag));
    }
    if let Some(e) = &stats.last_error {
        eprintln!("last send error: {e}");
    }
    let smooth_json = match args.smooth_lag {
        Some(lag) => format!(
            ",\"smooth_lag_frames\":{lag},\"smooth_added_latency_ms\":{:.3}",
            ubk_host::live::smooth_lag_latency_secs(lag) * 1e3
        ),
        None => String::new(),
    };
    println!(
        "{{\"format\":\"{}\",\"target\":\"{}\",\"rate_hz_requested\":{},\"datagrams_sent\":{},\"datagrams_failed\":{},\"frames_solved\":{frames},\"secs\":{streamed_secs:.3},\"rate_hz\":{rate:.3},\"latency_ms_median\":{:.4},\"latency_ms_p99\":{:.4}{smooth_json}}}",
        what.to_ascii_lowercase(),
        plan.target,
        args.rate,
        stats.sent,
        stats.failed,
        ms(stats.latency_median_secs()),
        ms(stats.latency_p99_secs())
    );
    anyhow::ensure!(
        stats.sent > 0,
        "{}: nothing was sent ({})",
        plan.target_text,
        stats
            .last_error
            .as_deref()
            .unwrap_or("no frame was solved before the stop")
    );
    Ok(())
}
