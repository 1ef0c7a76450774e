//! The host's integration tests on the simulator that need no real-time pacing, one module per
//! file (one test executable). live_calibration stays its own (the test command runs it with
//! the other real-time tests); board_calibration_tumble needs no simulator feature.

mod reboot;
mod replay_end;
mod stream;
