"""Why a run of the generated loop ends: one definition of every stop cause.

Each cause has its C enumerator (``fw_cause`` of ``firmware_harness/src/supervisor.h``), the
``exit_reason`` a run's JSON sidecar names it by, the harness's exit code and a one-line
message. ``lfjc codegen`` emits the table as ``generated_c/lfjc_stop_causes.h`` (an X-macro
the supervisor builds its enum and table from); the host reads it from here
(``lfjc.hardware.board``: the board sends the enumerator's index in its end frame). Every
cause leads to the same stop: 0 V written, the DAQ closed, the log flushed.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Cause", "CAUSES", "BY_NAME", "c_header"]


@dataclass(frozen=True)
class Cause:
    enum: str        # C enumerator
    name: str        # exit_reason
    exit_code: int
    message: str     # one line for a person
    meaning: str = ""


CAUSES: tuple[Cause, ...] = (
    Cause("FW_RUNNING", "running", 0, "running", "no stop requested"),
    Cause("FW_COMPLETED", "completed", 0, "run completed", "duration reached"),
    Cause("FW_POSITION_LIMIT", "position_limit", 10, "position limit exceeded",
          "|x_c| or |x_jc| beyond LFJC_POSITION_LIMIT"),
    Cause("FW_SENSOR_NONFINITE", "sensor_nonfinite", 11, "non-finite sensor value",
          "NaN/Inf in a measured position or velocity"),
    Cause("FW_SENSOR_JUMP", "sensor_jump", 12, "implausible sensor jump",
          "position moved more in one sample than the cart can"),
    Cause("FW_SENSOR_STUCK", "sensor_stuck", 13, "cart encoder stuck while the motor is driven",
          "cart encoder frozen while the motor is driven"),
    Cause("FW_CONTROLLER_ERROR", "controller_error", 14, "controller step returned an error",
          "lfjc_<ctrl>_step returned non-zero (not LFJC_ERR_NONFINITE)"),
    Cause("FW_CONTROLLER_NONFINITE", "controller_nonfinite", 15,
          "controller reported a non-finite input, state or result",
          "LFJC_ERR_NONFINITE from the controller, or NaN/Inf volts"),
    Cause("FW_DAQ_READ_ERROR", "daq_read_error", 16, "DAQ read error"),
    Cause("FW_DAQ_WRITE_ERROR", "daq_write_error", 17, "DAQ write error"),
    Cause("FW_WATCHDOG_EXPIRED", "watchdog_expired", 18, "DAQ watchdog expired",
          "the board watchdog expired before a reload"),
    Cause("FW_WATCHDOG_ERROR", "watchdog_error", 19, "DAQ watchdog error",
          "the watchdog could not be armed or reloaded"),
    Cause("FW_FILTER_ERROR", "filter_error", 20, "velocity filter returned an error",
          "lfjc_vfilter_* returned non-zero"),
    Cause("FW_CONTROLLER_INIT_ERROR", "controller_init_error", 21, "controller initialisation failed"),
    Cause("FW_DAQ_OPEN_ERROR", "daq_open_error", 4, "cannot open the DAQ"),
    Cause("FW_LOG_ERROR", "log_error", 5, "cannot write the log",
          "log could not be written (the run itself may be fine)"),
    Cause("FW_SIGINT", "sigint", 130, "interrupted (SIGINT)"),
    Cause("FW_SIGTERM", "sigterm", 143, "terminated (SIGTERM)"),
    Cause("FW_SIGHUP", "sighup", 129, "hung up (SIGHUP)"),
    Cause("FW_BRAKING_ZONE", "braking_zone", 22,
          "braking zone: at this speed the cart would coast past the position limit",
          "coasting at 0 V from here would carry a cart past the limit"),
    Cause("FW_VOLTAGE_RMS", "voltage_rms", 23, "RMS motor voltage above the motor's rating",
          "running RMS of the motor voltage above the motor's rating"),
    Cause("FW_ESTOP", "estop", 24, "limit switch / E-stop input tripped", "limit-switch / E-stop input tripped"),
    Cause("FW_OVERRUN", "overrun", 25, "too many overruns",
          "too many overruns (loop.c: consecutive or total limit)"),
    Cause("FW_SIGQUIT", "sigquit", 131, "quit (SIGQUIT)",
          "the other catchable ways a process is told to end: each is a stop"),
    Cause("FW_SIGUSR2", "sigusr2", 140, "stopped by SIGUSR2"),
    Cause("FW_SIGPIPE", "sigpipe", 141, "broken pipe (SIGPIPE)"),
    Cause("FW_SIGUSR1", "sigusr1", 138, "stopped by SIGUSR1 (no --gains to reload)",
          "without --gains (with it, SIGUSR1 reloads them)"),
    Cause("FW_SIGALRM", "sigalrm", 142, "stopped by SIGALRM"),
    Cause("FW_SIGVTALRM", "sigvtalrm", 154, "stopped by SIGVTALRM"),
    Cause("FW_SIGPROF", "sigprof", 155, "stopped by SIGPROF"),
    Cause("FW_SIGXCPU", "sigxcpu", 152, "CPU time limit (SIGXCPU)"),
    Cause("FW_SIGXFSZ", "sigxfsz", 153, "file size limit (SIGXFSZ)"),
    Cause("FW_SIGPARENT", "parent_ended", 26, "the process that started the run ended",
          "the parent of --stop-with-parent ended"),
)

BY_NAME = {c.name: c for c in CAUSES}


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def c_header() -> str:
    rows = []
    for c in CAUSES:
        if "*/" in c.meaning or "\n" in c.meaning:
            raise ValueError(f"{c.enum}: its meaning must not end a C comment or a line")
        note = f" /* {c.meaning} */" if c.meaning else ""
        rows.append(f"    X({c.enum}, {_c_string(c.name)}, {c.exit_code}, {_c_string(c.message)}){note} \\")
    return "\n".join([
        "/* Generated by `lfjc codegen` from lfjc/core/stop_causes.py: every way a run ends, in the",
        " * order of fw_cause (firmware_harness/src/supervisor.h), with its exit_reason, exit code and",
        " * message. Do not edit: change the table and regenerate; lfjc.hardware.board reads the same. */",
        "#ifndef LFJC_STOP_CAUSES_H",
        "#define LFJC_STOP_CAUSES_H",
        "",
        "/* X(enumerator, exit_reason, exit code, message) */",
        "#define LFJC_STOP_CAUSES \\",
        *rows,
        "",
        "",
        "#endif /* LFJC_STOP_CAUSES_H */",
        "",
    ])
