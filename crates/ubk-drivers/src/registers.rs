//! Register access over I²C, shared by the I²C drivers.
//!
//! Both parts on the board's bus use the common register protocol: a write of the register
//! address then the value writes one register; a write of the register address then a
//! repeated-start read reads from it, the part advancing the address for a burst. One copy
//! of that here keeps the drivers to their registers' meaning.

use embedded_hal::i2c::I2c;

use crate::Error;

/// A device's registers: the bus and the device's 7-bit address.
#[derive(Debug)]
pub(crate) struct Registers<I2C> {
    i2c: I2C,
    address: u8,
}

impl<I2C: I2c> Registers<I2C> {
    /// The registers of the device at the 7-bit `address` on `i2c`.
    pub(crate) fn new(i2c: I2C, address: u8) -> Self {
        Self { i2c, address }
    }

    /// Gives the bus back.
    pub(crate) fn release(self) -> I2C {
        self.i2c
    }

    /// Reads one register.
    pub(crate) fn read(&mut self, reg: u8) -> Result<u8, Error<I2C::Error>> {
        let mut buf = [0u8; 1];
        self.read_burst(reg, &mut buf)?;
        Ok(buf[0])
    }

    /// Reads `buf.len()` consecutive registers from `first` in one transaction, so that
    /// multi-byte values belong to the same conversion.
    pub(crate) fn read_burst(
        &mut self,
        first: u8,
        buf: &mut [u8],
    ) -> Result<(), Error<I2C::Error>> {
        self.i2c.write_read(self.address, &[first], buf)?;
        Ok(())
    }

    /// Writes one register.
    pub(crate) fn write(&mut self, reg: u8, value: u8) -> Result<(), Error<I2C::Error>> {
        self.i2c.write(self.address, &[reg, value])?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_hal::i2c::ErrorKind;
    use embedded_hal_mock::eh1::i2c::{Mock, Transaction as T};

    // The byte sequences the ADXL345 and HMC5843 drivers each sent with their own copies
    // (a single write of address + value; a write of the address, repeated start, read).

    #[test]
    fn a_write_is_the_register_then_the_value() {
        let mut i2c = Mock::new(&[T::write(0x53, vec![0x2D, 0x08])]);
        let mut regs = Registers::new(i2c.clone(), 0x53);
        assert_eq!(regs.write(0x2D, 0x08), Ok(()));
        i2c.done();
    }

    #[test]
    fn a_read_writes_the_register_then_reads_one_byte() {
        let mut i2c = Mock::new(&[T::write_read(0x53, vec![0x00], vec![0xE5])]);
        let mut regs = Registers::new(i2c.clone(), 0x53);
        assert_eq!(regs.read(0x00), Ok(0xE5));
        i2c.done();
    }

    #[test]
    fn a_burst_is_one_transaction_from_the_first_register() {
        let mut i2c = Mock::new(&[T::write_read(0x1E, vec![0x03], vec![1, 2, 3, 4, 5, 6])]);
        let mut regs = Registers::new(i2c.clone(), 0x1E);
        let mut buf = [0u8; 6];
        assert_eq!(regs.read_burst(0x03, &mut buf), Ok(()));
        assert_eq!(buf, [1, 2, 3, 4, 5, 6]);
        i2c.done();
    }

    #[test]
    fn bus_errors_stay_bus_errors() {
        let mut i2c = Mock::new(&[
            T::write(0x1E, vec![0x02, 0x00]).with_error(ErrorKind::Other),
            T::write_read(0x1E, vec![0x09], vec![0x00]).with_error(ErrorKind::Other),
        ]);
        let mut regs = Registers::new(i2c.clone(), 0x1E);
        assert_eq!(regs.write(0x02, 0x00), Err(Error::Bus(ErrorKind::Other)));
        assert_eq!(regs.read(0x09), Err(Error::Bus(ErrorKind::Other)));
        i2c.done();
    }
}
