//! `ubk calibrate-boards`: each board's own sensor calibration (magnetometer hard and soft
//! iron, accelerometer offset and scale, gyro zero rate) from a 20 s tumble, fitted on the
//! host and stored on the board (`ubk_host::board_calibration`).

use std::path::PathBuf;
use std::sync::mpsc;
use ubk_host::board_calibration::on_port::calibrate_on_port;
use ubk_host::board_calibration::tumble_run::{DEFAULT_MOTION_SECS, Phase, TumbleReport};

/// Arguments of `ubk calibrate-boards`.
#[derive(clap::Args)]
pub struct Args {
    /// A board's port. Repeat per board; the boards are calibrated at the same time (one
    /// person per board, or one after another with one port each run).
    #[arg(long = "port", required = true)]
    pub ports: Vec<PathBuf>,
    /// How long each board is turned, seconds (15–60).
    #[arg(long, default_value_t = DEFAULT_MOTION_SECS)]
    pub secs: f64,
    /// Baud rate (USB-serial adapters; ignored by Bluetooth SPP and ptys).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
}

/// What one port's thread tells the main thread.
enum Update {
    Motion {
        port: usize,
    },
    Finished {
        port: usize,
        result: Result<Box<TumbleReport>, String>,
    },
}

/// Runs the procedure on every port at once and prints each board's result; fails (exit 1)
/// if any board's calibration failed, naming the port and the reason.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(15.0..=60.0).contains(&args.secs) {
        anyhow::bail!(
            "--secs {}: give 15 to 60 seconds (20 covers every direction at a calm pace)",
            args.secs
        );
    }
    for (i, p) in args.ports.iter().enumerate() {
        if args.ports[..i].contains(p) {
            anyhow::bail!("{}: given twice; give each board's port once", p.display());
        }
    }
    println!(
        "For each board: hold it still a moment, then turn it slowly in every direction for {:.0} s \
         (upside down, on each side, nose up and down), pausing a moment with each side up, \
         away from metal and magnets. The board's LED blinks while it is being calibrated.",
        args.secs
    );
    let (tx, rx) = mpsc::channel();
    let mut handles = Vec::new();
    for (port, path) in args.ports.iter().cloned().enumerate() {
        let tx = tx.clone();
        let (baud, secs) = (args.baud, args.secs);
        handles.push(std::thread::spawn(move || {
            let mut told = false;
            let result = calibrate_on_port(&path, baud, secs, &mut |phase, _, _| {
                if !told && matches!(phase, Phase::Collecting { .. }) {
                    told = true;
                    let _ = tx.send(Update::Motion { port });
                }
            });
            let _ = tx.send(Update::Finished {
                port,
                result: result.map(Box::new),
            });
        }));
    }
    drop(tx);
    let mut failures = Vec::new();
    for update in rx {
        match update {
            Update::Motion { port } => {
                println!(
                    "{}: turn it now ({:.0} s)",
                    args.ports[port].display(),
                    args.secs
                );
            }
            Update::Finished { port, result } => {
                let path = args.ports[port].display();
                match result {
                    Ok(report) => println!("{path}: {}", summary(&report)),
                    Err(reason) => failures.push(format!("{path}: {reason}")),
                }
            }
        }
    }
    for h in handles {
        if h.join().is_err() {
            failures.push("a port's thread stopped unexpectedly".into());
        }
    }
    match failures.len() {
        0 => Ok(()),
        1 => anyhow::bail!("{}", failures[0]),
        n => anyhow::bail!("{n} boards not calibrated: {}", failures.join("; ")),
    }
}

/// One line per board: what was fitted and how well, and where it is kept.
fn summary(r: &TumbleReport) -> String {
    let q = &r.fit.mag.quality;
    let a = &r.fit.accel;
    let gyro = match (&r.fit.gyro, &r.fit.gyro_skipped) {
        (Some(g), _) => format!(
            "gyro zero {:.2} / {:.2} / {:.2} counts",
            g.zero_counts.x, g.zero_counts.y, g.zero_counts.z
        ),
        (None, Some(why)) => format!("gyro zero kept ({why})"),
        (None, None) => "gyro zero kept".into(),
    };
    format!(
        "{} calibrated: magnetometer {} of 26 directions, residual {:.2} %, field-norm spread {:.1} % -> {:.1} %; \
         accelerometer {} orientations, residual {:.2} %; {gyro}; {}",
        r.hello.name.as_str(),
        q.directions_covered,
        q.residual_pct,
        q.norm_spread_before_pct,
        q.norm_spread_after_pct,
        a.orientations,
        a.residual_pct,
        if r.volatile {
            "kept in RAM only: lost when the board powers off"
        } else {
            "stored on the board"
        }
    )
}
