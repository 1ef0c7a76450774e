//! The QEMU board's calibration store ([`ubk_node::calibration_store`]): a record in the
//! last 1 KiB of SRAM, outside every section (see `memory.x`), so it survives a soft reset
//! (the `Reboot` command's SYSRESETREQ) like the blue pill's flash page survives a power
//! cycle. QEMU starts it as zeros, which the node reads as an empty store.

use core::ptr::{addr_of, addr_of_mut, read_volatile, write_volatile};

use ubk_node::StorageFault;
use ubk_node::calibration_store::RECORD_LEN;

unsafe extern "C" {
    /// The start of the reserved RAM (`memory.x`), 1 KiB, 4-byte aligned.
    static mut _ubk_calibration_ram: [u8; RECORD_LEN];
}

/// The record as it is in the reserved RAM.
pub fn load() -> Result<[u8; RECORD_LEN], StorageFault> {
    // SAFETY: the symbol is the start of 1 KiB of RAM that nothing else uses (memory.x);
    // volatile, because its contents come from before the reset, not from this program.
    Ok(unsafe { read_volatile(addr_of!(_ubk_calibration_ram)) })
}

/// Replaces the record.
pub fn store(record: &[u8; RECORD_LEN]) -> Result<(), StorageFault> {
    // SAFETY: as in `load`; the board is single-threaded and no interrupt touches it.
    unsafe { write_volatile(addr_of_mut!(_ubk_calibration_ram), *record) };
    Ok(())
}

/// Clears the record (all zeros: an empty store).
pub fn erase() -> Result<(), StorageFault> {
    store(&[0; RECORD_LEN])
}
