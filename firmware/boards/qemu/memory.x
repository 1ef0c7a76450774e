/* TI Stellaris LM3S6965 as QEMU's lm3s6965evb emulates it: 256 KiB flash, 64 KiB SRAM. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 63K
  /* The last 1 KiB of SRAM holds the sensor calibration record (src/calibration_ram.rs).
     No section is placed there, so neither the reset handler nor QEMU's ELF loader (which
     re-loads and zero-fills the ELF's segments on every system reset) writes it: it
     survives a soft reset, and QEMU starts it as zeros (an empty store). */
  CALIBRATION_RAM : ORIGIN = 0x2000FC00, LENGTH = 1K
}

_ubk_calibration_ram = ORIGIN(CALIBRATION_RAM);
