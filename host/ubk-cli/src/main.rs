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
    /// Solve a recording or an OpenSense `.sto` into joint angles and positions.
    Solve(cmd::solve::Args),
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
}

#[derive(Subcommand)]
enum EvalCommand {
    /// The orientation filter on BROAD trials, scored with BROAD's metric.
    Fusion(cmd::eval_fusion::Args),
    /// The paper's five experiments on the simulator, against ground truth.
    Paper(cmd::eval_paper::Args),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Ports(args) => cmd::ports::run(args),
        Command::Simulate(args) => cmd::simulate::run(args),
        Command::Record(args) => cmd::record::run(args),
        Command::Solve(args) => cmd::solve::run(args),
        Command::Bench(bench) => match bench {
            BenchCommand::Ik(args) => cmd::bench_ik::run(args),
            BenchCommand::Proto(args) => cmd::bench_proto::run(args),
            BenchCommand::Fusion(args) => cmd::bench_fusion::run(args),
            BenchCommand::Pipeline(args) => cmd::bench_pipeline::run(args),
            BenchCommand::Firmware(args) => cmd::bench_firmware::run(args),
        },
        Command::Eval(eval) => match eval {
            EvalCommand::Fusion(args) => cmd::eval_fusion::run(args),
            EvalCommand::Paper(args) => cmd::eval_paper::run(args),
        },
    }
}
