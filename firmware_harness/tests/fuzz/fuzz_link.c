/* The STM32F4 image's host-link decoder (stm32f4/link_parse.c, what fw.c runs on the
 * received bytes): the input is the byte stream from the host.
 *
 *   link_line_feed  must assemble exactly the lines of a reference model of the link's
 *                   framing (lines end at '\n', '\r' is dropped, a line of more than
 *                   LINK_LINE_MAX - 1 bytes is reported too long and dropped);
 *   link_split      on each line (a heap copy of exactly its length): at most 6 tokens,
 *                   non-empty, inside the line, in order, without spaces or tabs (but the
 *                   last of 6, which keeps the rest of the line: fw.c refuses 6 tokens);
 *   link_parse_number on each token and on the whole line: a number it accepts is finite,
 *                   is what strtod reads from all of the text, bit for bit (the correct
 *                   rounding the board promises), and has at most 15 digits. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz.h"
#include "link_parse.h"

#define MAX_TOK 6

static const char *const dict[] = {
    "hello\n", "ctrl agdi\n", "ctrl lqr\n", "ctrl ", "ref ", "square", "sine", "gain ", "start ", "stop\n",
    "crash\n", "ref square 0.2 0.02\n", "gain 0 1e22\n", "start 2147483647\n", "1e-22", "1e+22",
    "123456789012345", "1234567890123456", "0.00000000000001", "e-0", "E+", "1.e5", NULL};

const fuzz_target fuzz_this = {"link", dict, 4096};

int fuzz_setup(void) { return 0; }

static void check_number(const char *s)
{
    double v = 12345.678, w;
    char *end;
    int digits = 0;
    const char *p;
    if (link_parse_number(s, &v) != 0)
        return;
    if (!isfinite(v))
        fuzz_fail("'%s' read as %g", s, v);
    w = strtod(s, &end);
    if (*end != '\0' || memcmp(&v, &w, sizeof v) != 0)
        fuzz_fail("'%s' read as %.17g, strtod reads %.17g (up to '%s')", s, v, w, end);
    for (p = s; *p && *p != 'e' && *p != 'E'; p++)
        digits += *p >= '0' && *p <= '9';
    if (digits == 0 || digits > 15)
        fuzz_fail("'%s' accepted with %d digits", s, digits);
}

static void check_line(const char *line, size_t len)
{
    char *copy = malloc(len + 1), *tok[MAX_TOK];
    int n, i;
    if (copy == NULL)
        abort();
    memcpy(copy, line, len + 1);
    check_number(copy);
    n = link_split(copy, tok, MAX_TOK);
    if (n < 0 || n > MAX_TOK)
        fuzz_fail("link_split returned %d", n);
    for (i = 0; i < n; i++) {
        const size_t tl = strlen(tok[i]);
        if (tok[i] < copy || tok[i] + tl > copy + len || tl == 0 || (i > 0 && tok[i] <= tok[i - 1]))
            fuzz_fail("token %d outside the line or empty", i);
        if ((n < MAX_TOK || i < n - 1) && strpbrk(tok[i], " \t") != NULL)
            fuzz_fail("token %d '%s' holds a space or tab", i, tok[i]);
        if (tok[i][0] == ' ' || tok[i][0] == '\t')
            fuzz_fail("token %d starts with a space", i);
        check_number(tok[i]);
    }
    if (n < MAX_TOK) {   /* every non-blank character of the line is in a token */
        size_t blanks = 0, inside = 0, k;
        for (k = 0; k < len && line[k] != '\0'; k++)
            blanks += line[k] == ' ' || line[k] == '\t';
        for (i = 0; i < n; i++)
            inside += strlen(tok[i]);
        if (inside + blanks != k)
            fuzz_fail("tokens hold %zu of the line's %zu non-blank characters", inside, k - blanks);
    }
    free(copy);
}

void fuzz_one(const uint8_t *data, size_t size)
{
    link_line l;
    char model[LINK_LINE_MAX];
    unsigned mlen = 0;
    int mover = 0;
    size_t i;
    memset(&l, 0, sizeof l);
    for (i = 0; i < size; i++) {
        const char c = (char)data[i];
        int want = LINK_LINE_MORE;
        const int got = link_line_feed(&l, c);
        if (c == '\n') {
            model[mlen] = '\0';
            want = mover ? LINK_LINE_TOO_LONG : LINK_LINE_DONE;
            mlen = 0;
            mover = 0;
        } else if (c != '\r') {
            if (mlen < LINK_LINE_MAX - 1u)
                model[mlen++] = c;
            else
                mover = 1;
        }
        if (got != want)
            fuzz_fail("byte %zu: link_line_feed returned %d, expected %d", i, got, want);
        if (l.len >= LINK_LINE_MAX)
            fuzz_fail("byte %zu: line length %u", i, l.len);
        if (got == LINK_LINE_DONE) {
            if (memchr(l.line, '\0', sizeof l.line) == NULL || strcmp(l.line, model) != 0)
                fuzz_fail("byte %zu: line '%.130s', expected '%.130s'", i, l.line, model);
            check_line(l.line, strlen(l.line));
        }
    }
}
