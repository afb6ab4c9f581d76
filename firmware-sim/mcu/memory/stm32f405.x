/* STM32F405RG (QEMU `netduinoplus2`): 1 MiB flash at 0x08000000 (aliased at 0 at boot),
   128 KiB SRAM (SRAM1 112 KiB + SRAM2 16 KiB, contiguous) at 0x20000000. The stack grows
   down from the end of RAM to `_stack_end`, just above .bss (cortex-m-rt's default). */
MEMORY
{
  FLASH : ORIGIN = 0x08000000, LENGTH = 1024K
  RAM   : ORIGIN = 0x20000000, LENGTH = 128K
}
