/* Coverage-guided fuzzing of the harness's flat-file parsers and the STM32F4 host-link
 * decoder (fuzz_driver.c: the engine; fuzz_<target>.c: one target each).
 *
 * A target defines fuzz_this and fuzz_one(). The engine calls fuzz_one once per input with
 * the coverage of the parser sources (compiled with -fsanitize-coverage=trace-pc) recorded,
 * and keeps the inputs that reach new edges. A sanitizer report, a signal, a timeout, a
 * leaked file descriptor or a failed property (fuzz_fail) ends the run with exit 1 and the
 * input written to the output directory. */
#ifndef LFJC_FUZZ_H
#define LFJC_FUZZ_H

#include <stddef.h>
#include <stdint.h>

typedef struct {
    const char *name;            /* "scenario", "gains", ... */
    const char *const *dict;     /* tokens of the format, NULL-terminated */
    size_t max_len;              /* longest input the engine builds */
} fuzz_target;

extern const fuzz_target fuzz_this;

/* Once, before the first input (0, or -1 to give up). */
int fuzz_setup(void);
/* One input. A property the parser breaks: fuzz_fail (does not return). */
void fuzz_one(const uint8_t *data, size_t size);

/* The input as a file (tmpfs when there is one): its path, rewritten by every call. */
const char *fuzz_input_path(const uint8_t *data, size_t size);

#if defined(__GNUC__)
__attribute__((noreturn, format(printf, 1, 2)))
#endif
void fuzz_fail(const char *fmt, ...);

/* Checks shared by the targets: fuzz_fail unless err is a NUL-terminated line (within
 * errlen, no '\n' or '\r') that starts with prefix. */
void fuzz_check_error(const char *err, size_t errlen, const char *prefix);

#endif /* LFJC_FUZZ_H */
