/* ARM MPS2 with the AN385 FPGA image (QEMU `mps2-an385`): Cortex-M3. Code runs from ZBT
   SSRAM1 at 0x00000000 (4 MiB); data lives in ZBT SSRAM2/3 at 0x20000000 (4 MiB), of which
   the image uses 64 KiB, the RAM of a mid-size Cortex-M3 part, so the painted stack (and the
   scan for its high-water mark) stays small. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4096K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
