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
//! Every driver returns raw counts (`*_raw`, `i16`) and offers a pure, `const`-scaled
//! conversion to SI units. The conversions are plain `f32` multiplications, so the firmware
//! and the host (re-fusing a raw recording) compute identical bits from identical counts.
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

pub use error::Error;

/// Standard gravity in m/s², the factor between the ADXL345's mg and SI.
pub const STANDARD_GRAVITY_M_S2: f32 = 9.806_65;
