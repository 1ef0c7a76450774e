//! The sensor calibration record ([`ubk_node::calibration_store`]) in the STM32F103C8's
//! last flash page: 1 KiB at 0x0800_FC00, which `memory.x` keeps out of the program.
//!
//! Writing erases the page (~20–40 ms, during which the CPU stalls on flash fetches: a
//! sample period or two is late and counted as an overrun, and received bytes may be lost,
//! which the host's command retry covers) and programs the record in half-words, each
//! verified by the HAL.

use stm32f1xx_hal::flash::{FlashSize, FlashWriter, Parts, SectorSize};
use ubk_node::StorageFault;
use ubk_node::calibration_store::RECORD_LEN;

/// The record page's offset from the start of flash (the last 1 KiB page of 64 KiB).
const PAGE_OFFSET: u32 = 63 * 1024;
/// Flash page size of the STM32F103C8 (medium density).
const PAGE_LEN: usize = 1024;

/// The flash controller, kept for the calibration page.
pub struct CalibrationFlash {
    flash: Parts,
}

impl CalibrationFlash {
    /// Takes the flash controller (after the clock setup used its ACR).
    pub fn new(flash: Parts) -> Self {
        Self { flash }
    }

    fn writer(&mut self) -> FlashWriter<'_> {
        self.flash.writer(SectorSize::Sz1K, FlashSize::Sz64K)
    }

    /// The record bytes as they are in flash (0xFF when erased).
    pub fn load(&mut self) -> Result<[u8; RECORD_LEN], StorageFault> {
        let writer = self.writer();
        let bytes = writer
            .read(PAGE_OFFSET, RECORD_LEN)
            .map_err(|_| StorageFault::Failed)?;
        let mut out = [0u8; RECORD_LEN];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    /// Erases the page and programs `record`.
    pub fn store(&mut self, record: &[u8; RECORD_LEN]) -> Result<(), StorageFault> {
        let mut writer = self.writer();
        writer
            .erase(PAGE_OFFSET, PAGE_LEN)
            .and_then(|()| writer.write(PAGE_OFFSET, record))
            .map_err(|_| StorageFault::Failed)
    }

    /// Erases the page.
    pub fn erase(&mut self) -> Result<(), StorageFault> {
        self.writer()
            .erase(PAGE_OFFSET, PAGE_LEN)
            .map_err(|_| StorageFault::Failed)
    }
}
