//! `ubk`: the headless command line over ubk-host.
//!
//! Every subcommand lives in its own module under `cmd/`, with its own `Args` and `run`.

mod cmd;

use clap::{Parser, Subcommand};

/// Open inertial motion capture of the human upper body.
#[derive(Parser)]
#[command(name = "ubk", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the serial ports on this machine.
    Ports(cmd::ports::Args),
    /// Run six virtual IMU boards on pseudo-terminals and print their device paths.
    Simulate(cmd::simulate::Args),
    /// Record every frame from one or more boards to a recording file.
    Record(cmd::record::Args),
    /// Calibrate each board's own sensors (magnetometer, accelerometer, gyro zero) from a
    /// 20 s tumble and store the calibration on the board.
    CalibrateBoards(cmd::calibrate_boards::Args),
    /// Solve a recording or an OpenSense `.sto` into joint angles and positions.
    Solve(cmd::solve::Args),
    /// Stream solved frames live over UDP: VMC to an avatar app, or plain OSC joint angles.
    Stream(cmd::stream::Args),
    /// Fuse a raw IMU log (CSV, any IMU) into orientations `t_s,w,x,y,z` (world ENU).
    Fuse(cmd::fuse::Args),
    /// The axis and angle of a hinge joint from two raw IMU logs (A proximal).
    Hinge(cmd::hinge::Args),
    /// Benchmarks that print figures (last line: one JSON object).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Accuracy evaluations that print figures (last line: one JSON object).
    #[command(subcommand)]
    Eval(EvalCommand),
}

#[derive(Subcommand)]
enum BenchCommand {
    /// The paper's IK: full-body frames along a smooth trajectory.
    Ik(cmd::bench_ik::Args),
    /// The wire protocol: decoder throughput and frame sizes.
    Proto(cmd::bench_proto::Args),
    /// The orientation filter: nanoseconds per 9D update on this machine.
    Fusion(cmd::bench_fusion::Args),
    /// Six virtual boards through ptys into solved frames: latency, loss, offline rate.
    Pipeline(cmd::bench_pipeline::Args),
    /// The firmware under QEMU: Cortex-M3 instructions per fusion update, flash and RAM.
    Firmware(cmd::bench_firmware::Args),
    /// Offline solves: cost per frame (`.sto`, recording, smoother) and per-frame against
    /// smoothed accuracy on synthetic takes.
    Solve(cmd::bench_solve::Args),
}

#[derive(Subcommand)]
enum EvalCommand {
    /// The orientation filter on BROAD trials, scored with BROAD's metric.
    Fusion(cmd::eval_fusion::Args),
    /// The paper's five experiments on the simulator, against ground truth.
    Paper(cmd::eval_paper::Args),
}

/// Runs the command; any error is printed as one line, `ubk: <message>`, with exit code 1.
fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ubk: {}", one_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// An error and its causes as one line joined with ": ". A cause whose text is already in
/// the message so far is left out: an error type that shows its source in its own text
/// (thiserror's `#[error("recording: {0}")]` with `#[from]`) would otherwise say it twice.
/// A multi-line text is joined with "; ".
fn one_line(error: &anyhow::Error) -> String {
    let mut message = String::new();
    for cause in error.chain() {
        let text = cause
            .to_string()
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join("; ");
        if text.is_empty() || message.contains(&text) {
            continue;
        }
        if !message.is_empty() {
            message.push_str(": ");
        }
        message.push_str(&text);
    }
    message
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Ports(args) => cmd::ports::run(args),
        Command::Simulate(args) => cmd::simulate::run(args),
        Command::Record(args) => cmd::record::run(args),
        Command::CalibrateBoards(args) => cmd::calibrate_boards::run(args),
        Command::Solve(args) => cmd::solve::run(args),
        Command::Stream(args) => cmd::stream::run(args),
        Command::Fuse(args) => cmd::fuse::run(args),
        Command::Hinge(args) => cmd::hinge::run(args),
        Command::Bench(bench) => match bench {
            BenchCommand::Ik(args) => cmd::bench_ik::run(args),
            BenchCommand::Proto(args) => cmd::bench_proto::run(args),
            BenchCommand::Fusion(args) => cmd::bench_fusion::run(args),
            BenchCommand::Pipeline(args) => cmd::bench_pipeline::run(args),
            BenchCommand::Firmware(args) => cmd::bench_firmware::run(args),
            BenchCommand::Solve(args) => cmd::bench_solve::run(args),
        },
        Command::Eval(eval) => match eval {
            EvalCommand::Fusion(args) => cmd::eval_fusion::run(args),
            EvalCommand::Paper(args) => cmd::eval_paper::run(args),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::one_line;
    use anyhow::Context;

    /// What thiserror's `#[error("recording: {0}")]` with `#[from]` makes: its text shows
    /// its source's, and its source is that error too.
    #[derive(Debug)]
    struct Wrapper(std::io::Error);

    impl std::fmt::Display for Wrapper {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "recording: {}", self.0)
        }
    }

    impl std::error::Error for Wrapper {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }

    #[test]
    fn a_cause_repeated_by_its_wrapper_is_said_once() {
        let e = Err::<(), _>(Wrapper(std::io::Error::other("disk on fire")))
            .context("take.ubkrec")
            .unwrap_err();
        assert_eq!(one_line(&e), "take.ubkrec: recording: disk on fire");
    }

    #[test]
    fn distinct_causes_are_joined_and_lines_flattened() {
        let e = Err::<(), _>(std::io::Error::other("first\n  second"))
            .context("out.csv")
            .unwrap_err();
        assert_eq!(one_line(&e), "out.csv: first; second");
    }
}
