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

_Noreturn void sh_exit(int32_t status)
{
    const uint32_t block[2] = {ADP_STOPPED_APPLICATION_EXIT, (uint32_t)status};
    (void)sh_call(SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}
