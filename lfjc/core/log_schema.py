"""The run-log schema: one definition of every column a run log may carry.

Used by every writer and reader in Python (``lfjc.io.logs.write_csv``, ``lfjc.io.logs``,
``lfjc.studies.identify``) and emitted by ``lfjc codegen`` as ``generated_c/lfjc_log_schema.h`` for
the firmware harness (``firmware_harness/src/runlog.c``, ``loop.c``).

No name means two things: ``x_c, x_jc, v_c, v_jc`` are the plant's **true** state (only a
simulator knows it), ``y_x_c, y_x_jc, y_v_c, y_v_jc`` what the controller **measured**
(encoder positions and filtered velocities on the rig path, the exact state on the ideal
path). Two layouts, both starting ``t,r`` and with ``u`` seventh:

- simulated (``lfjc simulate``, twin, PIL): ``t,r,x_c,x_jc,v_c,v_jc,u,y_x_c,y_x_jc,y_v_c,y_v_jc``
  then the controller's diagnostics;
- measured (``lfjc run``, the harness; the rig knows no true state):
  ``t,r,y_x_c,y_x_jc,y_v_c,y_v_jc,u`` then the harness's timing columns and the
  diagnostics.

Units travel with the log in its JSON sidecar ``LOG.csv.json`` (``columns``: a list of
``{name, unit, meaning}``), not in a second header line that other CSV tools would read as
data.

Number format: 9 significant digits (``%.9g``: 1e-9 relative, below every sensor
resolution: an encoder count is 2.3e-5 m, a 16-bit DAC step 3e-4 V). ``t`` gets 17
(``%.17g``, the value ``k T_s`` exactly): time is the one column whose *differences* are used
(the uniform-step check of identification at 1e-6 of the period, the ITAE weights), and with
fewer digits the step of a long run stops being uniform when T_s is not a short decimal: at
1.5 kHz after 1000 s it is off by more than 1e-3 of the period at 9 digits and by 1e-8 at 15
(``tests/test_log_schema.py``), and 15 digits pass identification's tolerance only up to
about a day at 1.5 kHz, while the harness allows runs of 1e9 samples. The harness's
``--log-precision full`` (and ``precision="full"`` here) writes ``%.17g`` everywhere, which
round-trips every double (for bit-for-bit replays).

Logs written before this schema: a harness log had the header ``t,r,x_c,x_jc,v_c,v_jc,u``
with the *measured* values and no ``y_*`` column; :func:`normalise` (applied by
``lfjc.io.logs.read_log``) renames those four to ``y_*``. Simulated logs already carried both.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Column", "COLUMNS", "SIMULATED", "MEASURED_LAYOUT", "TRUE_STATE", "MEASURED",
           "HARNESS_TIMING", "column", "fmt", "sidecar_columns", "normalise", "positions",
           "measured_positions", "TRUE_POSITIONS", "MEASURED_POSITIONS", "DIGITS", "FULL_DIGITS",
           "c_header"]

DIGITS = 9          # every column not listed otherwise
FULL_DIGITS = 17    # round-trips a double
T_DIGITS = 17


@dataclass(frozen=True)
class Column:
    name: str
    unit: str
    meaning: str
    digits: int = DIGITS

    @property
    def fmt(self) -> str:
        return f"%.{self.digits}g"


_ALL = (
    Column("t", "s", "sample time t_k = k T_s", T_DIGITS),
    Column("r", "m", "reference position r(t_k) of the joint cart"),
    Column("x_c", "m", "true cart position (simulation only)"),
    Column("x_jc", "m", "true joint-cart position (simulation only)"),
    Column("v_c", "m/s", "true cart velocity (simulation only)"),
    Column("v_jc", "m/s", "true joint-cart velocity (simulation only)"),
    Column("u", "V", "motor voltage command after the clamp, held over [t_k, t_k+1) "
                     "(before DAC quantization)"),
    Column("y_x_c", "m", "measured cart position (encoder counts x m/count on the rig path)"),
    Column("y_x_jc", "m", "measured joint-cart position (encoder counts x m/count on the rig path)"),
    Column("y_v_c", "m/s", "cart velocity the controller saw (velocity filter on the rig path)"),
    Column("y_v_jc", "m/s", "joint-cart velocity the controller saw (velocity filter on the rig path)"),
    Column("late", "periods", "periods skipped before this sample because the loop overran "
                              "(0: on time; harness only)"),
    Column("latency_us", "us", "read-compute-write time of this sample, from the start of the "
                               "encoder read to the end of the voltage write (harness only)"),
)
COLUMNS: dict[str, Column] = {c.name: c for c in _ALL}

TRUE_STATE = ("x_c", "x_jc", "v_c", "v_jc")
MEASURED = ("y_x_c", "y_x_jc", "y_v_c", "y_v_jc")
HARNESS_TIMING = ("late", "latency_us")
TRUE_POSITIONS = TRUE_STATE[:2]     # x_c, x_jc
MEASURED_POSITIONS = MEASURED[:2]   # y_x_c, y_x_jc
# The leading columns of each layout (the reader requires one of them, all finite).
SIMULATED = ("t", "r", *TRUE_STATE, "u")
MEASURED_LAYOUT = ("t", "r", *MEASURED, "u")
LAYOUTS = (SIMULATED, MEASURED_LAYOUT)
# Columns a simulator writes after the leading ones, before the diagnostics.
SIMULATED_TAIL = MEASURED
# Columns the harness writes after the leading ones, before the diagnostics.
HARNESS_TAIL = HARNESS_TIMING

DIAG_UNIT = ""
DIAG_MEANING = "controller diagnostic (lfjc_<name>_diag_names)"


def column(name: str) -> Column:
    """The schema's column ``name``, or a controller diagnostic (no unit, 9 digits)."""
    return COLUMNS.get(name) or Column(name, DIAG_UNIT, DIAG_MEANING)


def fmt(names, precision: str = "schema") -> list[str]:
    """printf formats of the named columns: the schema's, or ``%.17g`` for ``precision='full'``."""
    if precision not in ("schema", "full"):
        raise ValueError(f"precision must be 'schema' or 'full', got {precision!r}")
    return [f"%.{FULL_DIGITS}g" if precision == "full" else column(n).fmt for n in names]


def sidecar_columns(names) -> list[dict]:
    """The sidecar's ``columns`` entry: ``[{name, unit, meaning}]`` in CSV order."""
    return [{"name": c.name, "unit": c.unit, "meaning": c.meaning} for c in map(column, names)]


def normalise(cols: dict) -> dict:
    """``cols`` with a pre-schema harness log's ``x_c, x_jc, v_c, v_jc`` (measured values,
    no ``y_*`` columns) renamed to ``y_*``; any other log unchanged."""
    if all(n in cols for n in TRUE_STATE) and not any(n in cols for n in MEASURED):
        return {MEASURED[TRUE_STATE.index(k)] if k in TRUE_STATE else k: v for k, v in cols.items()}
    return cols


def positions(cols: dict) -> tuple[str, str]:
    """The position columns a metric of the log uses: the true ones when the log has them (a
    simulation), else the measured ones (a harness or rig log)."""
    if "x_c" in cols and "x_jc" in cols:
        return "x_c", "x_jc"
    return "y_x_c", "y_x_jc"


def measured_positions(cols: dict) -> tuple[str, str] | None:
    """The position columns a fit to measurements (identification) uses: the measured ones
    (``y_x_c, y_x_jc``) when the log has them; in a log without any measured position, the
    true-position names ``x_c, x_jc``, read as what the encoders gave. That is a rig log
    written by other software (a QUARC or Simulink model, a CSV of another tool, mapped with
    ``--columns``): it records the encoder positions of both carts and the commanded voltage,
    and no true state, which only a simulator knows. ``None`` when neither pair is complete
    (or the measured pair is incomplete)."""
    if all(n in cols for n in MEASURED_POSITIONS):
        return MEASURED_POSITIONS
    if all(n in cols for n in TRUE_POSITIONS) and not any(n in cols for n in MEASURED_POSITIONS):
        return TRUE_POSITIONS
    return None


def c_header() -> str:
    """``lfjc_log_schema.h``: the harness layout as an X-macro list, column indices and the
    CSV header, for ``firmware_harness/src/runlog.c`` and ``loop.c``."""
    cols = [COLUMNS[n] for n in MEASURED_LAYOUT + HARNESS_TAIL]

    def q(s):
        if any(ch in s for ch in '"\\\n') or not s.isprintable():
            raise ValueError(f"{s!r} cannot be a plain C string")
        return f'"{s}"'

    xs = " \\\n".join(f"    X({c.name.upper()}, {q(c.name)}, {q(c.unit)}, {q(c.meaning)}, {q(c.fmt)})"
                      for c in cols)
    idx = "\n".join(f"    LFJC_LOG_{c.name.upper()} = {i}," for i, c in enumerate(cols))
    return f"""/* Generated by `lfjc codegen`: the run-log schema of the harness (lfjc/core/log_schema.py).
 * Do not edit: change lfjc/core/log_schema.py and regenerate. */
#ifndef LFJC_LOG_SCHEMA_H
#define LFJC_LOG_SCHEMA_H

/* The fixed columns of a harness log, in CSV order, before the controller's diagnostics:
 * X(ID, name, unit, meaning, printf format). Positions and velocities are what the loop
 * measured (y_*); only a simulator logs the true state (x_c, ...). */
#define LFJC_LOG_COLUMNS(X) \\
{xs}

enum {{
{idx}
    LFJC_LOG_NFIXED = {len(cols)}
}};

/* Header of the fixed columns. */
#define LFJC_LOG_HEADER "{','.join(c.name for c in cols)}"
/* Format of a diagnostic column, and of every column with --log-precision full. */
#define LFJC_LOG_DIAG_FORMAT "%.{DIGITS}g"
#define LFJC_LOG_FULL_FORMAT "%.{FULL_DIGITS}g"
#define LFJC_LOG_DIAG_UNIT "{DIAG_UNIT}"
#define LFJC_LOG_DIAG_MEANING "{DIAG_MEANING}"

#endif /* LFJC_LOG_SCHEMA_H */
"""
