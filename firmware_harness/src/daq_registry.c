/* The only place that knows backends by name. Compiled per executable so that a test
 * executable can register the Quanser backend over the HIL test double. */
#include "daq.h"

#include <string.h>

#include "name_list.h"

extern const daq_ops daq_sim_ops;
#if LFJC_HAVE_QUANSER
extern const daq_ops daq_quanser_ops;
#endif

typedef struct {
    const char *name;
    const daq_ops *ops; /* NULL when the backend was not built */
    const char *why_not_built;
} daq_entry;

static const daq_entry registry[] = {
    {"sim", &daq_sim_ops, NULL},
#if LFJC_HAVE_QUANSER
    {"quanser", &daq_quanser_ops, NULL},
#else
    {"quanser", NULL,
     "this build has no Quanser backend (HIL SDK not found at configure time; "
     "reconfigure with -DLFJC_WITH_QUANSER=ON)"},
#endif
};

daq_lookup_status daq_lookup(const char *name, const daq_ops **ops, const char **why)
{
    size_t i;
    *ops = NULL;
    *why = NULL;
    for (i = 0; i < sizeof registry / sizeof registry[0]; i++) {
        if (strcmp(registry[i].name, name) == 0) {
            if (registry[i].ops == NULL) {
                *why = registry[i].why_not_built;
                return DAQ_NOT_BUILT;
            }
            *ops = registry[i].ops;
            return DAQ_FOUND;
        }
    }
    return DAQ_UNKNOWN;
}

const char *daq_names(void)
{
    static char names[128];
    size_t i;
    if (names[0] == '\0')
        for (i = 0; i < sizeof registry / sizeof registry[0]; i++)
            name_list_append(names, sizeof names, registry[i].name);
    return names;
}
