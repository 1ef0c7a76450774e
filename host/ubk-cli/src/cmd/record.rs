//! `ubk record`: record every frame from one or more boards to a recording (RECORDING.md).

use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use std::time::{Duration, Instant};
use ubk_core::model::{BodyModel, Segment};
use ubk_host::live::{LiveSession, PortAssignment, SourceConfig};

/// Arguments of `ubk record`.
#[derive(clap::Args)]
pub struct Args {
    /// A port to read, optionally with its segment: `PATH` or `PATH=forearm_r`. Repeat per
    /// board.
    #[arg(long = "port", required = true)]
    pub ports: Vec<String>,
    /// Output recording (`.ubkrec`, the format of `ubk-host/RECORDING.md`); must not exist.
    #[arg(long)]
    pub out: PathBuf,
    /// Recording length, seconds.
    #[arg(long, default_value_t = 10.0)]
    pub secs: f64,
    /// Baud rate (USB-serial adapters; ignored by Bluetooth SPP and ptys).
    #[arg(long, default_value_t = 115_200)]
    pub baud: u32,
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

/// Records for `--secs` seconds.
pub fn run(args: Args) -> anyhow::Result<()> {
    let ports = args
        .ports
        .iter()
        .map(|p| parse_port(p))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let model = BodyModel::from_height(1.75).map_err(|e| anyhow::anyhow!("{e}"))?;
    let session = LiveSession::start(
        SourceConfig::Serial {
            ports,
            baud: args.baud,
        },
        model,
    )?;
    session.start_recording(&args.out)?;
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
        let ok = session
            .boards()
            .iter()
            .filter(|b| b.link == ubk_host::live::LinkState::Ok)
            .count();
        bar.set_position((start.elapsed().as_secs_f64() * 10.0) as u64);
        bar.set_message(format!("{ok} boards streaming, {frames} frames"));
    }
    let status = session.stop_recording()?;
    bar.finish_and_clear();
    for b in session.boards() {
        eprintln!(
            "{}: {} {:?}, {:.0} Hz, loss {:.2} %, CRC errors {}",
            b.port,
            b.name.as_deref().unwrap_or("?"),
            b.segment.map(|s| s.name()),
            b.rate_hz,
            100.0 * b.packet_loss,
            b.crc_errors
        );
    }
    session.stop();
    println!(
        "recorded {:.1} s, {} bytes, {frames} frames solved live -> {}",
        status.elapsed_secs,
        status.bytes,
        args.out.display()
    );
    Ok(())
}
