/* STM32F407VG (RM0090): 1 MiB flash at 0x08000000 (aliased at 0 when booting from flash),
 * 112 KiB SRAM1 + 16 KiB SRAM2 contiguous at 0x20000000. The 64 KiB CCM RAM at 0x10000000 is
 * not used (no DMA/bxCAN access to it is needed, and one RAM region keeps the map simple). */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1024K
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
STACK_SIZE = 4K;
INCLUDE sections.ld
