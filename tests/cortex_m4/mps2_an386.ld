/* QEMU mps2-an386 (Arm AN386, Cortex-M4F): ZBT SSRAM1, 4 MiB at 0x00000000, holds the code and is
 * where QEMU fetches the initial SP and PC; SSRAM2/3, 4 MiB at 0x20000000, is data. The harness
 * needs a larger stack and a heap for newlib's stdio buffers. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4096K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4096K
}
STACK_SIZE = 64K;
INCLUDE sections.ld
