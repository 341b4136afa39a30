/* A list of names for usage and error messages ("agdi, gdi, lqi, lqr"), built once from a
 * table: the one joiner of the controller and DAQ tables. Header-only, so every image that
 * compiles a table (the host harness, the STM32F4 firmware) has it without another file. */
#ifndef LFJC_FW_NAME_LIST_H
#define LFJC_FW_NAME_LIST_H

#include <stddef.h>
#include <string.h>

/* Appends name to the NUL-terminated list in buf (capacity cap), ", " before all but the
 * first; what does not fit is cut off. */
static inline void name_list_append(char *buf, size_t cap, const char *name)
{
    if (buf[0] != '\0')
        strncat(buf, ", ", cap - strlen(buf) - 1);
    strncat(buf, name, cap - strlen(buf) - 1);
}

#endif
