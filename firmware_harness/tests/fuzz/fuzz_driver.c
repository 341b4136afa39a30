/* The fuzzing engine (fuzz.h): edge coverage from -fsanitize-coverage=trace-pc, an
 * in-memory corpus of the inputs that reached new edges, stacked mutations; deterministic
 * for a given -seed (the inputs are the same sequence, a time budget only decides how far
 * along it a run gets; -runs N repeats a run exactly).
 *
 *   fuzz_<target> [options] [SEED_FILE_OR_DIR ...]
 *     -seed N        mutation seed (default: from the target's name)
 *     -runs N        stop after N mutated inputs (0: no limit)
 *     -max_time S    stop after S seconds (0: no limit; default 10)
 *     -timeout S     an input that runs S seconds is a hang (default 5)
 *     -max_len N     longest input (default: the target's)
 *     -out DIR       where a failing input is written (default .)
 *     -corpus_out D  write the final corpus into D (a directory that exists)
 *     -reproduce     run each file given once, no mutation (0: all passed)
 *
 * Last line on stdout: "DONE target=T runs=N seconds=S seeds=K seed_edges=E0 edges=E
 * seed_features=F0 features=F corpus=C" (edges: hashed edges reached; features: edges times
 * hit-count buckets). Exit 0; 1 on a failure, after "FAILING INPUT: PATH" on stderr; 2 on a
 * usage or setup error.
 *
 * This file is not coverage-instrumented (only the parser sources are), so the edges are
 * the parsers' own. */
#define _POSIX_C_SOURCE 200809L
#include "fuzz.h"

#include <dirent.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#define NO_SAN __attribute__((no_sanitize_address, no_sanitize("undefined"), no_instrument_function))

/* ---- sanitizer runtime ---------------------------------------------------------------- */
void __sanitizer_set_death_callback(void (*callback)(void));

const char *__asan_default_options(void);
const char *__asan_default_options(void)
{
    return "detect_leaks=1:handle_abort=1:handle_sigill=1:handle_sigfpe=1:handle_sigbus=1:"
           "strict_string_checks=1:detect_stack_use_after_return=1:check_initialization_order=1";
}

const char *__ubsan_default_options(void);
const char *__ubsan_default_options(void) { return "print_stacktrace=1:halt_on_error=1"; }

/* ---- coverage: AFL-style hashed edges with bucketed hit counts ------------------------- */
#define MAP_BITS 16
#define MAP_SIZE (1u << MAP_BITS)
static uint64_t cov_words[MAP_SIZE / 8];   /* hit counts of the current input, per edge */
#define cov ((uint8_t *)cov_words)
static uint8_t seen[MAP_SIZE];            /* hit-count buckets any input reached, per edge */
static uint32_t prev_loc;
static uint8_t bucket_of[256];
extern char __executable_start;           /* the linker's: stable edge ids under ASLR */

void __sanitizer_cov_trace_pc(void);
NO_SAN void __sanitizer_cov_trace_pc(void)
{
    uint64_t x = (uint64_t)((uintptr_t)__builtin_return_address(0) - (uintptr_t)&__executable_start);
    uint32_t cur, e;
    x ^= x >> 33;
    x *= 0xff51afd7ed558ccdull;
    x ^= x >> 33;
    cur = (uint32_t)x & (MAP_SIZE - 1u);
    e = (cur ^ prev_loc) & (MAP_SIZE - 1u);
    if (cov[e] != 255u)
        cov[e]++;
    prev_loc = cur >> 1;
}

static void init_buckets(void)
{
    int i;
    for (i = 0; i < 256; i++)
        bucket_of[i] = i == 0 ? 0 : i == 1 ? 1 : i == 2 ? 2 : i == 3 ? 4 : i < 8 ? 8 : i < 16 ? 16
                     : i < 32 ? 32 : i < 128 ? 64 : 128;
}

/* Folds the current input's hits into seen[]; 1 if it reached a new edge or bucket. */
static int merge_coverage(void)
{
    size_t w, i;
    int fresh = 0;
    for (w = 0; w < MAP_SIZE / 8; w++) {
        if (cov_words[w] == 0)
            continue;
        for (i = w * 8; i < w * 8 + 8; i++) {
            const uint8_t b = bucket_of[cov[i]];
            if (b & (uint8_t)~seen[i]) {
                seen[i] |= b;
                fresh = 1;
            }
        }
    }
    return fresh;
}

static void coverage_counts(size_t *edges, size_t *features)
{
    size_t i, e = 0, f = 0;
    for (i = 0; i < MAP_SIZE; i++) {
        unsigned b = seen[i];
        e += b != 0;
        for (; b; b &= b - 1u)
            f++;
    }
    *edges = e;
    *features = f;
}

/* ---- the run's state (also read by the signal and death handlers) --------------------- */
static const uint8_t *cur_data;
static size_t cur_len;
static volatile sig_atomic_t in_input;
static volatile unsigned long n_exec;
static char out_dir[PATH_MAX] = ".";
static char scratch[PATH_MAX];
static int scratch_fd = -1;
static int fd_probe = -1;          /* the lowest free descriptor between inputs */
static unsigned timeout_s = 5;

/* Async-signal-safe string assembly (the death callback may run in a signal handler). */
static size_t put_str(char *dst, size_t at, size_t cap, const char *s)
{
    while (*s && at + 1 < cap)
        dst[at++] = *s++;
    dst[at] = '\0';
    return at;
}

static void say(const char *s) { (void)!write(2, s, strlen(s)); }

/* Writes the current input to out_dir/<kind>-<target>-<fnv1a>, prints where. */
static void save_input(const char *kind)
{
    static const char hex[] = "0123456789abcdef";
    char path[PATH_MAX + 128], h[17];
    uint64_t x = 0xcbf29ce484222325ull;
    size_t i, at = 0;
    int fd;
    for (i = 0; i < cur_len; i++)
        x = (x ^ cur_data[i]) * 0x100000001b3ull;
    for (i = 0; i < 16; i++)
        h[i] = hex[(x >> (60 - 4 * i)) & 15u];
    h[16] = '\0';
    at = put_str(path, at, sizeof path, out_dir);
    at = put_str(path, at, sizeof path, "/");
    at = put_str(path, at, sizeof path, kind);
    at = put_str(path, at, sizeof path, "-");
    at = put_str(path, at, sizeof path, fuzz_this.name);
    at = put_str(path, at, sizeof path, "-");
    (void)put_str(path, at, sizeof path, h);
    fd = open(path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
        size_t done = 0;
        while (done < cur_len) {
            ssize_t n = write(fd, cur_data + done, cur_len - done);
            if (n <= 0)
                break;
            done += (size_t)n;
        }
        close(fd);
        say("FAILING INPUT: ");
        say(path);
        say("\n");
    } else {
        say("fuzz: cannot write the failing input to ");
        say(path);
        say("\n");
    }
    if (scratch[0])
        unlink(scratch);
}

static void on_death(void)
{
    if (cur_data != NULL || in_input)
        save_input("crash");
}

static void on_alarm(int sig)
{
    static unsigned long last;
    static unsigned stalled;
    (void)sig;
    if (!in_input || n_exec != last) {
        last = n_exec;
        stalled = 0;
        return;
    }
    if (++stalled >= timeout_s) {
        say("fuzz: an input has run for more than the timeout (a hang)\n");
        save_input("timeout");
        _exit(1);
    }
}

void fuzz_fail(const char *fmt, ...)
{
    va_list ap;
    fprintf(stderr, "fuzz_%s: property failed: ", fuzz_this.name);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    fflush(stderr);
    save_input("fail");
    _exit(1);
}

void fuzz_check_error(const char *err, size_t errlen, const char *prefix)
{
    const char *nul = memchr(err, '\0', errlen);
    if (nul == NULL)
        fuzz_fail("error message not NUL-terminated within %zu bytes", errlen);
    if (strncmp(err, prefix, strlen(prefix)) != 0)
        fuzz_fail("error message '%.200s' does not start with '%s'", err, prefix);
    if (strpbrk(err, "\r\n") != NULL)
        fuzz_fail("error message is not one line: '%.200s'", err);
}

const char *fuzz_input_path(const uint8_t *data, size_t size)
{
    size_t done = 0;
    while (done < size) {
        ssize_t n = pwrite(scratch_fd, data + done, size - done, (off_t)done);
        if (n <= 0) {
            perror("fuzz: writing the input file");
            exit(2);
        }
        done += (size_t)n;
    }
    if (ftruncate(scratch_fd, (off_t)size) != 0) {
        perror("fuzz: truncating the input file");
        exit(2);
    }
    return scratch;
}

/* One input: 1 if it reached new coverage. */
static int execute(const uint8_t *data, size_t len)
{
    memset(cov_words, 0, sizeof cov_words);
    prev_loc = 0;
    cur_data = data;
    cur_len = len;
    in_input = 1;
    fuzz_one(data, len);
    in_input = 0;
    n_exec++;
    if (fcntl(fd_probe, F_GETFD) != -1)
        fuzz_fail("file descriptor %d left open by the parser", fd_probe);
    return merge_coverage();
}

/* ---- random numbers (splitmix64) ------------------------------------------------------ */
static uint64_t rng;
static uint64_t rnd64(void)
{
    uint64_t z = (rng += 0x9e3779b97f4a7c15ull);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ull;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebull;
    return z ^ (z >> 31);
}
static size_t rnd(size_t n) { return n ? (size_t)(rnd64() % n) : 0; }

/* ---- corpus ----------------------------------------------------------------------------- */
typedef struct {
    uint8_t *data;
    size_t len;
} unit;
static unit *corpus;
static size_t n_corpus, cap_corpus;

static void corpus_add(const uint8_t *data, size_t len)
{
    if (n_corpus == cap_corpus) {
        cap_corpus = cap_corpus ? 2 * cap_corpus : 256;
        corpus = realloc(corpus, cap_corpus * sizeof *corpus);
        if (corpus == NULL) {
            perror("fuzz");
            exit(2);
        }
    }
    corpus[n_corpus].data = malloc(len ? len : 1);
    if (corpus[n_corpus].data == NULL) {
        perror("fuzz");
        exit(2);
    }
    memcpy(corpus[n_corpus].data, data, len);
    corpus[n_corpus].len = len;
    n_corpus++;
}

/* ---- mutations -------------------------------------------------------------------------- */
static const char *const common_dict[] = {
    "0", "1", "-1", "+1", "2", "3", "-0", "+0", "0.0", "-0.0", "0.5", "1.5", "2.0", "1e308", "-1e308",
    "1e309", "1.7976931348623157e308", "1.8e308", "1e-308", "2.2250738585072014e-308", "1e-320",
    "4.9e-324", "1e-400", "nan", "NaN", "-nan", "nan(0x1)", "inf", "-inf", "Infinity", "INF", "0x10",
    "0x1p3", "0x1p-1074", "1e", "1e+", "1e-", "e5", ".", "-", "+", ".5", "5.", "1e22", "1e23", "1e-22",
    "1e-23", "1e999", "1e0001", "999999999999999", "9999999999999999", "0.000000000000001",
    "123456789012345678901234567890", "4e9", "4000000000", "4000000001", "4294967295", "4294967296",
    "2147483647", "2147483648", "-2147483647", "-2147483648", "9223372036854775807",
    "9223372036854775808", "-9223372036854775809", "18446744073709551616", "63", "64", "65", "-2",
    "255", "256", "7", "8", "24", "25", "10", "10.0", "50", "3600", "0.01", "0.1", "1e-3", " ", "\t",
    "\r\n", "\n", "\r", "#", "# comment\n", "=", ",", "\x0b", "\x0c", "\xff", "%s%n", NULL};

static const uint8_t special_bytes[] = {0, ' ', '\t', '\r', '\n', '#', '=', ',', '.', '-', '+', 'e', 'E',
                                        '0', '1', '9', 'x', 0x7f, 0x80, 0xff, 0x0b, 0x0c, '"', '%'};

/* Line and field lengths at the parsers' buffer edges. */
static const size_t edge_lengths[] = {15, 16, 17, 31, 32, 33, 62, 63, 64, 65, 126, 127, 128, 129, 254, 255,
                                      256, 257, 510, 511, 512, 513, 1022, 1023, 1024, 1025, 4094, 4095,
                                      4096, 4097};

static size_t max_len;

static int is_delim(uint8_t c)
{
    return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '=' || c == ',' || c == 0;
}

static size_t insert(uint8_t *b, size_t len, size_t pos, const uint8_t *src, size_t n)
{
    if (len + n > max_len)
        n = max_len - len;
    if (n == 0)
        return len;
    memmove(b + pos + n, b + pos, len - pos);
    memmove(b + pos, src, n);
    return len + n;
}

static size_t insert_run(uint8_t *b, size_t len, size_t pos, uint8_t c, size_t n)
{
    if (len + n > max_len)
        n = max_len - len;
    memmove(b + pos + n, b + pos, len - pos);
    memset(b + pos, c, n);
    return len + n;
}

static size_t erase(uint8_t *b, size_t len, size_t pos, size_t n)
{
    if (pos + n > len)
        n = len - pos;
    memmove(b + pos, b + pos + n, len - pos - n);
    return len - n;
}

static const char *dict_token(void)
{
    size_t n_t = 0, n_c = 0;
    while (fuzz_this.dict && fuzz_this.dict[n_t])
        n_t++;
    while (common_dict[n_c])
        n_c++;
    if (n_t && rnd(2))
        return fuzz_this.dict[rnd(n_t)];
    return common_dict[rnd(n_c)];
}

/* A random field (run of non-delimiters): its start and length; 0 if there is none. */
static size_t pick_field(const uint8_t *b, size_t len, size_t *start)
{
    size_t p, e;
    if (len == 0)
        return 0;
    p = rnd(len);
    while (p < len && is_delim(b[p]))
        p++;
    if (p == len)
        return 0;
    while (p > 0 && !is_delim(b[p - 1]))
        p--;
    for (e = p; e < len && !is_delim(b[e]); e++) {
    }
    *start = p;
    return e - p;
}

/* A random line: its start and length without its '\n'. */
static size_t pick_line(const uint8_t *b, size_t len, size_t *start)
{
    size_t p = rnd(len + 1), e;
    while (p > 0 && b[p - 1] != '\n')
        p--;
    for (e = p; e < len && b[e] != '\n'; e++) {
    }
    *start = p;
    return e - p;
}

static size_t random_line_start(const uint8_t *b, size_t len)
{
    size_t s;
    (void)pick_line(b, len, &s);
    return s;
}

static size_t mutate_once(uint8_t *b, size_t len)
{
    size_t pos, n, s, flen;
    uint8_t tmp[64];
    switch (rnd(21)) {
    case 0: /* bit flip */
        if (len)
            b[rnd(len)] ^= (uint8_t)(1u << rnd(8));
        break;
    case 1: /* random byte */
        if (len)
            b[rnd(len)] = (uint8_t)rnd(256);
        break;
    case 2: /* special byte */
        if (len)
            b[rnd(len)] = special_bytes[rnd(sizeof special_bytes)];
        break;
    case 3: /* insert a special byte */
        tmp[0] = special_bytes[rnd(sizeof special_bytes)];
        len = insert(b, len, rnd(len + 1), tmp, 1);
        break;
    case 4: /* insert random bytes */
        n = 1 + rnd(8);
        for (s = 0; s < n; s++)
            tmp[s] = (uint8_t)rnd(256);
        len = insert(b, len, rnd(len + 1), tmp, n);
        break;
    case 5: /* erase a range */
        if (len) {
            pos = rnd(len);
            len = erase(b, len, pos, 1 + rnd(rnd(2) ? 4 : 64));
        }
        break;
    case 6: { /* insert a token anywhere */
        const char *t = dict_token();
        len = insert(b, len, rnd(len + 1), (const uint8_t *)t, strlen(t));
        break;
    }
    case 7:
    case 8: { /* replace a field by a token */
        const char *t = dict_token();
        flen = pick_field(b, len, &s);
        if (flen) {
            len = erase(b, len, s, flen);
            len = insert(b, len, s, (const uint8_t *)t, strlen(t));
        }
        break;
    }
    case 9: /* duplicate a range */
        if (len) {
            pos = rnd(len);
            n = 1 + rnd(len - pos < 256 ? len - pos : 256);
            if (len + n <= max_len) {
                memmove(b + pos + n, b + pos, len - pos);   /* b[pos, pos+2n) = range twice */
                len += n;
            }
        }
        break;
    case 10: /* overwrite a range with another */
        if (len > 1) {
            size_t from = rnd(len), to = rnd(len);
            n = 1 + rnd(32);
            if (from + n > len)
                n = len - from;
            if (to + n > len)
                n = len - to;
            memmove(b + to, b + from, n);
        }
        break;
    case 11: { /* duplicate a line, sometimes many times */
        size_t copies = rnd(4) == 0 ? 1 + rnd(40) : 1, k;
        flen = pick_line(b, len, &s);
        n = flen + (s + flen < len);   /* with its '\n' */
        for (k = 0; k < copies && n && len + n <= max_len; k++) {
            memmove(b + s + n, b + s, len - s);
            len += n;
        }
        break;
    }
    case 12: /* delete a line */
        flen = pick_line(b, len, &s);
        len = erase(b, len, s, flen + (s + flen < len));
        break;
    case 13: /* a line from another input */
        if (n_corpus) {
            const unit *u = &corpus[rnd(n_corpus)];
            flen = pick_line(u->data, u->len, &s);
            pos = random_line_start(b, len);
            len = insert(b, len, pos, (const uint8_t *)"\n", 1);
            len = insert(b, len, pos, u->data + s, flen);
        }
        break;
    case 14: /* splice: a head of this input, a tail of another */
        if (n_corpus) {
            const unit *u = &corpus[rnd(n_corpus)];
            size_t at = rnd(len + 1), from = rnd(u->len + 1);
            n = u->len - from;
            if (at + n > max_len)
                n = max_len - at;
            memcpy(b + at, u->data + from, n);
            len = at + n;
        }
        break;
    case 15: { /* a run of one character (long digits, spaces) */
        static const uint8_t run_chars[] = {'9', '0', '1', ' ', 'x', '\t', '.', '#', 0};
        n = rnd(2) ? 1 + rnd(32) : edge_lengths[rnd(sizeof edge_lengths / sizeof edge_lengths[0])];
        len = insert_run(b, len, rnd(len + 1), run_chars[rnd(sizeof run_chars)], n);
        break;
    }
    case 16: /* a field to a buffer-edge length */
        flen = pick_field(b, len, &s);
        if (flen) {
            n = edge_lengths[rnd(sizeof edge_lengths / sizeof edge_lengths[0] / 2)];
            if (n < flen)
                len = erase(b, len, s + n, flen - n);
            else
                len = insert_run(b, len, s + flen, b[s + flen - 1], n - flen);
        }
        break;
    case 17: /* a line to a buffer-edge length */
        flen = pick_line(b, len, &s);
        n = edge_lengths[rnd(sizeof edge_lengths / sizeof edge_lengths[0])];
        if (n < flen)
            len = erase(b, len, s + n, flen - n);
        else
            len = insert_run(b, len, s + flen, rnd(2) ? ' ' : (uint8_t)('0' + rnd(10)), n - flen);
        break;
    case 18: /* a number field edited */
        flen = pick_field(b, len, &s);
        if (flen) {
            pos = s + rnd(flen);
            switch (rnd(4)) {
            case 0:
                b[pos] = (uint8_t)('0' + rnd(10));
                break;
            case 1:
                tmp[0] = "-+.e"[rnd(4)];
                len = insert(b, len, pos, tmp, 1);
                break;
            case 2: {
                static const char *const tails[] = {"e308", "e-308", "e22", "e-22", "e23", "0", "000000000", ".5"};
                const char *t = tails[rnd(sizeof tails / sizeof tails[0])];
                len = insert(b, len, s + flen, (const uint8_t *)t, strlen(t));
                break;
            }
            default:
                len = erase(b, len, pos, 1);
                break;
            }
        }
        break;
    case 19: /* truncate */
        len = rnd(len + 1);
        break;
    default: /* swap two lines' order: move one line to another line start */
        flen = pick_line(b, len, &s);
        if (flen && s + flen < len && flen < sizeof tmp) {
            memcpy(tmp, b + s, flen + 1);
            len = erase(b, len, s, flen + 1);
            len = insert(b, len, random_line_start(b, len), tmp, flen + 1);
        }
        break;
    }
    return len;
}

static size_t mutate(uint8_t *b, size_t len)
{
    size_t k, n = 1 + rnd((size_t)1 << (1 + rnd(4)));
    for (k = 0; k < n; k++)
        len = mutate_once(b, len);
    return len;
}

/* ---- inputs from files ------------------------------------------------------------------- */
static int cmp_str(const void *a, const void *b) { return strcmp(*(char *const *)a, *(char *const *)b); }

static uint8_t *read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    uint8_t *b;
    if (f == NULL)
        return NULL;
    b = malloc(max_len + 1);
    if (b == NULL) {
        fclose(f);
        return NULL;
    }
    *len = fread(b, 1, max_len, f);
    fclose(f);
    return b;
}

/* Regular files of a directory (sorted, so a run does not depend on the directory order) or
 * the file itself. */
static char **list_inputs(const char *arg, size_t *n)
{
    struct stat st;
    char **names = NULL;
    size_t cap = 0;
    *n = 0;
    if (stat(arg, &st) != 0)
        return NULL;
    if (S_ISDIR(st.st_mode)) {
        DIR *d = opendir(arg);
        struct dirent *e;
        if (d == NULL)
            return NULL;
        while ((e = readdir(d)) != NULL) {
            char *p;
            struct stat fs;
            if (e->d_name[0] == '.')
                continue;
            p = malloc(strlen(arg) + strlen(e->d_name) + 2);
            if (p == NULL)
                break;
            sprintf(p, "%s/%s", arg, e->d_name);
            if (stat(p, &fs) != 0 || !S_ISREG(fs.st_mode)) {
                free(p);
                continue;
            }
            if (*n == cap) {
                char **g = realloc(names, (cap = cap ? 2 * cap : 64) * sizeof *names);
                if (g == NULL) {
                    free(p);
                    break;
                }
                names = g;
            }
            names[(*n)++] = p;
        }
        closedir(d);
        if (*n)
            qsort(names, *n, sizeof *names, cmp_str);
    } else {
        names = malloc(sizeof *names);
        if (names != NULL && (names[0] = malloc(strlen(arg) + 1)) != NULL) {
            strcpy(names[0], arg);
            *n = 1;
        }
    }
    return names;
}

static void write_corpus(const char *dir)
{
    size_t i;
    for (i = 0; i < n_corpus; i++) {
        char path[PATH_MAX];
        FILE *f;
        snprintf(path, sizeof path, "%s/%s-%06zu", dir, fuzz_this.name, i);
        f = fopen(path, "wb");
        if (f == NULL) {
            perror(path);
            continue;
        }
        fwrite(corpus[i].data, 1, corpus[i].len, f);
        fclose(f);
    }
}

static void release(uint8_t *buf)
{
    unlink(scratch);
    close(scratch_fd);
    for (; n_corpus > 0; n_corpus--)
        free(corpus[n_corpus - 1].data);
    free(corpus);
    free(buf);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void usage(void)
{
    fprintf(stderr, "usage: fuzz_%s [-seed N] [-runs N] [-max_time S] [-timeout S] [-max_len N] [-out DIR] "
                    "[-corpus_out DIR] [-reproduce] [SEED_FILE_OR_DIR ...]\n", fuzz_this.name);
    exit(2);
}

int main(int argc, char **argv)
{
    unsigned long long seed = 0, runs = 0;
    double max_time = 10.0, t0;
    const char *corpus_out = NULL;
    int reproduce = 0, have_seed = 0, i;
    size_t edges0, feat0, edges, feat, n_seeds = 0;
    unsigned long long r;
    uint8_t *buf;
    struct sigaction sa;
    struct itimerval it;
    const char *tmp;

    max_len = fuzz_this.max_len;
    for (i = 1; i < argc && argv[i][0] == '-'; i++) {
        const char *a = argv[i];
        if (strcmp(a, "-reproduce") == 0) {
            reproduce = 1;
            continue;
        }
        if (i + 1 >= argc)
            usage();
        if (strcmp(a, "-seed") == 0)
            seed = strtoull(argv[++i], NULL, 0), have_seed = 1;
        else if (strcmp(a, "-runs") == 0)
            runs = strtoull(argv[++i], NULL, 0);
        else if (strcmp(a, "-max_time") == 0)
            max_time = strtod(argv[++i], NULL);
        else if (strcmp(a, "-timeout") == 0)
            timeout_s = (unsigned)strtoul(argv[++i], NULL, 0);
        else if (strcmp(a, "-max_len") == 0)
            max_len = (size_t)strtoull(argv[++i], NULL, 0);
        else if (strcmp(a, "-out") == 0)
            snprintf(out_dir, sizeof out_dir, "%s", argv[++i]);
        else if (strcmp(a, "-corpus_out") == 0)
            corpus_out = argv[++i];
        else
            usage();
    }
    if (max_len == 0 || timeout_s == 0)
        usage();
    if (!have_seed) {
        const char *p;
        seed = 0xcbf29ce484222325ull;
        for (p = fuzz_this.name; *p; p++)
            seed = (seed ^ (unsigned char)*p) * 0x100000001b3ull;
    }
    rng = seed;
    init_buckets();

    tmp = access("/dev/shm", W_OK) == 0 ? "/dev/shm" : getenv("TMPDIR") ? getenv("TMPDIR") : "/tmp";
    snprintf(scratch, sizeof scratch, "%s/lfjc-fuzz-%s-%ld", tmp, fuzz_this.name, (long)getpid());
    scratch_fd = open(scratch, O_RDWR | O_CREAT | O_TRUNC, 0600);
    if (scratch_fd < 0) {
        perror(scratch);
        return 2;
    }
    fd_probe = open("/dev/null", O_RDONLY);
    if (fd_probe < 0) {
        perror("/dev/null");
        return 2;
    }
    close(fd_probe);

    __sanitizer_set_death_callback(on_death);
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_alarm;
    sa.sa_flags = SA_RESTART;   /* the parsers' reads must not see EINTR */
    sigaction(SIGALRM, &sa, NULL);
    memset(&it, 0, sizeof it);
    it.it_interval.tv_sec = it.it_value.tv_sec = 1;
    setitimer(ITIMER_REAL, &it, NULL);

    if (fuzz_setup() != 0) {
        fprintf(stderr, "fuzz_%s: setup failed\n", fuzz_this.name);
        unlink(scratch);
        return 2;
    }
    buf = malloc(max_len + 1);
    if (buf == NULL)
        return 2;

    t0 = now_s();
    execute(buf, 0);   /* the empty input */
    for (; i < argc; i++) {
        size_t n = 0, k;
        char **names = list_inputs(argv[i], &n);
        if (names == NULL && access(argv[i], R_OK) != 0) {
            fprintf(stderr, "fuzz_%s: %s: cannot read\n", fuzz_this.name, argv[i]);
            release(buf);
            return 2;
        }
        for (k = 0; k < n; k++) {
            size_t len;
            uint8_t *d = read_file(names[k], &len);
            if (d == NULL) {
                perror(names[k]);
                free(names[k]);
                continue;
            }
            n_seeds++;
            if (execute(d, len) || (!reproduce && n_corpus == 0))
                corpus_add(d, len);
            if (reproduce)
                printf("ok %s\n", names[k]);
            free(d);
            free(names[k]);
        }
        free(names);
    }
    cur_data = NULL;
    coverage_counts(&edges0, &feat0);
    if (reproduce) {
        printf("DONE target=%s reproduced=%zu edges=%zu\n", fuzz_this.name, n_seeds, edges0);
        release(buf);
        return 0;
    }
    if (n_corpus == 0)
        corpus_add(buf, 0);
    printf("fuzz_%s: seed %llu, %zu seed inputs, %zu in the corpus, %zu edges, %zu features\n", fuzz_this.name,
           seed, n_seeds, n_corpus, edges0, feat0);
    fflush(stdout);

    {
        unsigned long long next_report = 1024;
        double t = t0;
        for (r = 0; runs == 0 || r < runs; r++) {
            const unit *u = &corpus[rnd(4) == 0 && n_corpus > 16 ? n_corpus - 1 - rnd(16) : rnd(n_corpus)];
            size_t len = u->len;
            memcpy(buf, u->data, len);
            len = mutate(buf, len);
            if (execute(buf, len))
                corpus_add(buf, len);
            cur_data = NULL;
            if ((r & 63u) == 0) {
                t = now_s();
                if (max_time > 0 && t - t0 >= max_time)
                    break;
            }
            if (r + 1 == next_report) {
                coverage_counts(&edges, &feat);
                printf("#%llu edges %zu features %zu corpus %zu exec/s %.0f\n", r + 1, edges, feat, n_corpus,
                       (double)(r + 1) / (t - t0 > 1e-9 ? t - t0 : 1e-9));
                fflush(stdout);
                next_report *= 2;
            }
        }
        t = now_s();
        coverage_counts(&edges, &feat);
        printf("DONE target=%s runs=%llu seconds=%.2f seeds=%zu seed_edges=%zu edges=%zu seed_features=%zu "
               "features=%zu corpus=%zu\n", fuzz_this.name, r, t - t0, n_seeds, edges0, edges, feat0, feat,
               n_corpus);
    }
    if (corpus_out != NULL)
        write_corpus(corpus_out);
    release(buf);
    return 0;
}
