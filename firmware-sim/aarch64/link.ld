/* QEMU virt: RAM from 0x40000000 (-m sets its size; scripts/firmware.sh passes 1 GiB). The
   device tree QEMU writes sits at the start of RAM, so the image starts 2 MiB in. */
ENTRY(_start)
SECTIONS
{
  . = 0x40200000;
  .text : { KEEP(*(.text.boot)) *(.text .text.*) }
  .rodata : ALIGN(16) { *(.rodata .rodata.*) }
  .data : ALIGN(16) { *(.data .data.*) }
  .bss (NOLOAD) : ALIGN(16) {
    __bss_start = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(16);
    __bss_end = .;
  }
  . = ALIGN(16);
  . = . + 0x100000; /* 1 MiB stack */
  __stack_top = .;
  /DISCARD/ : { *(.ARM.exidx*) *(.eh_frame*) }
}
