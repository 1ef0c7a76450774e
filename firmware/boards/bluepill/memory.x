/* STM32F103C8 ("blue pill"): 64 KiB flash, 20 KiB SRAM. The application must fit 48 KiB of
   flash and 12 KiB of RAM (checked by firmware/scripts/ci.sh) to leave room for growth.
   The last 1 KiB page (0x0800FC00) holds the sensor calibration record
   (src/calibration_flash.rs): the program may not use it. */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 63K
  RAM   : ORIGIN = 0x20000000, LENGTH = 20K
}
