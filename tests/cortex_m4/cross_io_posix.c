/* Host side of cross_io.h: plain POSIX file descriptors. */
#define _POSIX_C_SOURCE 200809L
#include <fcntl.h>
#include <unistd.h>

#include "cross_io.h"

int32_t io_open(const char *path, int write)
{
    return write ? open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644) : open(path, O_RDONLY);
}

int32_t io_read(int32_t handle, void *buf, size_t len)
{
    return (int32_t)read(handle, buf, len);
}

int32_t io_write(int32_t handle, const void *buf, size_t len)
{
    const char *p = buf;
    while (len > 0u) {
        const ssize_t n = write(handle, p, len);
        if (n <= 0) {
            return -1;
        }
        p += n;
        len -= (size_t)n;
    }
    return 0;
}

void io_close(int32_t handle)
{
    (void)close(handle);
}

void io_remove(const char *path)
{
    (void)unlink(path);
}

int32_t io_console(void)
{
    return STDOUT_FILENO;
}

int main(int argc, char **argv)
{
    return harness_main(argc, argv);
}
