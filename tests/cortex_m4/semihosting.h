/* Arm semihosting calls (Arm "Semihosting for AArch32 and AArch64", v3): the debugger or QEMU
 * (-semihosting-config enable=on,target=native) carries out host file I/O for the target. */
#ifndef SEMIHOSTING_H
#define SEMIHOSTING_H

#include <stddef.h>
#include <stdint.h>

enum { SH_MODE_READ_BINARY = 1, SH_MODE_WRITE_BINARY = 5 };

/* Opens a host file (":tt" is the console). Returns a handle, or -1. */
int32_t sh_open(const char *path, uint32_t mode);
int32_t sh_close(int32_t handle);
/* Deletes a host file; 0 on success. */
int32_t sh_remove(const char *path);
/* Returns the number of bytes read (0 at end of file), or -1 on error. */
int32_t sh_read(int32_t handle, void *buf, size_t len);
/* Returns 0 when all bytes were written. */
int32_t sh_write(int32_t handle, const void *buf, size_t len);
/* Writes a NUL-terminated text / an unsigned decimal number (console messages). */
void sh_print(int32_t handle, const char *text);
void sh_print_uint(int32_t handle, uint32_t value);
/* Copies the command line (-semihosting-config arg=...) into buf, NUL terminated; 0 on success. */
int32_t sh_get_cmdline(char *buf, size_t cap);
/* The command line split into at most SH_MAX_ARGS arguments (NULL-terminated *argv, static
 * storage); returns argc. Exits with status 2 and a message when it cannot be read or is too
 * long. */
#define SH_MAX_ARGS 32
int sh_args(char ***argv);
/* Ends the emulation with the given exit status (SYS_EXIT_EXTENDED). */
__attribute__((noreturn)) void sh_exit(int32_t status);

/* Linking semihosting.c also replaces startup.c's weak fault handlers: a HardFault, BusFault or
 * UsageFault prints "FAIL: <fault> on the target" and exits with status 70. */
void HardFault_Handler(void);
void BusFault_Handler(void);
void UsageFault_Handler(void);

#endif
