/* Target side of cross_io.h for QEMU mps2-an386: semihosting file I/O, the argument list from
 * -semihosting-config arg=..., the exit status through SYS_EXIT_EXTENDED. */
#include "cross_io.h"
#include "semihosting.h"

/* Stack bounds from the linker script; the free part is painted so the run's deepest use can be
 * read back at the end (the harness frames included, so an upper bound for the core's). */
extern uint32_t _sstack, _estack;
#define STACK_PAINT        0x5AC3A55Au
#define STACK_MARGIN_WORDS 16u

static int32_t console = -1;

int32_t io_open(const char *path, int write)
{
    return sh_open(path, write ? SH_MODE_WRITE_BINARY : SH_MODE_READ_BINARY);
}

int32_t io_read(int32_t handle, void *buf, size_t len)
{
    return sh_read(handle, buf, len);
}

int32_t io_write(int32_t handle, const void *buf, size_t len)
{
    return sh_write(handle, buf, len);
}

void io_close(int32_t handle)
{
    (void)sh_close(handle);
}

void io_remove(const char *path)
{
    (void)sh_remove(path);
}

int32_t io_console(void)
{
    if (console < 0) {
        console = sh_open(":tt", SH_MODE_WRITE_BINARY);
    }
    return console;
}

static void print(const char *text)
{
    sh_print(io_console(), text);
}

static void paint_free_stack(void)
{
    uint32_t *sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (uint32_t *p = &_sstack; p < sp - STACK_MARGIN_WORDS; ++p) {
        *p = STACK_PAINT;
    }
}

static uint32_t stack_high_water_bytes(void)
{
    const uint32_t *p = &_sstack;
    while (p < &_estack && *p == STACK_PAINT) {
        ++p;
    }
    return (uint32_t)((uintptr_t)&_estack - (uintptr_t)p);
}

int main(void)
{
    char **argv;
    const int argc = sh_args(&argv);
    paint_free_stack();
    const int status = harness_main(argc, argv);
    print("stack high-water ");
    sh_print_uint(io_console(), stack_high_water_bytes());
    print(" bytes\n");
    sh_exit(status);
}
