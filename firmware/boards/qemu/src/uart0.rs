//! UART0 of the LM3S6965 (a PL011 as QEMU's lm3s6965evb models it), polled.

use core::ptr::{read_volatile, write_volatile};

const BASE: usize = 0x4000_C000;
const DR: *mut u32 = BASE as *mut u32;
const FR: *const u32 = (BASE + 0x018) as *const u32;
/// Receive FIFO empty.
const FR_RXFE: u32 = 1 << 4;
/// Transmit FIFO full.
const FR_TXFF: u32 = 1 << 5;

/// The UART0 peripheral (QEMU needs no clock or pin set-up for it).
pub struct Uart0(());

impl Uart0 {
    /// Takes UART0. Call once.
    pub fn take() -> Self {
        Uart0(())
    }

    /// Queues `b` if the transmit FIFO has room.
    pub fn try_write(&mut self, b: u8) -> bool {
        // SAFETY: FR and DR are UART0's flag and data registers; reads and writes of
        // them have no effect beyond the UART.
        unsafe {
            if read_volatile(FR) & FR_TXFF != 0 {
                return false;
            }
            write_volatile(DR, u32::from(b));
        }
        true
    }

    /// A received byte, if one waits.
    pub fn try_read(&mut self) -> Option<u8> {
        // SAFETY: as in `try_write`.
        unsafe {
            if read_volatile(FR) & FR_RXFE != 0 {
                return None;
            }
            Some((read_volatile(DR) & 0xFF) as u8)
        }
    }
}
