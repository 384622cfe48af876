/* Semihosting requests: operation number in r0, pointer to a parameter block in r1, then
 * `bkpt 0xAB` (the M-profile trap); the host's result comes back in r0. */
#include "semihosting.h"

enum {
    SYS_OPEN = 0x01,
    SYS_CLOSE = 0x02,
    SYS_WRITE = 0x05,
    SYS_READ = 0x06,
    SYS_REMOVE = 0x0E,
    SYS_GET_CMDLINE = 0x15,
    SYS_EXIT_EXTENDED = 0x20,
    ADP_STOPPED_APPLICATION_EXIT = 0x20026,
};

static int32_t sh_call(uint32_t op, const void *block)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = block;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return (int32_t)r0;
}

static size_t length_of(const char *s)
{
    size_t n = 0;
    while (s[n] != '\0') {
        ++n;
    }
    return n;
}

int32_t sh_open(const char *path, uint32_t mode)
{
    const uint32_t block[3] = {(uint32_t)(uintptr_t)path, mode, (uint32_t)length_of(path)};
    return sh_call(SYS_OPEN, block);
}

int32_t sh_close(int32_t handle)
{
    const uint32_t block[1] = {(uint32_t)handle};
    return sh_call(SYS_CLOSE, block);
}

int32_t sh_remove(const char *path)
{
    const uint32_t block[2] = {(uint32_t)(uintptr_t)path, (uint32_t)length_of(path)};
    return sh_call(SYS_REMOVE, block);
}

int32_t sh_read(int32_t handle, void *buf, size_t len)
{
    const uint32_t block[3] = {(uint32_t)handle, (uint32_t)(uintptr_t)buf, (uint32_t)len};
    const int32_t not_read = sh_call(SYS_READ, block);
    if (not_read < 0 || (uint32_t)not_read > len) {
        return -1;
    }
    return (int32_t)(len - (uint32_t)not_read);
}

int32_t sh_write(int32_t handle, const void *buf, size_t len)
{
    const uint32_t block[3] = {(uint32_t)handle, (uint32_t)(uintptr_t)buf, (uint32_t)len};
    return sh_call(SYS_WRITE, block);
}

void sh_print(int32_t handle, const char *text)
{
    (void)sh_write(handle, text, length_of(text));
}

void sh_print_uint(int32_t handle, uint32_t value)
{
    char digits[10];
    size_t n = sizeof digits;
    do {
        digits[--n] = (char)('0' + (int)(value % 10u));
        value /= 10u;
    } while (value != 0u);
    (void)sh_write(handle, &digits[n], sizeof digits - n);
}

int32_t sh_get_cmdline(char *buf, size_t cap)
{
    uint32_t block[2] = {(uint32_t)(uintptr_t)buf, (uint32_t)cap};
    return sh_call(SYS_GET_CMDLINE, block);
}

__attribute__((noreturn)) void sh_exit(int32_t status)
{
    const uint32_t block[2] = {ADP_STOPPED_APPLICATION_EXIT, (uint32_t)status};
    (void)sh_call(SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}

int sh_args(char ***argv)
{
    static char cmdline[2048];
    static char *args[SH_MAX_ARGS + 1];
    int argc = 0;

    if (sh_get_cmdline(cmdline, sizeof cmdline) != 0) {
        sh_print(
            sh_open(":tt", SH_MODE_WRITE_BINARY),
            "FAIL: semihosting SYS_GET_CMDLINE failed (QEMU needs -semihosting-config arg=...)\n");
        sh_exit(2);
    }
    /* Arguments are separated by single spaces (QEMU joins the arg= values that way). */
    for (char *p = cmdline; *p != '\0';) {
        if (argc == SH_MAX_ARGS) {
            sh_print(sh_open(":tt", SH_MODE_WRITE_BINARY),
                     "FAIL: more than 32 arguments on the semihosting command line\n");
            sh_exit(2);
        }
        args[argc++] = p;
        while (*p != '\0' && *p != ' ') {
            ++p;
        }
        if (*p == ' ') {
            *p++ = '\0';
        }
    }
    args[argc] = 0;
    *argv = args;
    return argc;
}

/* Every semihosting image is a test: a fault ends the run with status 70 and says which, instead
 * of spinning in the default handler until the host's timeout guard fires. */
static __attribute__((noreturn)) void report_fault(const char *which)
{
    const int32_t console = sh_open(":tt", SH_MODE_WRITE_BINARY);
    sh_print(console, "FAIL: ");
    sh_print(console, which);
    sh_print(console, " on the target\n");
    sh_exit(70);
}

void HardFault_Handler(void)
{
    report_fault("HardFault");
}

void BusFault_Handler(void)
{
    report_fault("BusFault");
}

void UsageFault_Handler(void)
{
    report_fault("UsageFault");
}
