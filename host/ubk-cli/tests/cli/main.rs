//! The command line's integration tests that need no real-time boards, one module per file (one
//! test executable: each one links ubk-host, the simulator and the evaluator again). The
//! real-time ones (faults, record_calibration, calibrate_boards) stay executables of their own:
//! the test command runs them side by side, apart from CPU-heavy work.

#[path = "../support/mod.rs"]
mod support;

mod calibration_sto;
mod functional_recording;
mod hinge;
mod record_chain;
mod solve_errors;
mod solve_smooth;
mod stream;
