//! ubk-host: everything the host does with boards and data, without a UI.
//!
//! Serial links, board identification, clock mapping, the common timeline, calibration and
//! the IK pipeline, recordings and exports. The `ubk` CLI and the tracker are thin over it.
//!
//! The `simulator` feature (off by default; the CLI and the tracker turn it on) adds the
//! simulator as a source: `live::SourceConfig::Simulator`, `capture::Capture::from_simulation`
//! and `board_calibration::simulated`. Without it the library does not depend on ubk-sim.

pub mod board_calibration;
pub mod calibration;
pub mod capture;
pub mod clock_sync;
pub mod command_id;
pub mod confidence;
pub mod export;
pub mod gyro_bias;
pub mod imu_csv;
pub mod ingest;
pub mod live;
pub mod offline;
pub mod pipeline;
pub mod port_event;
pub mod recording;
pub mod refuse;
pub mod sample_loss;
pub mod serial;
pub mod smooth;
pub mod sto;
pub mod stream;
pub mod timeline;
