//! I²C1 bus recovery on PB6 (SCL) / PB7 (SDA): the pins are switched to open-drain GPIO for
//! [`ubk_drivers::i2c_recovery::clear_bus`], then given back to the I²C peripheral.
//!
//! The HAL's `BlockingI2c` owns the pins for its whole life, so the switch is done on the
//! port registers directly (CRL mode bits, BSRR, IDR) and the previous configuration is
//! restored bit for bit.

use core::convert::Infallible;

use embedded_hal::delay::DelayNs;
use embedded_hal::digital::{ErrorType, InputPin, OutputPin};
use stm32f1xx_hal::pac;
use ubk_drivers::i2c_recovery::{BusClear, clear_bus};

const SCL: u8 = 6;
const SDA: u8 = 7;
/// CRL nibble for a general-purpose open-drain output at 2 MHz (CNF = 01, MODE = 10).
const GPIO_OPEN_DRAIN: u32 = 0b0110;

/// One GPIOB pin driven through the port registers.
struct RawPin(u8);

fn port() -> &'static pac::gpiob::RegisterBlock {
    // SAFETY: GPIOB's register block lives at a fixed address for the whole program; the
    // accesses below are single-word register reads and writes (BSRR is write-only and
    // atomic per bit), done while the I²C peripheral is idle.
    unsafe { &*pac::GPIOB::ptr() }
}

impl ErrorType for RawPin {
    type Error = Infallible;
}

impl OutputPin for RawPin {
    fn set_low(&mut self) -> Result<(), Infallible> {
        // SAFETY: any value is valid for BSRR; bit 16 + n resets pin n only.
        port()
            .bsrr()
            .write(|w| unsafe { w.bits(1 << (16 + u32::from(self.0))) });
        Ok(())
    }
    fn set_high(&mut self) -> Result<(), Infallible> {
        // SAFETY: as above; bit n sets pin n only (released: open drain floats high).
        port()
            .bsrr()
            .write(|w| unsafe { w.bits(1 << u32::from(self.0)) });
        Ok(())
    }
}

impl InputPin for RawPin {
    fn is_high(&mut self) -> Result<bool, Infallible> {
        Ok(port().idr().read().bits() & (1 << u32::from(self.0)) != 0)
    }
    fn is_low(&mut self) -> Result<bool, Infallible> {
        self.is_high().map(|h| !h)
    }
}

/// Clocks a stuck slave free, then restores PB6/PB7 to the I²C peripheral. The caller resets
/// the peripheral afterwards.
pub fn recover(delay: &mut impl DelayNs) -> BusClear {
    let crl = port().crl().read().bits();
    let mask = (0xF << (4 * SCL)) | (0xF << (4 * SDA));
    let gpio = (GPIO_OPEN_DRAIN << (4 * SCL)) | (GPIO_OPEN_DRAIN << (4 * SDA));
    // SAFETY: only the PB6/PB7 nibbles change; the other pins keep their configuration.
    port()
        .crl()
        .write(|w| unsafe { w.bits((crl & !mask) | gpio) });
    let result = match clear_bus(&mut RawPin(SCL), &mut RawPin(SDA), delay) {
        Ok(r) => r,
        Err(never) => match never {},
    };
    // SAFETY: writes back the configuration read above.
    port().crl().write(|w| unsafe { w.bits(crl) });
    result
}
