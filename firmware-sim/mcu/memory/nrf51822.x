/* nRF51822 (BBC micro:bit; QEMU `microbit`): Cortex-M0, 256 KiB flash at 0x00000000,
   16 KiB RAM at 0x20000000. The stack grows down from the end of RAM to `_stack_end`, just
   above .bss (cortex-m-rt's default). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 16K
}
