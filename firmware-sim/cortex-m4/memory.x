/* QEMU mps2-an386 (hw/arm/mps2.c): ZBT SSRAM1, 4 MiB at 0x0, holds code and the model
   bundle (the board boots from its vector table at 0x0); ZBT SSRAM2&3, 4 MiB at 0x20000000,
   holds data, bss (the scratch arena, framebuffer) and the stack. The 16 MiB PSRAM at
   0x21000000 is not used. */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 4M
  RAM   : ORIGIN = 0x20000000, LENGTH = 4M
}
