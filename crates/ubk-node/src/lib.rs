//! ubk-node: the IMU board's application, independent of the board it runs on.
//!
//! A board (the STM32F103 blue pill, or QEMU's lm3s6965evb with replayed sensors) implements
//! [`Hardware`] and calls, from its main loop:
//!
//! * [`Node::tick`] once per sample period, from its sample timer;
//! * [`Node::receive`] for every byte that arrives on the link;
//! * [`Node::tx`] to drain queued frame bytes into its UART as the UART has room.
//!
//! Everything else (sampling, fusion, frames, commands, degradation) is here, `no_std`, without
//! heap, and tested on the host.
//!
//! | module | job |
//! |---|---|
//! | [`hardware`] | the board interface: sensors, rate, LED, clock |
//! | [`convert`] | raw counts → SI, the one conversion firmware and host share |
//! | [`calibration_store`] | the stored sensor calibration record and the storage faults |
//! | [`node`] | the state machine: streaming, commands, sensor faults and retries |
//! | [`tx_queue`] | a byte ring for outgoing frames |
//! | [`replay`] | the raw-sample file format the QEMU board replays |
#![no_std]
#![forbid(unsafe_code)]

#[cfg(test)]
#[macro_use]
extern crate std;

pub mod calibration_store;
pub mod convert;
pub mod hardware;
pub mod node;
pub mod replay;
pub mod tx_queue;

pub use calibration_store::StorageFault;
pub use hardware::{Hardware, Sensor, SensorFault};
pub use node::{Node, NodeConfig};

/// This firmware's version, sent in the hello.
pub const FIRMWARE_VERSION: ubk_proto::FirmwareVersion = ubk_proto::FirmwareVersion {
    major: 0,
    minor: 1,
    patch: 0,
};
