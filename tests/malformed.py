"""A generated corpus of malformed inputs to the ``lfjc`` command line: logs, configs and
invocations. Each case must end with exit code 2, exactly one stderr line starting
``lfjc: error:``, nothing on stdout and no file created (``tests/test_bad_inputs.py``).

A case is an argument vector with ``{d}`` standing for the case's own empty directory, and
the files to create there first: text or bytes, or the markers ``FIFO`` / ``DIR``. Paths
outside ``{d}`` (``/dev/zero``, ``/proc/...``) are used as they are.

Configs are the default config with one value changed; the out-of-range ones are generated
from the bounds in ``lfjc.core.config`` (one just below, one just above, for every bounded
value), so a bound added there is exercised here without editing this file.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field

FIFO = object()
DIR = object()

HEADER = "t,r,x_c,x_jc,v_c,v_jc,u,y_x_c,y_x_jc"
N_ROWS = 300  # identify needs at least 200 samples


@dataclass
class Case:
    kind: str                 # "log", "config" or "cli"
    name: str
    argv: list
    files: dict = field(default_factory=dict)
    needle: str = ""          # a substring the error line must contain


def valid_log_lines(T_s: float = 1e-3, n: int = N_ROWS) -> list[str]:
    """A well-formed log (the base every malformed log damages): a slow sine, consistent
    columns, a uniform time step, a line end after every line."""
    lines = [HEADER + "\n"]
    for k in range(n):
        t = k * T_s
        r = 0.02 * math.sin(2 * math.pi * 0.2 * t)
        xc, xjc = 0.9 * r, 0.8 * r
        v = 0.02 * 2 * math.pi * 0.2 * math.cos(2 * math.pi * 0.2 * t)
        u = 3.0 * r / 0.02
        vals = [t, r, xc, xjc, v, 0.9 * v, u, xc, xjc]
        lines.append(",".join(repr(float(x)) for x in vals) + "\n")
    return lines


def _set_cell(lines, row, col, text):
    out = list(lines)
    cells = out[row].rstrip("\n").split(",")
    cells[col] = text
    out[row] = ",".join(cells) + "\n"
    return out


def log_variants() -> list[tuple[str, object, str]]:
    """(name, content, needle) of malformed logs refused by every reader."""
    base = valid_log_lines()
    j = "".join
    v = []
    v.append(("empty", "", "empty file"))
    v.append(("header_only", base[0], "fewer than two samples"))
    v.append(("one_row", j(base[:2]), "fewer than two samples"))
    v.append(("blank_lines_only", base[0] + "\n\n\n", "fewer than two samples"))
    v.append(("wrong_header", "time,r,x_c\n" + j(base[1:]), "header must start"))
    v.append(("header_order", "t,r,x_jc,x_c,v_c,v_jc,u,y_x_c,y_x_jc\n" + j(base[1:]), "header must start"))
    v.append(("bom", "\ufeff" + j(base), "line 1"))
    v.append(("dup_extra", "t,r,x_c,x_jc,v_c,v_jc,u,y_x_c,y_x_c\n" + j(base[1:]), "appears twice"))
    v.append(("dup_required", "t,r,x_c,x_jc,v_c,v_jc,u,x_c,y_x_jc\n" + j(base[1:]), "appears twice"))
    v.append(("dup_t", "t,r,x_c,x_jc,v_c,v_jc,u,t,y_x_jc\n" + j(base[1:]), "appears twice"))
    v.append(("name_space", "t,r,x_c,x_jc,v_c,v_jc,u,y x_c,y_x_jc\n" + j(base[1:]), "not a plain name"))
    v.append(("name_empty", "t,r,x_c,x_jc,v_c,v_jc,u,,y_x_jc\n" + j(base[1:]), "not a plain name"))
    v.append(("name_digit", "t,r,x_c,x_jc,v_c,v_jc,u,1a,y_x_jc\n" + j(base[1:]), "not a plain name"))
    v.append(("name_nonascii", "t,r,x_c,x_jc,v_c,v_jc,u,y_\u00e9,y_x_jc\n" + j(base[1:]), "line 1"))
    # cells that Python's float() accepts but a log must not hold
    for nm, text in [("underscore", "1_000"), ("arabic_indic", "\u0661"), ("fullwidth", "\uff11"),
                     ("devanagari", "\u0967.5"), ("space_lead", " 0.5"), ("space_trail", "0.5 "),
                     ("tab", "\t0.5"), ("hex", "0x10"), ("nan_word", "nan"), ("NaN", "NaN"),
                     ("inf_word", "inf"), ("minus_inf", "-inf"), ("Infinity", "Infinity"),
                     ("overflow_1e999", "1e999"), ("minus_1e999", "-1e999")]:
        v.append((f"cell_{nm}", j(_set_cell(base, 100, 2, text)), "line 101"))
    # cells that float() refuses too
    for nm, text in [("empty_cell", ""), ("letters", "abc"), ("exp_only", "e5"), ("dangling_exp", "1e"),
                     ("double_sign", "--1"), ("two_dots", "1.2.3"), ("plus_minus", "+-1"),
                     ("superscript", "\u00b2"), ("infinity_sign", "\u221e"), ("comma_decimal", "0;5"),
                     ("quoted", '"0.5"'), ("nul", "0\x005")]:
        v.append((f"cell_{nm}", j(_set_cell(base, 100, 2, text)), "line 101"))
    v.append(("nan_in_t", j(_set_cell(base, 50, 0, "nan")), "line 51"))
    v.append(("nan_in_u", j(_set_cell(base, 50, 6, "nan")), "column u"))
    v.append(("inf_in_r", j(_set_cell(base, 50, 1, "inf")), "column r"))
    v.append(("time_repeats", j(_set_cell(base, 60, 0, base[59].split(",")[0])), "line 61: time does not increase"))
    v.append(("time_backwards", j(_set_cell(base, 60, 0, "-1.0")), "line 61: time does not increase"))
    v.append(("few_fields", j(base[:40]) + "0.039,0,0\n" + j(base[41:]), "line 41: expected 9 fields"))
    v.append(("many_fields", j(base[:40]) + base[40].rstrip("\n") + ",0\n" + j(base[41:]), "line 41: expected"))
    v.append(("trailing_comma", j(base[:40]) + base[40].rstrip("\n") + ",\n" + j(base[41:]), "line 41"))
    v.append(("semicolons", j(base[:40]) + base[40].replace(",", ";") + j(base[41:]), "line 41"))
    v.append(("long_line", j(base[:10]) + "1" * 70000 + "\n" + j(base[11:]), "line 11: longer than"))
    v.append(("binary", b"\x89PNG\r\n\x1a\n" + bytes(range(256)) * 4, "line 1"))
    v.append(("latin1_bytes", (HEADER + "\n").encode() + b"0,0,0,0,0,0,0,\xe9,0\n" + j(base[2:]).encode(), "line 2"))
    v.append(("utf16", j(base).encode("utf-16"), "line 1"))
    return v


def analyze_only_variants() -> list[tuple[str, object, str]]:
    """Logs a reader accepts whose metrics overflow (identification does not integrate them
    and refuses them for their length)."""
    v = []
    v.append(("huge_values_itae", HEADER + "\n0,0,1e308,0,0,0,0,0,0\n0.001,-1e308,1e308,0,0,0,0,0,0\n"
              "0.002,-1e308,1e308,0,0,0,0,0,0\n", "not finite"))
    v.append(("huge_u_rms", HEADER + "\n0,0,0,0,0,0,1e200,0,0\n0.001,0,0,0,0,0,1e200,0,0\n", "rms_u is not finite"))
    v.append(("huge_t_itae", HEADER + "\n0,0,1,0,0,0,0,0,0\n1e300,0,1e10,0,0,0,0,0,0\n", "not finite"))
    return v


def identify_only_variants() -> list[tuple[str, object, str]]:
    """Logs that are fine for ``analyze`` but not for identification."""
    base = valid_log_lines()
    j = "".join
    return [
        ("no_final_newline", j(base)[:-1], "no line end"),
        ("cut_mid_number", j(base)[:-4], "no line end"),
        ("too_short", j(base[:150]), "samples"),
        ("missing_sample", j(base[:120] + base[121:]), "time step"),
        ("period_2ms", j(valid_log_lines(2e-3)), "T_s = 0.002"),
        ("period_0p5ms", j(valid_log_lines(5e-4)), "T_s = 0.0005"),
        ("nan_position", j(_set_cell(base, 70, 7, "nan")), "line 71: non-finite position"),
    ]


SPECIAL_INPUTS = [  # (name, path or marker, needle)
    ("dev_zero", "/dev/zero", "not a regular file"),
    ("dev_null", "/dev/null", "not a regular file"),
    ("fifo", FIFO, "not a regular file"),
    ("directory", DIR, "directory"),
    ("missing", None, "no such file"),
]


def _log_cases() -> list[Case]:
    cases = []
    for name, content, needle in log_variants():
        files = {"in.csv": content}
        cases.append(Case("log", f"analyze/{name}", ["analyze", "{d}/in.csv", "--json", "--plot", "{d}/p.png"],
                          files, needle))
        cases.append(Case("log", f"identify/{name}", ["identify", "{d}/in.csv", "--out", "{d}/id.toml"],
                          files, needle))
    for name, content, needle in analyze_only_variants():
        cases.append(Case("log", f"analyze/{name}", ["analyze", "{d}/in.csv", "--json"], {"in.csv": content},
                          needle))
    for name, content, needle in identify_only_variants():
        cases.append(Case("log", f"identify/{name}", ["identify", "{d}/in.csv", "--out", "{d}/id.toml"],
                          {"in.csv": content}, needle))
    for name, what, needle in SPECIAL_INPUTS:
        files, path = _special(what, "in.csv")
        cases.append(Case("log", f"analyze/{name}", ["analyze", path, "--json"], files, needle))
        cases.append(Case("log", f"identify/{name}", ["identify", path, "--out", "{d}/id.toml"], files, needle))
    return cases


def _special(what, name):
    if isinstance(what, str):
        return {}, what
    if what is None:
        return {}, "{d}/" + name
    return {name: what}, "{d}/" + name


# --- configs ------------------------------------------------------------------------------

def edit_config(text: str, section: str, key: str, value) -> str:
    """``text`` with ``key = value`` in ``[section]`` (``value`` as TOML text, ``None``:
    the line removed)."""
    out, cur, done = [], None, False
    for line in text.splitlines():
        m = re.match(r"\[(\w+)\]", line)
        if m:
            cur = m.group(1)
        if cur == section and not done and re.match(rf"{re.escape(key)}\s*=", line):
            line = "" if value is None else f"{key} = {value}"
            done = True
        out.append(line)
    if not done:
        raise KeyError(f"{section}.{key} not in the config")
    return "\n".join(out) + "\n"


def _toml(v) -> str:
    return str(v) if isinstance(v, int) else repr(float(v))


def bound_violations():
    """(section, key, value text, needle) just outside every bound in lfjc.core.config."""
    from lfjc.core.config import SECTIONS

    out = []
    for sec, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            b = f.metadata.get("bounds")
            if b is None:
                continue
            lo, hi, lo_open = b
            is_int = f.type in (int, "int")
            if is_int:
                below, above = lo - 1, hi + 1
            else:
                below = lo if lo_open else lo - 0.5 * max(abs(lo), 1e-3 if lo == 0 else abs(lo))
                above = hi + 0.5 * abs(hi)
            out.append((sec, f.name, _toml(below), "below"))
            out.append((sec, f.name, _toml(above), "above"))
    return out


def config_variants(default_text: str) -> list[tuple[str, object, str]]:
    """(name, config text or bytes, needle)."""
    from lfjc.core.config import TwoLoopGains
    e = lambda *a: edit_config(default_text, *a)  # noqa: E731
    # keys the default config computes (c2, c4 with damping = "critical") are given in a
    # "free" config to test their bounds
    derived = {("two_loop", k) for k in TwoLoopGains.DERIVED["critical"]}
    free = edit_config(default_text, "two_loop", "damping", '"free"').replace(
        "[two_loop]\n", "[two_loop]\n" + "".join(f"{k} = 1.0\n" for _, k in sorted(derived)), 1)
    ef = lambda *a: edit_config(free, *a)  # noqa: E731
    v = [(f"{s}.{k}={val}", (ef if (s, k) in derived else e)(s, k, val), f"[{s}].{k}")
         for s, k, val, _ in bound_violations()]
    v += [
        # the cases of issue 14 and other single values
        ("offset=1e300", e("reference", "offset", "1e300"), "[reference].offset"),
        ("C_hat_max_o=1e300", e("agdi", "C_hat_max_o", "1e300"), "[agdi].C_hat_max_o"),
        ("C_hat_max_i=1e300", e("agdi", "C_hat_max_i", "1e300"), "[agdi].C_hat_max_i"),
        ("rk4_substeps=1e9", e("sampling", "rk4_substeps", "1000000000"), "[sampling].rk4_substeps"),
        ("rk4_substeps=float", e("sampling", "rk4_substeps", "1e9"), "expected an integer"),
        ("sample_rate=1e7", e("sampling", "sample_rate", "1e7"), "[sampling].sample_rate"),
        ("sample_rate=2", e("sampling", "sample_rate", "2"), "[sampling].sample_rate"),
        ("duration=1e7", e("reference", "duration", "1e7"), "[reference].duration"),
        ("dac_bits=1e20", e("hardware", "dac_bits", "1e20"), "expected an integer"),
        ("dac_bits=2000", e("hardware", "dac_bits", "2000"), "[hardware].dac_bits"),
        ("dac_bits=huge_int", e("hardware", "dac_bits", "100000000000000000000"), "[hardware].dac_bits"),
        ("K_s=nan", e("plant", "K_s", "nan"), "must be finite"),
        ("K_s=inf", e("plant", "K_s", "inf"), "must be finite"),
        ("K_s=-inf", e("plant", "K_s", "-inf"), "must be finite"),
        ("K_s=string", e("plant", "K_s", '"stiff"'), "expected a number"),
        ("K_s=bool", e("plant", "K_s", "true"), "expected a number"),
        ("K_s=array", e("plant", "K_s", "[363.0]"), "expected a number"),
        ("discrete=1", e("lqr", "discrete", "1"), "expected true or false"),
        ("prefilter=bogus", e("two_loop", "prefilter", '"bogus"'), "must be one of"),
        ("damping=bogus", e("two_loop", "damping", '"bogus"'), "[two_loop].damping: must be one of"),
        ("damping_missing", e("two_loop", "damping", None), "[two_loop].damping: missing key"),
        ("c2_given_when_critical", default_text.replace("[two_loop]\n", "[two_loop]\nc2 = 2631.18\n", 1),
         "[two_loop].c2: computed from c1"),
        ("c2_missing_when_free", ef("two_loop", "c2", None), "[two_loop].c2: missing key"),
        ("boundary=sign", e("agdi", "boundary", '"sign"'), "must be one of"),
        ("deviation=int", e("two_loop", "deviation", "1"), "expected a string"),
        ("position_factor=5", e("two_loop", "prefilter_position_factor", "5.0"), "prefilter_position_factor"),
        ("position_factor=0", e("two_loop", "prefilter_position_factor", "0.0"), "prefilter_position_factor"),
        # values fine alone, refused together
        ("cutoff_above_nyquist", e("sampling", "sample_rate", "900.0").replace(
            "cutoff_hz = 50.0", "cutoff_hz = 499.0"), "[velocity_filter].cutoff_hz"),
        ("sample_rate_100_cutoff_50", e("sampling", "sample_rate", "100.0"), "[velocity_filter].cutoff_hz"),
        ("amplitude_plus_offset", e("reference", "offset", "0.29"), "[reference].amplitude"),
        ("amplitude_beyond_limit", e("limits", "position_limit", "0.015"), "[reference].amplitude"),
        ("samples_budget", e("sampling", "sample_rate", "10000.0").replace("duration = 10.0", "duration = 3600.0"),
         "[reference].duration"),
        ("plant_steps_budget", e("sampling", "rk4_substeps", "64").replace("duration = 10.0", "duration = 3000.0"),
         "[reference].duration"),
        ("spring_above_nyquist", e("plant", "K_s", "1e5").replace("m_jc = 0.40", "m_jc = 0.01"), "Nyquist"),
        ("rk4_unstable", e("plant", "K_s", "1e5").replace("m_jc = 0.40", "m_jc = 0.05").replace(
            "rk4_substeps = 4", "rk4_substeps = 1"), "[sampling].rk4_substeps"),
        ("twin_mismatch_above_nyquist", e("plant", "K_s", "2e4").replace("m_jc = 0.40", "m_jc = 0.02").replace(
            "mismatch_K_s = 1.0", "mismatch_K_s = 10.0").replace("mismatch_m_jc = 1.0", "mismatch_m_jc = 0.1"),
         "as the [twin] simulates it"),
        ("twin_friction_stiff", e("twin", "coulomb_c", "100.0").replace(
            "coulomb_velocity = 0.002", "coulomb_velocity = 1e-6"), "[sampling].rk4_substeps"),
        ("voltage_above_dac", e("limits", "voltage_limit", "12.0"), "exceeds [hardware].dac_range"),
        ("C_hat0_above_max", e("agdi", "C_hat0_o", "3.0"), "must not exceed C_hat_max_o"),
        # structure
        ("missing_key", e("plant", "K_s", None), "[plant].K_s: missing key"),
        ("unknown_key", default_text.replace("[plant]\n", "[plant]\nK_spring = 3.0\n"), "unknown key"),
        ("unknown_section", default_text + "\n[plnat]\nx = 1\n", "unknown section"),
        ("missing_section", re.sub(r"\[lqr\][^\[]*", "", default_text), "[lqr]: missing section"),
        ("top_level_key", "extra = 1\n" + default_text, "[extra]: unknown section"),
        ("section_not_table", "limits = 3\n" + re.sub(r"\[limits\][^\[]*", "", default_text),
         "[limits]: expected a table"),
        ("value_is_table", default_text.replace("[limits]\nvoltage_limit", "[limits.voltage_limit]\nx", 1),
         "[limits].voltage_limit: expected a number"),
        ("duplicate_key", default_text.replace("[plant]\n", "[plant]\nK_s = 1.0\n"), "not valid TOML"),
        ("invalid_toml", default_text + "\nthis is not toml\n", "not valid TOML"),
        ("empty", "", "missing section"),
        ("not_utf8", default_text.encode() + b"# \xff\xfe\n", "not UTF-8"),
        ("nul_byte", default_text + "\x00", "not valid TOML"),
        ("too_big", default_text + ("# padding\n" * 120_000), "bytes"),
    ]
    return v


def _config_cases(default_text: str) -> list[Case]:
    cases = []
    for name, content, needle in config_variants(default_text):
        files = {"c.toml": content}
        cases.append(Case("config", f"simulate/{name}", ["simulate", "--controller", "agdi", "--reference",
                                                           "square", "--config", "{d}/c.toml", "--out",
                                                           "{d}/o.csv"], files, needle))
        cases.append(Case("config", f"codegen/{name}", ["codegen", "--config", "{d}/c.toml", "--out", "{d}/gen"],
                          files, needle))
    for name, what, needle in SPECIAL_INPUTS:
        files, path = _special(what, "c.toml")
        cases.append(Case("config", f"simulate/{name}", ["simulate", "--controller", "lqr", "--reference", "sine",
                                                           "--config", path, "--out", "{d}/o.csv"], files, needle))
        cases.append(Case("config", f"codegen/{name}", ["codegen", "--config", path, "--out", "{d}/gen"],
                          files, needle))
    return cases


# --- invocations --------------------------------------------------------------------------

def _cli_cases(default_text: str) -> list[Case]:
    log = {"in.csv": "".join(valid_log_lines())}
    sim = ["simulate", "--controller", "lqr", "--reference", "sine"]
    c = []

    def add(name, argv, needle="", files=None):
        c.append(Case("cli", name, argv, dict(files or {}), needle))

    # output files: suffix, directory, missing parent, unwritable, empty
    add("simulate/out_dir", sim + ["--out", "{d}/sub"], "is a directory", {"sub": DIR})
    add("simulate/out_dir_csv", sim + ["--out", "{d}/sub.csv"], "is a directory", {"sub.csv": DIR})
    add("identify/out_dir_toml", ["identify", "{d}/in.csv", "--out", "{d}/sub.toml"], "is a directory",
        {**log, "sub.toml": DIR})
    add("simulate/out_trailing_slash", sim + ["--out", "{d}/x/"], "expected a file name")
    add("simulate/out_empty", sim + ["--out", ""], "empty path")
    add("simulate/out_suffix", sim + ["--out", "{d}/o.txt"], ".csv")
    add("simulate/out_proc", sim + ["--out", "/proc/lfjc-x.csv"], "cannot write")
    add("simulate/out_missing_parent", sim + ["--out", "{d}/no/o.csv"], "does not exist")
    add("simulate/out_parent_is_file", sim + ["--out", "{d}/f.csv/o.csv"], "not a directory", {"f.csv": "x"})
    add("simulate/out_fifo", sim + ["--out", "{d}/o.csv"], "not a regular file", {"o.csv": FIFO})
    add("simulate/plot_xyz", sim + ["--out", "{d}/o.csv", "--plot", "{d}/p.xyz"], ".png")
    add("simulate/plot_toml", sim + ["--out", "{d}/o.csv", "--plot", "{d}/p.toml"], ".png")
    add("simulate/plot_dir", sim + ["--out", "{d}/o.csv", "--plot", "{d}/sub"], "is a directory", {"sub": DIR})
    add("simulate/plot_empty", sim + ["--out", "{d}/o.csv", "--plot", ""], "empty path")
    add("simulate/plot_proc", sim + ["--out", "{d}/o.csv", "--plot", "/proc/p.png"], "cannot write")
    add("analyze/plot_toml", ["analyze", "{d}/in.csv", "--plot", "{d}/x.toml"], ".png", log)
    add("analyze/plot_dir", ["analyze", "{d}/in.csv", "--plot", "{d}/sub"], "is a directory", {**log, "sub": DIR})
    add("analyze/plot_xyz", ["analyze", "{d}/in.csv", "--plot", "{d}/x.xyz"], ".png", log)
    add("analyze/plot_proc", ["analyze", "{d}/in.csv", "--plot", "/proc/x.png"], "cannot write", log)
    add("identify/out_dir", ["identify", "{d}/in.csv", "--out", "{d}/sub"], "is a directory", {**log, "sub": DIR})
    add("identify/out_empty", ["identify", "{d}/in.csv", "--out", ""], "empty path", log)
    add("identify/out_proc", ["identify", "{d}/in.csv", "--out", "/proc/x.toml"], "cannot write", log)
    add("identify/out_suffix", ["identify", "{d}/in.csv", "--out", "{d}/x.csv"], ".toml", log)
    add("identify/out_missing_parent", ["identify", "{d}/in.csv", "--out", "{d}/no/x.toml"], "does not exist", log)
    add("identify/interval_0", ["identify", "{d}/in.csv", "--out", "{d}/x.toml", "--interval", "0"], "--interval", log)
    add("identify/max_iter_x", ["identify", "{d}/in.csv", "--out", "{d}/x.toml", "--max-iter", "x"], "--max-iter", log)
    add("tune/out_proc", ["tune", "--controller", "lqr", "--out", "/proc/x.toml"], "cannot write")
    add("tune/out_suffix", ["tune", "--controller", "lqr", "--out", "{d}/x.txt"], ".toml")
    add("tune/twin_fifo", ["tune", "--controller", "lqr", "--path", "twin", "--twin", "{d}/t.toml", "--out",
                           "{d}/x.toml"], "not a regular file", {"t.toml": FIFO})
    add("compare/out_proc", ["compare", "--out", "/proc/nope"], "cannot write")
    add("compare/out_file", ["compare", "--out", "{d}/f"], "not a directory", {"f": "x"})
    add("compare/out_under_file", ["compare", "--out", "{d}/f/sub"], "not a directory", {"f": "x"})
    add("compare/out_empty", ["compare", "--out", ""], "empty path")
    add("tuned_compare/out_proc", ["tuned-compare", "--lqr", "{d}/c.toml", "--gdi", "{d}/c.toml", "--agdi",
                                   "{d}/c.toml", "--out", "/proc/nope"], "cannot write", {"c.toml": default_text})
    add("tuned_compare/lqr_fifo", ["tuned-compare", "--lqr", "{d}/f.toml", "--gdi", "{d}/c.toml", "--agdi",
                                   "{d}/c.toml", "--out", "{d}/o"], "not a regular file",
        {"c.toml": default_text, "f.toml": FIFO})
    add("montecarlo/out_file", ["montecarlo", "--out", "{d}/f", "--runs", "2"], "not a directory", {"f": "x"})
    add("montecarlo/out_proc", ["montecarlo", "--out", "/proc/nope", "--runs", "2"], "cannot write")
    add("montecarlo/twin_devzero", ["montecarlo", "--out", "{d}/o", "--twin", "/dev/zero"], "not a regular file")
    add("montecarlo/runs_0", ["montecarlo", "--out", "{d}/o", "--runs", "0"], "--runs")
    add("montecarlo/spread_1", ["montecarlo", "--out", "{d}/o", "--spread", "1"], "--spread")
    add("twin_compare/out_file", ["twin-compare", "--out", "{d}/f"], "not a directory", {"f": "x"})
    add("twin_compare/twin_dir", ["twin-compare", "--out", "{d}/o", "--twin", "{d}/sub"], "directory", {"sub": DIR})
    add("twin_compare/twin_missing", ["twin-compare", "--out", "{d}/o", "--twin", "{d}/none.toml"], "no such file")
    add("codegen/out_file", ["codegen", "--out", "{d}/f"], "not a directory", {"f": "x"})
    add("codegen/out_proc", ["codegen", "--out", "/proc/lfjc-gen"], "cannot write")
    add("codegen/controllers_bad", ["codegen", "--out", "{d}/g", "--controllers", "lqr,pid"], "--controllers")
    add("demo/out_file", ["demo", "--out", "{d}/f"], "not a directory", {"f": "x"})
    add("demo/out_proc", ["demo", "--out", "/proc/lfjc-demo"], "cannot write")
    run = ["run", "--daq", "sim", "--controller", "lqr", "--reference", "sine", "--duration", "0.1", "--fast"]
    add("run/log_proc", run + ["--log", "/proc/x.csv"], "cannot write")
    add("run/log_dir", run + ["--log", "{d}/sub"], "is a directory", {"sub": DIR})
    add("run/log_suffix", run + ["--log", "{d}/x.log"], ".csv")
    add("run/sidecar_dir", run + ["--log", "{d}/x.csv"], "sidecar", {"x.csv.json": DIR})
    pil = ["pil", "--controller", "lqr", "--reference", "sine", "--duration", "0.1"]
    add("pil/log_dir", pil + ["--log", "{d}/sub"], "is a directory", {"sub": DIR})
    add("pil/log_proc", pil + ["--log", "/proc/x.csv"], "cannot write")
    # numbers beyond the config's bounds and budgets
    add("simulate/duration_1e400", sim + ["--duration", "1e400", "--out", "{d}/o.csv"], "--duration")
    add("simulate/duration_tiny", sim + ["--duration", "1e-9", "--out", "{d}/o.csv"], "--duration")
    add("simulate/duration_hour_plus", sim + ["--duration", "3601", "--out", "{d}/o.csv"], "--duration")
    add("simulate/frequency_1e9", sim + ["--frequency", "1e9", "--out", "{d}/o.csv"], "--frequency")
    add("simulate/amplitude_5", sim + ["--amplitude", "5", "--out", "{d}/o.csv"], "--amplitude")
    add("simulate/amplitude_underscore", sim + ["--amplitude", "0.0_1", "--out", "{d}/o.csv"], "--amplitude")
    add("simulate/budget_10khz", sim + ["--duration", "3600", "--config", "{d}/c.toml", "--out", "{d}/o.csv"],
        "--duration", {"c.toml": edit_config(default_text, "sampling", "sample_rate", "10000.0")})
    add("run/amplitude_beyond_limit", run[:-3] + ["--amplitude", "0.35", "--duration", "1", "--log", "{d}/x.csv"],
        "--amplitude")
    add("pil/frequency_50", pil + ["--frequency", "50", "--log", "{d}/x.csv"], "--frequency")
    add("sensitivity/duration_tiny", ["sensitivity", "--controller", "lqr", "--reference", "sine",
                                      "--duration", "1e-6"], "--duration")
    # logs in other layouts (.mat, --columns) and the option spellings of the CLI conventions
    mats = _mat_files()
    ana = ["analyze", "{d}/in.mat"]
    add("analyze/mat_v73", ana, "v7.3", {"in.mat": mats["v73"]})
    add("analyze/mat_junk", ana, "not a readable MATLAB", {"in.mat": b"MATLAB 5.0 MAT-file" + bytes(200)})
    add("analyze/mat_text", ana, "not a readable MATLAB", {"in.mat": "t,r\n0,0\n"})
    add("analyze/mat_fifo", ana, "not a regular file", {"in.mat": FIFO})
    add("analyze/mat_dir", ana, "is a directory", {"in.mat": DIR})
    add("analyze/mat_unnamed_matrix", ana, "--columns", {"in.mat": mats["quarc"]})
    add("analyze/mat_nonfinite", ana, "non-finite value in x_c", {"in.mat": mats["nan"]})
    add("analyze/mat_time_back", ana, "time does not increase", {"in.mat": mats["time_back"]})
    add("analyze/mat_lengths", ana, "samples, the time has", {"in.mat": mats["lengths"]})
    add("analyze/mat_missing_row", ana + ["--columns", "r=data:2,x_c=data:3,x_jc=data:4,u=data:9"],
        "no row/column 9 of data", {"in.mat": mats["quarc"]})
    add("identify/mat_short", ["identify", "{d}/in.mat", "--save-config", "{d}/x.toml"], "need at least",
        {"in.mat": mats["named"]})
    csvmap = ["analyze", "{d}/in.csv", "--columns"]
    add("analyze/columns_syntax", csvmap + ["x_c"], "NAME=SOURCE", log)
    add("analyze/columns_unknown_name", csvmap + ["speed=v_c"], "unknown name", log)
    add("analyze/columns_factor", csvmap + ["t=t,x_c=x_c*abc"], "FACTOR", log)
    add("analyze/columns_no_such_column", csvmap + ["t=t,r=r,x_c=cart,x_jc=x_jc,u=u"], "no column 'cart'", log)
    add("analyze/columns_k_on_csv", csvmap + ["t=t,r=r,x_c=data:2,x_jc=x_jc,u=u"], "VAR:K", log)
    add("analyze/columns_no_t", csvmap + ["r=r,x_c=x_c,x_jc=x_jc,u=u"], "must map t", log)
    add("analyze/columns_missing_u", csvmap + ["t=t,r=r,x_c=x_c,x_jc=x_jc"], "no u signal", log)
    add("analyze/columns_scaled_time_back", csvmap + ["t=t*-1,r=r,x_c=x_c,x_jc=x_jc,u=u"],
        "time does not increase", log)
    add("simulate/log_missing", sim, "--log")
    add("simulate/log_suffix", sim + ["--log", "{d}/o.txt"], ".mat")
    add("simulate/log_dir_mat", sim + ["--log", "{d}/sub.mat"], "is a directory", {"sub.mat": DIR})
    add("simulate/dpi_0", sim + ["--log", "{d}/o.csv", "--dpi", "0"], "--dpi")
    add("compare/format_bmp", ["compare", "--out", "{d}/o", "--format", "bmp"], "--format")
    add("identify/save_config_missing", ["identify", "{d}/in.csv"], "--save-config", log)
    add("identify/validate_missing", ["identify", "{d}/in.csv", "--save-config", "{d}/x.toml", "--validate",
                                      "{d}/none.csv"], "no such file", log)
    add("identify/plot_suffix", ["identify", "{d}/in.csv", "--save-config", "{d}/x.toml", "--plot", "{d}/p.txt"],
        ".png", log)
    add("tune/sensor_rig", ["tune", "--controller", "lqr", "--sensor", "rig", "--save-config", "{d}/x.toml"],
        "--sensor")
    add("tune/scenario_missing", ["tune", "--controller", "lqr", "--sensor", "twin", "--scenario", "{d}/no.toml",
                                  "--save-config", "{d}/x.toml"], "no.toml")
    add("sensitivity/sensor_rig", ["sensitivity", "--controller", "lqr", "--reference", "sine", "--sensor", "rig"],
        "--sensor")
    add("unknown_command", ["fly"], "invalid choice")
    add("no_command", [], "required")
    return c


def _mat_files() -> dict:
    """MATLAB files (bytes) for the .mat cases, written by scipy as MATLAB would."""
    import io

    import numpy as np
    import scipy.io as sio

    def mat(d):
        f = io.BytesIO()
        sio.savemat(f, d)
        return f.getvalue()

    t = np.arange(50) * 1e-3
    z = np.zeros(50)
    named = {"t": t, "r": z, "x_c": z, "x_jc": z, "u": z}
    xc_nan = z.copy()
    xc_nan[7] = np.nan
    back = t.copy()
    back[9] = back[8]
    return {"v73": b"MATLAB 7.3 MAT-file, Platform: GLNXA64, HDF5 schema 1.00 .".ljust(128, b" ") + bytes(512),
            "quarc": mat({"data": np.vstack([t, z, z, z, z])}),
            "named": mat(named),
            "nan": mat({**named, "x_c": xc_nan}),
            "time_back": mat({**named, "t": back}),
            "lengths": mat({**named, "u": np.zeros(49)})}


def corpus(default_text: str) -> list[Case]:
    """Every case, logs first."""
    return _log_cases() + _config_cases(default_text) + _cli_cases(default_text)
