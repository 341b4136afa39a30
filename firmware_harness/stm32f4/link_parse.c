#include "link_parse.h"

#include <math.h>

int link_line_feed(link_line *l, char c)
{
    if (c == '\r')
        return LINK_LINE_MORE;
    if (c == '\n') {
        const int overlong = l->overlong;
        l->line[l->len] = '\0';
        l->len = 0;
        l->overlong = 0;
        return overlong ? LINK_LINE_TOO_LONG : LINK_LINE_DONE;
    }
    if (l->len < sizeof l->line - 1u)
        l->line[l->len++] = c;
    else
        l->overlong = 1;
    return LINK_LINE_MORE;
}

/* Decimal number: digits, optional '.', optional exponent. The value is an exact integer
 * mantissa scaled by an exact power of ten, so inputs of up to 15 significant digits
 * come out correctly rounded (as the host's float() would read them). */
int link_parse_number(const char *s, double *out)
{
    static const double p10[] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11,
                                 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};
    double m = 0.0;
    int neg = 0, digits = 0, scale = 0, e = 0, eneg = 0, edigits = 0;
    if (*s == '+' || *s == '-')
        neg = *s++ == '-';
    for (; *s >= '0' && *s <= '9'; s++, digits++)
        m = m * 10.0 + (*s - '0');
    if (*s == '.')
        for (s++; *s >= '0' && *s <= '9'; s++, digits++, scale--)
            m = m * 10.0 + (*s - '0');
    if (digits == 0 || digits > 15)
        return -1;
    if (*s == 'e' || *s == 'E') {
        s++;
        if (*s == '+' || *s == '-')
            eneg = *s++ == '-';
        for (; *s >= '0' && *s <= '9' && edigits < 3; s++, edigits++)
            e = e * 10 + (*s - '0');
        if (edigits == 0)
            return -1;
        scale += eneg ? -e : e;
    }
    if (*s != '\0' || scale > 22 || scale < -22)
        return -1;
    m = scale >= 0 ? m * p10[scale] : m / p10[-scale];
    *out = neg ? -m : m;
    return isfinite(m) ? 0 : -1;
}

int link_split(char *line, char **tok, int max)
{
    int n = 0;
    char *p = line;
    while (*p != '\0' && n < max) {
        while (*p == ' ' || *p == '\t')
            *p++ = '\0';
        if (*p == '\0')
            break;
        tok[n++] = p;
        while (*p != '\0' && *p != ' ' && *p != '\t')
            p++;
    }
    return n;
}
