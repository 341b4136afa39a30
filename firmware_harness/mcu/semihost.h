/* ARM semihosting calls (bkpt 0xAB), as QEMU implements them with -semihosting. */
#ifndef LFJC_SEMIHOST_H
#define LFJC_SEMIHOST_H

#include <stddef.h>

/* Open a host file (path relative to QEMU's working directory); returns a handle or -1.
 * mode is the semihosting mode number: 1 = "rb", 5 = "wb". */
int sh_open(const char *path, int mode);
/* Whole-buffer transfers over a handle (loop over short reads/writes).
 * 0 on success, 1 at end of file before any byte, -1 on a short or failed transfer. */
int sh_read_all(int fd, void *buf, size_t len);
int sh_write_all(int fd, const void *buf, size_t len);
int sh_close(int fd);
/* Text to QEMU's semihosting console (its stderr). */
void sh_puts(const char *s);
/* End the emulation with this exit status of qemu-system-arm. */
void sh_exit(int status) __attribute__((noreturn));

#endif /* LFJC_SEMIHOST_H */
