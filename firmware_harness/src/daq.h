/* DAQ backend interface: one ops table plus an opaque handle per backend, in the
 * manner of SQLite's VFS. The loop talks only to this table; backends are picked by
 * name from the registry at start-up (daq_registry.c). */
#ifndef LFJC_FW_DAQ_H
#define LFJC_FW_DAQ_H

#include <stddef.h>
#include <stdint.h>

typedef struct daq_handle daq_handle; /* defined privately by each backend */
struct rig_profile;

/* Faults a simulated backend can inject (see README "Fault injection"). */
typedef enum {
    DAQ_FAULT_NONE = 0,
    DAQ_FAULT_SENSOR_NAN,
    DAQ_FAULT_SENSOR_STUCK,
    DAQ_FAULT_SENSOR_JUMP,
    DAQ_FAULT_READ_ERROR,
    DAQ_FAULT_WRITE_ERROR,
    DAQ_FAULT_WRITE_ERROR_STICKY, /* every write from the step on fails, the final 0 V too */
    DAQ_FAULT_VELOCITY_HUGE /* ideal sensing: v_jc reads as the largest finite lfjc_real */
} daq_fault_kind;

typedef struct {
    daq_fault_kind kind;
    long step; /* sample index k at which the fault starts */
} daq_fault;

/* Capabilities the start-up code checks before accepting an option. */
enum {
    DAQ_CAP_UNPACED = 1u << 0, /* may run faster than real time (--fast) */
    DAQ_CAP_FAULTS = 1u << 1,  /* honours daq_config.fault */
    DAQ_CAP_BOARD = 1u << 2    /* honours daq_config.board (see ops.boards) */
};

typedef struct {
    const char *board; /* one of ops.boards, or NULL for ops.boards[0] */
    daq_fault fault;
    int ideal_sensing; /* the loop will call read_state instead of read_encoders */
    /* Wiring, I/O mode and calibration of a hardware rig (rig_profile.h); NULL: the
     * backend's defaults. Backends without hardware ignore it. */
    const struct rig_profile *rig;
} daq_config;

typedef struct daq_ops {
    const char *name;
    unsigned caps;
    const char *const *boards; /* NULL-terminated; NULL when DAQ_CAP_BOARD is unset */

    /* Opens the device with outputs at 0 V. Returns 0 or a backend error code (< 0)
     * that describe_error turns into text; *out is NULL on failure. */
    int (*open)(const daq_config *cfg, daq_handle **out);
    /* Encoder counts: [0] cart, [1] joint cart. */
    int (*read_encoders)(daq_handle *h, int32_t counts[2]);
    /* Optional (NULL on hardware): true plant state x_c, x_jc, v_c, v_jc. */
    int (*read_state)(daq_handle *h, double x[4]);
    /* Optional (NULL on hardware): fault tap on the converted positions, m. */
    void (*tap_positions)(daq_handle *h, long k, double pos[2]);
    int (*write_volts)(daq_handle *h, double volts);
    /* Starts the board watchdog; on expiry the output goes to expiration_volts. */
    int (*watchdog_arm)(daq_handle *h, double timeout_s, double expiration_volts);
    /* 0 = reloaded in time, 1 = had already expired, < 0 = error. */
    int (*watchdog_reload)(daq_handle *h);
    /* Drives 0 V, stops the watchdog and releases the device; h may be NULL. */
    void (*close)(daq_handle *h);
    /* Text for an error code returned by any entry above (h may be NULL). */
    void (*describe_error)(daq_handle *h, int err, char *buf, size_t len);

    /* Optional members (NULL = not supported); new ones are only ever appended. */
    /* Limit-switch / E-stop input as of the last read: 1 = tripped, 0 = clear, < 0 = no
     * such input. Makes no device call (the line is read with the encoders). */
    int (*estop_tripped)(daq_handle *h);
    /* Called from a fatal-signal handler: one 0 V write with nothing allocated or locked
     * by the harness itself. Best effort; the board watchdog covers a failure. */
    void (*emergency_zero)(daq_handle *h);
    /* 1 when read_encoders blocks until the device's own clock takes the next sample (a
     * board-clocked task): the device paces the loop, which then must not sleep as well.
     * NULL or 0: the host paces (rt.h). */
    int (*paced_by_device)(daq_handle *h);
    /* With paced_by_device: samples the device took that were lost (overwritten before they
     * were read) between the previous read and the last one; 0 when on time. The loop
     * counts them as skipped periods (the overrun policy). */
    long (*missed_samples)(daq_handle *h);
} daq_ops;

/* Registry lookup result. */
typedef enum { DAQ_FOUND = 0, DAQ_UNKNOWN, DAQ_NOT_BUILT } daq_lookup_status;

/* Finds a backend by name. For DAQ_NOT_BUILT, *why says what is missing. */
daq_lookup_status daq_lookup(const char *name, const daq_ops **ops, const char **why);
/* Comma-separated list of the registry's names, for usage text. */
const char *daq_names(void);

#endif
