/* ARM semihosting: r0 = operation, r1 = pointer to its argument block, result in r0. */
#include "semihost.h"

#include <stdint.h>

enum {
    SYS_OPEN = 0x01,
    SYS_CLOSE = 0x02,
    SYS_WRITE0 = 0x04,
    SYS_WRITE = 0x05,
    SYS_READ = 0x06,
    SYS_EXIT_EXTENDED = 0x20
};

#define ADP_STOPPED_APPLICATION_EXIT 0x20026u

static int semihost(int op, const void *args)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = args;
    /* "memory": the host reads and writes the argument block and the buffers behind it. */
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static size_t cstrlen(const char *s)
{
    size_t n = 0;
    while (s[n] != '\0') ++n;
    return n;
}

int sh_open(const char *path, int mode)
{
    const uintptr_t args[3] = { (uintptr_t)path, (uintptr_t)mode, (uintptr_t)cstrlen(path) };
    return semihost(SYS_OPEN, args);
}

int sh_close(int fd)
{
    const uintptr_t args[1] = { (uintptr_t)fd };
    return semihost(SYS_CLOSE, args);
}

/* SYS_READ / SYS_WRITE return the number of bytes NOT transferred; a pipe may deliver a
 * frame in pieces, hence the loops. */
int sh_read_all(int fd, void *buf, size_t len)
{
    uint8_t *p = buf;
    size_t done = 0;
    while (done < len) {
        const uintptr_t args[3] = { (uintptr_t)fd, (uintptr_t)(p + done), (uintptr_t)(len - done) };
        int left = semihost(SYS_READ, args);
        size_t got;
        if (left < 0 || (size_t)left > len - done) return -1;
        got = (len - done) - (size_t)left;
        if (got == 0) return done == 0 ? 1 : -1;
        done += got;
    }
    return 0;
}

int sh_write_all(int fd, const void *buf, size_t len)
{
    const uint8_t *p = buf;
    size_t done = 0;
    while (done < len) {
        const uintptr_t args[3] = { (uintptr_t)fd, (uintptr_t)(p + done), (uintptr_t)(len - done) };
        int left = semihost(SYS_WRITE, args);
        size_t put;
        if (left < 0 || (size_t)left > len - done) return -1;
        put = (len - done) - (size_t)left;
        if (put == 0) return -1;
        done += put;
    }
    return 0;
}

void sh_puts(const char *s)
{
    semihost(SYS_WRITE0, s);
}

void sh_exit(int status)
{
    const uintptr_t args[2] = { ADP_STOPPED_APPLICATION_EXIT, (uintptr_t)status };
    semihost(SYS_EXIT_EXTENDED, args);
    for (;;) {
    }
}
