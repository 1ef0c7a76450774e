//! One module per subcommand: each has its own clap `Args` and a `run`. The `bench …` and
//! `eval …` subcommands are ubk-eval's (research code, apart from the product).

pub mod calibrate_boards;
pub mod fuse;
pub mod hinge;
pub mod ports;
pub mod record;
pub mod simulate;
pub mod solve;
pub mod stream;
