//! `ubk`: the headless command line over ubk-host.
//!
//! Every subcommand lives in its own module under `cmd/`, with its own `Args` and `run`; the
//! `bench` and `eval` ones in ubk-eval's modules of the same names.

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
    Ik(ubk_eval::bench_ik::Args),
    /// The wire protocol: decoder throughput and frame sizes.
    Proto(ubk_eval::bench_proto::Args),
    /// The orientation filter: nanoseconds per 9D update on this machine.
    Fusion(ubk_eval::bench_fusion::Args),
    /// Six virtual boards through ptys into solved frames: latency, loss, offline rate.
    Pipeline(ubk_eval::bench_pipeline::Args),
    /// The firmware under QEMU: Cortex-M3 instructions per fusion update, flash and RAM.
    Firmware(ubk_eval::bench_firmware::Args),
    /// Offline solves: cost per frame (`.sto`, recording, smoother) and per-frame against
    /// smoothed accuracy on synthetic takes.
    Solve(ubk_eval::bench_solve::Args),
}

#[derive(Subcommand)]
enum EvalCommand {
    /// The orientation filter on BROAD trials, scored with BROAD's metric.
    Fusion(ubk_eval::eval_fusion::Args),
    /// The paper's five experiments on the simulator, against ground truth.
    Paper(ubk_eval::eval_paper::Args),
}

/// Runs the command; any error is printed as one line, `ubk: <message>`, with exit code 1
/// (a usage error: exit code 2, clap's).
fn main() -> std::process::ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return usage_error(e),
    };
    match run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("ubk: {}", one_line(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// What clap says about the command line. Help and the version are printed as clap prints
/// them; a usage error becomes one line: what is wrong, the usage line, and where to read
/// more (clap's own text spans five to eight lines with blank ones between).
fn usage_error(e: clap::Error) -> std::process::ExitCode {
    use clap::error::ErrorKind;
    if matches!(
        e.kind(),
        ErrorKind::DisplayHelp
            | ErrorKind::DisplayVersion
            | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand
    ) {
        // Prints to stdout (help, version) or stderr and exits with clap's code.
        e.exit();
    }
    eprintln!("ubk: {}", usage_line(&e.render().to_string()));
    std::process::ExitCode::from(2)
}

/// clap's rendered error as one line: its first paragraph (the error, with any list of
/// arguments it names) without the `error: ` prefix, then `usage: …` and the help hint.
fn usage_line(rendered: &str) -> String {
    let mut what = Vec::new();
    let mut usage = None;
    let mut in_first_paragraph = true;
    for line in rendered.lines().map(str::trim) {
        if let Some(u) = line.strip_prefix("Usage: ") {
            usage = Some(u.to_string());
        } else if line.is_empty() {
            in_first_paragraph = false;
        } else if in_first_paragraph {
            what.push(line.strip_prefix("error: ").unwrap_or(line));
        }
    }
    let mut text = what.join(" ");
    if let Some(u) = usage {
        let command: Vec<&str> = u
            .split_whitespace()
            .take_while(|w| !w.starts_with(['-', '<', '[']))
            .collect();
        text.push_str(&format!("; usage: {u}; see `{} --help`", command.join(" ")));
    }
    text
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
            BenchCommand::Ik(args) => ubk_eval::bench_ik::run(args),
            BenchCommand::Proto(args) => ubk_eval::bench_proto::run(args),
            BenchCommand::Fusion(args) => ubk_eval::bench_fusion::run(args),
            BenchCommand::Pipeline(args) => ubk_eval::bench_pipeline::run(args),
            BenchCommand::Firmware(args) => ubk_eval::bench_firmware::run(args),
            BenchCommand::Solve(args) => ubk_eval::bench_solve::run(args),
        },
        Command::Eval(eval) => match eval {
            EvalCommand::Fusion(args) => ubk_eval::eval_fusion::run(args),
            EvalCommand::Paper(args) => ubk_eval::eval_paper::run(args),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::{one_line, usage_line};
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
    fn a_usage_error_is_one_line_with_the_usage_and_where_to_read_more() {
        let rendered = "error: the following required arguments were not provided:\n  --out <OUT>\n  <INPUT>\n\nUsage: ubk solve --out <OUT> <INPUT>\n\nFor more information, try '--help'.\n";
        assert_eq!(
            usage_line(rendered),
            "the following required arguments were not provided: --out <OUT> <INPUT>; \
             usage: ubk solve --out <OUT> <INPUT>; see `ubk solve --help`"
        );
        let tip = "error: unexpected argument '--bogus' found\n\n  tip: to pass '--bogus' as a value, use '-- --bogus'\n\nUsage: ubk solve --out <OUT> <INPUT>\n\nFor more information, try '--help'.\n";
        assert_eq!(
            usage_line(tip),
            "unexpected argument '--bogus' found; usage: ubk solve --out <OUT> <INPUT>; \
             see `ubk solve --help`"
        );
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
