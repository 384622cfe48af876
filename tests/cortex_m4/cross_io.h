/* The few I/O services the cross-test harness needs, so one harness source runs on the host
 * (POSIX files, cross_io_posix.c) and on the emulated Cortex-M4 (semihosting,
 * cross_io_semihosting.c). Each implementation also provides main(), which collects the
 * arguments and calls harness_main(). */
#ifndef CROSS_IO_H
#define CROSS_IO_H

#include <stddef.h>
#include <stdint.h>

/* Opens a file for reading (write = 0) or for writing, truncated (write = 1); -1 on failure. */
int32_t io_open(const char *path, int write);
/* Bytes read into buf (0 at end of file), or -1 on error. */
int32_t io_read(int32_t handle, void *buf, size_t len);
/* 0 when all len bytes were written. */
int32_t io_write(int32_t handle, const void *buf, size_t len);
void io_close(int32_t handle);
/* Deletes a file (a half-written output). */
void io_remove(const char *path);
/* The handle of the console (stdout on the host, ":tt" on the target). */
int32_t io_console(void);

int harness_main(int argc, char **argv);

#endif
