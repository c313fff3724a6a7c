/* STM32H743ZI: 2 MiB flash; code and data in the 128 KiB DTCM (zero wait state, not cached). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 2M
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
