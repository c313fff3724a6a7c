/* QEMU mps2-an500 (Cortex-M7): ZBT SSRAM1 at 0x0 holds code, SSRAM2/3 at 0x20000000 data. The
   sizes reported by `size` are what an MCU would need; the emulated board has 4 MiB of each. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
