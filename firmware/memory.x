/* Arm MPS2 with the AN386 FPGA image (Cortex-M4), as QEMU's mps2-an386
   emulates it: code in SSRAM1 at 0, data in SSRAM2 at 0x20000000. The
   regions are cut to the budgets of a small automotive MCU: 256 KiB of
   code, 64 KiB of RAM (ci/size fails the image above 128 KiB of flash and
   16 KiB of RAM with the stack, half an NXP S32K142's). */
MEMORY
{
  FLASH : ORIGIN = 0x00000000, LENGTH = 256K
  RAM   : ORIGIN = 0x20000000, LENGTH = 64K
}
