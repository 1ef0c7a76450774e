//! Drivers for the ubk IMU board, on embedded-hal 1.0.
//!
//! | module | part | bus |
//! |---|---|---|
//! | [`adxl345`] | ADXL345 accelerometer (±16 g, full resolution) | I²C |
//! | [`hmc5843`] | HMC5843 magnetometer | I²C |
//! | [`lpy5150al`] | LPY5150AL analog rate gyroscope (1× and 4× outputs) | the MCU's ADC, through [`adc::AdcChannels`] |
//! | [`fb155bc`] | FB155BC Bluetooth SPP module (AT set-up, connection state) | UART (embedded-hal-nb serial) |
//! | [`i2c_recovery`] | clocking a stuck I²C slave free | two GPIOs |
//!
//! Every sensor driver's `read` returns a measurement that carries its raw counts together
//! with the scale the part was configured for ([`adxl345::AccelCounts`] with its
//! [`adxl345::DataFormat`], [`hmc5843::MagCounts`] with its [`hmc5843::Gain`],
//! [`lpy5150al::GyroCounts`] with its zero-rate level and [`adc::AdcSpec`]), so that
//! counts cannot be converted at another scale than they were read at. The counts stay
//! available as read (the raw stream carries them); the conversions to SI go through
//! [`ubk_proto::si`], so the firmware and the host (re-fusing a raw recording) compute
//! identical bits from identical counts.
//!
//! The I²C drivers share one register-access helper (a crate-private `Registers`).
//!
//! No driver blocks forever: every wait is a bounded number of polls with a delay between
//! them, and ends in [`Error::Timeout`].
#![no_std]
#![forbid(unsafe_code)]

#[cfg(test)]
#[macro_use]
extern crate std;

pub mod adc;
pub mod adxl345;
pub mod fb155bc;
pub mod hmc5843;
pub mod i2c_recovery;
pub mod lpy5150al;

mod error;
mod registers;

pub use error::Error;
