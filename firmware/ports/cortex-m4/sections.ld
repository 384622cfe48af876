/* Output sections shared by every image of the Cortex-M4 port. The including script defines the
 * MEMORY regions FLASH (code, read-only data, .data load image) and RAM (data, bss, stack) and
 * the symbol STACK_SIZE. Symbols exported to startup.c: _sidata, _sdata, _edata, _sbss, _ebss,
 * _sstack (lowest stack address), _estack (initial SP). */
ENTRY(Reset_Handler)

SECTIONS
{
    .text : ALIGN(512)          /* VTOR needs the table aligned to its size rounded up to 2^n */
    {
        KEEP(*(.vectors.core))
        KEEP(*(.vectors.irq))
        *(.text .text.*)
        *(.rodata .rodata.*)
        KEEP(*(.init))
        KEEP(*(.fini))
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    .init_array :
    {
        PROVIDE_HIDDEN(__preinit_array_start = .);
        KEEP(*(.preinit_array))
        PROVIDE_HIDDEN(__preinit_array_end = .);
        PROVIDE_HIDDEN(__init_array_start = .);
        KEEP(*(SORT(.init_array.*)))
        KEEP(*(.init_array))
        PROVIDE_HIDDEN(__init_array_end = .);
        PROVIDE_HIDDEN(__fini_array_start = .);
        KEEP(*(.fini_array))
        PROVIDE_HIDDEN(__fini_array_end = .);
        . = ALIGN(4);
    } > FLASH

    .data : ALIGN(4)
    {
        _sdata = .;
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT > FLASH
    _sidata = LOADADDR(.data);

    .bss (NOLOAD) : ALIGN(4)
    {
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    /* Heap (newlib's sbrk, used by the semihosting image only) grows up from `end`. */
    PROVIDE(end = _ebss);
    PROVIDE(_end = _ebss);

    .stack (NOLOAD) : ALIGN(8)
    {
        _sstack = .;
        . = . + STACK_SIZE;
        _estack = .;
    } > RAM

    ASSERT(_estack <= ORIGIN(RAM) + LENGTH(RAM), "RAM overflow: data, bss and stack do not fit")

    /DISCARD/ : { *(.ARM.attributes.discard) }
}
