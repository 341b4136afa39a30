/* The host link's command lines (link.h, host -> board): received bytes into lines, a line
 * into tokens, a token into a number. fw.c runs them on the board; they touch no register
 * (plain C99), so firmware_harness/tests/fuzz builds the same file on the host. */
#ifndef LFJC_STM32_LINK_PARSE_H
#define LFJC_STM32_LINK_PARSE_H

#define LINK_LINE_MAX 128u   /* bytes of a command line with its NUL */

/* A line being received. Zero-initialised: empty. */
typedef struct {
    char line[LINK_LINE_MAX];
    unsigned len;
    int overlong;
} link_line;

#define LINK_LINE_MORE 0       /* the line goes on */
#define LINK_LINE_DONE 1       /* '\n': l->line holds it, NUL-terminated, until the next byte */
#define LINK_LINE_TOO_LONG 2   /* '\n' after more than LINK_LINE_MAX - 1 bytes: dropped */

/* One received byte: '\r' is skipped, '\n' ends the line (the next byte starts a new one). */
int link_line_feed(link_line *l, char c);

/* Splits line in place at spaces and tabs into at most max tokens; returns their number. */
int link_split(char *line, char **tok, int max);

/* Decimal number: optional sign, digits, optional '.', optional exponent; at most 15
 * significant digits and a decimal scale within +/-22, so the value (an exact integer
 * mantissa scaled by an exact power of ten) is correctly rounded. Returns 0, or -1. */
int link_parse_number(const char *s, double *out);

#endif /* LFJC_STM32_LINK_PARSE_H */
