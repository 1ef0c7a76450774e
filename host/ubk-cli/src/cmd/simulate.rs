//! `ubk simulate`: six virtual boards on pseudo-terminals.

use std::path::PathBuf;
use std::time::{Duration, Instant};
use ubk_sim::link::LinkFaultConfig;
use ubk_sim::motion::MotionScript;
use ubk_sim::rig::{PtyRig, RigConfig};

/// Arguments of `ubk simulate`.
#[derive(clap::Args)]
pub struct Args {
    /// Motion script: a, b, c, d, e (the paper's experiments) or random-N.
    #[arg(long, default_value = "a")]
    pub script: String,
    /// Seed of the sensor errors, clocks and link faults.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Directory for the stable port links board0…board5 (default: a temp dir).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Stop after this many seconds (default: run until interrupted).
    #[arg(long)]
    pub secs: Option<f64>,
    /// A perfect link (no loss, corruption or delay) instead of a Bluetooth-like one.
    #[arg(long)]
    pub perfect_link: bool,
    /// Stream without waiting for the host's StartStreaming command.
    #[arg(long)]
    pub autostart: bool,
    /// Boards with their raw sensor errors (magnetometer hard and soft iron, accelerometer
    /// offsets and scale, gyro zero rate), as they leave the bench before anyone ran
    /// `ubk calibrate-boards` on them; the default boards carry only the small residuals of
    /// a calibrated board.
    #[arg(long)]
    pub uncalibrated_boards: bool,
}

/// Runs the boards and prints their device paths.
pub fn run(args: Args) -> anyhow::Result<()> {
    let script = MotionScript::parse(&args.script)
        .ok_or_else(|| anyhow::anyhow!("unknown script {:?} (a–e or random-N)", args.script))?;
    let mut config = RigConfig::realistic(script, args.seed);
    config.autostart = args.autostart;
    if args.uncalibrated_boards {
        config.errors = ubk_sim::sensors::ErrorLevel::Uncalibrated;
    }
    if args.perfect_link {
        config.link = LinkFaultConfig::PERFECT;
    }
    let dir = args
        .dir
        .unwrap_or_else(|| std::env::temp_dir().join(format!("ubk-sim-{}", std::process::id())));
    let rig = PtyRig::spawn(config, &dir)?;
    eprintln!(
        "six virtual boards ({}), one per segment; open these ports:",
        script.name()
    );
    for (path, segment) in rig.paths().iter().zip(ubk_core::model::Segment::ALL) {
        println!("{}\t{}", path.display(), segment.name());
    }
    eprintln!(
        "e.g. ubk record {} --out session.ubkrec --secs 20",
        rig.paths()
            .iter()
            .map(|p| format!("--port {}", p.display()))
            .collect::<Vec<_>>()
            .join(" ")
    );
    let start = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(100));
        if args
            .secs
            .is_some_and(|s| start.elapsed().as_secs_f64() >= s)
        {
            break;
        }
    }
    rig.stop();
    Ok(())
}
