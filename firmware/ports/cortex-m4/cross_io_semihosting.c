/* Target side of cross_io.h for QEMU mps2-an386: semihosting file I/O, the argument list from
 * -semihosting-config arg=..., the exit status through SYS_EXIT_EXTENDED. */
#include "cross_io.h"
#include "semihosting.h"

enum { MAX_ARGS = 32, CMDLINE_CAP = 2048 };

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

int32_t io_console(void)
{
    if (console < 0) {
        console = sh_open(":tt", SH_MODE_WRITE_BINARY);
    }
    return console;
}

static void print(const char *text)
{
    size_t n = 0;
    while (text[n] != '\0') {
        ++n;
    }
    (void)sh_write(io_console(), text, n);
}

/* A fault in the code under test ends the run with a distinct status instead of hanging QEMU
 * until the timeout guard fires. */
void HardFault_Handler(void)
{
    print("FAIL: HardFault on the target\n");
    sh_exit(70);
}

void UsageFault_Handler(void)
{
    print("FAIL: UsageFault on the target\n");
    sh_exit(70);
}

void BusFault_Handler(void)
{
    print("FAIL: BusFault on the target\n");
    sh_exit(70);
}

int main(void)
{
    static char cmdline[CMDLINE_CAP];
    static char *argv[MAX_ARGS + 1];
    int argc = 0;

    if (sh_get_cmdline(cmdline, sizeof cmdline) != 0) {
        print("FAIL: semihosting SYS_GET_CMDLINE failed (QEMU needs -semihosting-config arg=...)\n");
        sh_exit(2);
    }
    /* Arguments are separated by single spaces (QEMU joins the arg= values that way). */
    for (char *p = cmdline; *p != '\0';) {
        if (argc == MAX_ARGS) {
            print("FAIL: more than 32 arguments on the semihosting command line\n");
            sh_exit(2);
        }
        argv[argc++] = p;
        while (*p != '\0' && *p != ' ') {
            ++p;
        }
        if (*p == ' ') {
            *p++ = '\0';
        }
    }
    argv[argc] = 0;
    sh_exit(harness_main(argc, argv));
}
