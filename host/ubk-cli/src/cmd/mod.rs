//! One module per subcommand: each has its own clap `Args` and a `run`.

pub mod bench_firmware;
pub mod bench_fusion;
pub mod bench_ik;
pub mod bench_pipeline;
pub mod bench_proto;
pub mod bench_solve;
pub mod calibrate_boards;
pub mod eval_fusion;
pub mod eval_paper;
pub mod fuse;
pub mod hinge;
pub mod ports;
pub mod record;
pub mod simulate;
pub mod solve;
pub mod stream;
