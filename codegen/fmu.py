"""Each control law as an FMI 2.0 co-simulation FMU (``lfjc export --fmu``).

What Simulink's FMU Import block, OpenModelica, Dymola and FMPy load: ``lfjc_<law>.fmu``, a
zip of ``modelDescription.xml``, the generated C of the law as ``sources/`` (the very files
of ``generated_c/``, double precision, with the FMI wrapper ``lfjc_<law>_fmu.c``) and a
shared library for this platform under ``binaries/<platform>/``.

The FMU's interface, one sampled controller:

- **inputs** (discrete Real): the measurement ``x_c, x_jc`` (m), ``v_c, v_jc`` (m/s) and the
  reference ``r`` (m) with its derivatives ``r_d1 .. r_d4`` (m/s^k);
- **outputs**: the voltage command ``u`` (V, clamped to the config's limit), the law's
  diagnostics ``diag.<name>`` and ``status`` (the generated step's return code, 0 = ok);
- **parameters**: every gain of the runtime-gain functions (``lfjc_<law>_step_p``) as a
  tunable Real, started at the config's value and checked against the config's rules (the
  same ones ``lfjc run --gains`` applies) before the next step that uses them, and the fixed
  Boolean ``start_at_rest`` (the first sample initialises the law with zero velocities, as
  the harness does on the rig where the first sample has no velocity information);
- the **communication step** is the sample period ``T_s`` of the config, and only that
  (``canHandleVariableCommunicationStepSize = false``): ``fmi2DoStep(t, T_s)`` samples the
  inputs set for time ``t``, runs one step of the law, and ``u`` after it is that step's
  command. The first step initialises the law from its inputs.

A non-finite input, gain or result makes the step return ``fmi2Error`` with ``u = 0`` and a
logged message naming it; so does a gain that breaks a rule, or a step other than ``T_s``.
The binary is compiled with the flags the generated C is verified under
(``-ffp-contract=off``, no fast-math), so the FMU's voltage equals the generated C's to the
last bit (``tests/test_export_fmu.py`` checks it with FMPy).
"""

from __future__ import annotations

import hashlib
import io
import platform
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from lfjc.codegen import CFLAGS
from lfjc.codegen.fmi2_header import HEADER as FMI2_HEADER

INPUTS = (("x_c", "m", "cart position"), ("x_jc", "m", "joint cart position"),
          ("v_c", "m/s", "cart velocity"), ("v_jc", "m/s", "joint cart velocity"),
          ("r", "m", "reference position"), ("r_d1", "m/s", "reference velocity"),
          ("r_d2", "m/s2", "reference acceleration"), ("r_d3", "m/s3", "reference jerk"),
          ("r_d4", "m/s4", "reference snap"))
UNITS = {"m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2}, "m/s3": {"m": 1, "s": -3},
         "m/s4": {"m": 1, "s": -4}, "V": {"kg": 1, "m": 2, "s": -3, "A": -1}, "s": {"s": 1}}
# Compiler flags of the binary: those the generated C is verified with (lfjc.codegen.CFLAGS).
BINARY_FLAGS = ("-O2", "-std=c99", *CFLAGS["exact"], "-fPIC", "-shared", "-fvisibility=hidden")


def platform_dir() -> str | None:
    """The FMI 2.0 name of this platform's binary directory, or None when FMI 2.0 names none."""
    system, machine = platform.system(), platform.machine().lower()
    bits64 = machine in ("x86_64", "amd64")
    if system == "Linux" and bits64:
        return "linux64"
    if system == "Darwin" and bits64:
        return "darwin64"
    if system == "Windows" and bits64:
        return "win64"
    return None


def law_sources(tree: dict[str, bytes], law) -> dict[str, bytes]:
    """The files of a generated tree (``lfjc.codegen.generate``) that one law's C needs."""
    n = law.name
    names = ["lfjc_api.h", f"lfjc_{n}.h", f"lfjc_{n}.c", f"lfjc_{n}_casadi.h", f"lfjc_{n}_casadi.c",
             f"lfjc_{n}_p_casadi.h", f"lfjc_{n}_p_casadi.c"]
    return {name: tree[name] for name in names}


def _variables(law, cfg, p_default):
    """``(name, type, causality, variability, attributes, description)`` in value-reference
    order per type; Real value references: inputs 0-8, u 9, diagnostics, then gains."""
    rows = []
    for name, unit, what in INPUTS:
        rows.append((name, "Real", "input", "discrete", {"start": "0.0", "unit": unit}, what))
    rows.append(("u", "Real", "output", "discrete", {"start": "0.0", "unit": "V"},
                 f"voltage command (V), clamped to +-{cfg.limits.voltage_limit:g} V"))
    for d in law.diag_names:
        rows.append((f"diag.{d}", "Real", "output", "discrete", {"start": "0.0"}, f"diagnostic {d}"))
    for name, value in zip(law.param_names, p_default):
        rows.append((name, "Real", "parameter", "tunable", {"start": repr(float(value))}, f"gain {name}"))
    rows.append(("status", "Integer", "output", "discrete", {"start": "0"},
                 "return code of the last step: 0 ok, 1 evaluation failed, 2 non-finite"))
    rows.append(("sample", "Integer", "output", "discrete", {"start": "0"}, "steps taken"))
    rows.append(("start_at_rest", "Boolean", "parameter", "fixed", {"start": "true"},
                 "initialise the law with zero velocities at the first sample (rig sensing)"))
    names = [r[0] for r in rows]
    if len(set(names)) != len(names):
        raise ValueError(f"{law.name}: FMU variable names collide: {sorted(n for n in names if names.count(n) > 1)}")
    return rows


def model_description(law, cfg, p_default, guid: str, sources) -> str:
    rows = _variables(law, cfg, p_default)
    vr = {"Real": 0, "Integer": 0, "Boolean": 0}
    lines, outputs = [], []
    for index, (name, typ, causality, variability, attrs, what) in enumerate(rows, start=1):
        ref = vr[typ]
        vr[typ] += 1
        initial = ' initial="exact"' if causality == "output" else ""
        a = "".join(f" {k}={quoteattr(v)}" for k, v in attrs.items())
        lines.append(f'    <ScalarVariable name={quoteattr(name)} valueReference="{ref}" '
                     f'causality="{causality}" variability="{variability}"{initial} '
                     f'description={quoteattr(what)}>\n      <{typ}{a}/>\n    </ScalarVariable>')
        if causality == "output":
            outputs.append(f'      <Unknown index="{index}"/>')
    units = "\n".join(f'    <Unit name={quoteattr(u)}><BaseUnit'
                      + "".join(f' {k}="{v}"' for k, v in base.items()) + "/></Unit>"
                      for u, base in UNITS.items())
    files = "\n".join(f'        <File name="{s}"/>' for s in sources)
    T = cfg.sampling.T_s
    return f"""<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="2.0" modelName="lfjc_{law.name}" guid="{guid}"
  description={quoteattr(f"the {law.name} controller of the Linear Flexible Joint Cart, generated by lfjc from config sha256 {cfg.sha256}")}
  generationTool="lfjc export --fmu" variableNamingConvention="structured" numberOfEventIndicators="0">
  <CoSimulation modelIdentifier="lfjc_{law.name}" canHandleVariableCommunicationStepSize="false"
    canBeInstantiatedOnlyOncePerProcess="false" canNotUseMemoryManagementFunctions="true"
    canGetAndSetFMUstate="false" canSerializeFMUstate="false" providesDirectionalDerivative="false">
    <SourceFiles>
{files}
    </SourceFiles>
  </CoSimulation>
  <UnitDefinitions>
{units}
  </UnitDefinitions>
  <LogCategories>
    <Category name="logStatusError" description="a refused call or a failed step"/>
  </LogCategories>
  <DefaultExperiment startTime="0.0" stopTime="{cfg.reference.duration!r}" stepSize="{T!r}"/>
  <ModelVariables>
{chr(10).join(lines)}
  </ModelVariables>
  <ModelStructure>
    <Outputs>
{chr(10).join(outputs)}
    </Outputs>
  </ModelStructure>
</fmiModelDescription>
"""


def wrapper_source(law) -> str:
    """The FMI 2.0 co-simulation entry points around ``lfjc_<law>_init_p``/``_step_p``."""
    n, N = law.name, law.name.upper()
    nd = len(law.diag_names)
    return f"""/* Generated by `lfjc export --fmu`: the {n} controller as an FMI 2.0 co-simulation FMU.
 * Real value references: 0-3 measurement, 4-8 reference, 9 u, 10.. diagnostics, then the
 * gains; Integer 0 status, 1 sample; Boolean 0 start_at_rest. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "lfjc_fmi2.h"
#include "lfjc_{n}.h"

#define NIN 9
#define VR_U 9
#define VR_DIAG 10
#define NDIAG {nd}
#define VR_P (VR_DIAG + NDIAG)
#define NP LFJC_{N}_NP
#define NREAL (VR_P + NP)
#define GUID "@GUID@"

enum phase {{ INSTANTIATED, INITIALIZING, STEPPING, TERMINATED, FAILED }};

typedef struct {{
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    char name[64];
    enum phase phase;
    double in[NIN], u, diag[NDIAG];
    lfjc_real p[NP];
    int gains_changed, started, start_at_rest, status, sample;
    lfjc_{n}_state s;
}} component;

static const lfjc_real P_DEFAULT[NP] = LFJC_{N}_P_DEFAULT;
static const int RULE_FLAGS[NP] = LFJC_{N}_P_RULE_FLAGS;
static const double P_LO[NP] = LFJC_{N}_P_LO;
static const double P_HI[NP] = LFJC_{N}_P_HI;
static const int ORDERED[][2] = LFJC_{N}_P_ORDERED;
static const int SQUARED[][2] = LFJC_{N}_P_SQUARED;
#define SQUARED_RTOL 1e-12 /* lfjc.core.config.SQUARED_RTOL */

static void say(component *c, fmi2Status st, const char *fmt, ...)
{{
    char msg[256];
    va_list ap;
    if (c == NULL || c->logger == NULL)
        return;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    c->logger(c->env, c->name, st, "logStatusError", "%s", msg);
}}

/* A failed step: 0 V out, the instance in its error state. fmt takes a string and two
 * doubles (a format may use fewer: printf ignores the arguments left over). */
static fmi2Status fail(component *c, const char *fmt, const char *what, double a, double b)
{{
    c->u = 0.0;
    c->phase = FAILED;
    say(c, fmi2Error, fmt, what, a, b);
    return fmi2Error;
}}

/* The first gain rule the gains break, as a message; NULL when they keep all. */
static const char *gains_problem(const component *c, char *buf, size_t size)
{{
    int i;
    for (i = 0; i < NP; i++) {{
        double v = (double)c->p[i];
        int f = RULE_FLAGS[i];
        if (!isfinite(v)) {{
            snprintf(buf, size, "gain %s = %g is not finite", lfjc_{n}_param_names[i], v);
            return buf;
        }}
        if ((f & 1) && (v < P_LO[i] || ((f & 2) && v == P_LO[i]) || v > P_HI[i] || ((f & 4) && v == P_HI[i]))) {{
            snprintf(buf, size, "gain %s = %.17g is outside the config's %c%.17g, %.17g%c",
                     lfjc_{n}_param_names[i], v, (f & 2) ? '(' : '[', P_LO[i], P_HI[i], (f & 4) ? ')' : ']');
            return buf;
        }}
    }}
    for (i = 0; i < LFJC_{N}_P_NORDERED; i++)
        if (c->p[ORDERED[i][0]] > c->p[ORDERED[i][1]]) {{
            snprintf(buf, size, "gain %s must not exceed %s", lfjc_{n}_param_names[ORDERED[i][0]],
                     lfjc_{n}_param_names[ORDERED[i][1]]);
            return buf;
        }}
    for (i = 0; i < LFJC_{N}_P_NSQUARED; i++) {{
        double a = (double)c->p[SQUARED[i][0]], b = (double)c->p[SQUARED[i][1]];
        if (fabs(b - a * a / 4) > SQUARED_RTOL * fabs(b)) {{
            snprintf(buf, size, "gain %s must equal %s^2/4 = %.17g (damping = \\"critical\\")",
                     lfjc_{n}_param_names[SQUARED[i][1]], lfjc_{n}_param_names[SQUARED[i][0]], a * a / 4);
            return buf;
        }}
    }}
    return NULL;
}}

static component *valid(fmi2Component c_, const char *fn)
{{
    (void)fn; /* an instance is the importer's pointer: nothing to check it against */
    return (component *)c_;
}}

static fmi2Status refuse(component *c, const char *fn, const char *why)
{{
    say(c, fmi2Error, "%s: %s", fn, why);
    return fmi2Error;
}}

static void reset(component *c)
{{
    int i;
    c->phase = INSTANTIATED;
    for (i = 0; i < NIN; i++)
        c->in[i] = 0.0;
    c->u = 0.0;
    for (i = 0; i < NDIAG; i++)
        c->diag[i] = 0.0;
    memcpy(c->p, P_DEFAULT, sizeof c->p);
    c->gains_changed = 1;
    c->started = 0;
    c->start_at_rest = 1;
    c->status = 0;
    c->sample = 0;
}}

LFJC_FMI2_API(const char *) fmi2GetTypesPlatform(void) {{ return "default"; }}
LFJC_FMI2_API(const char *) fmi2GetVersion(void) {{ return "2.0"; }}

LFJC_FMI2_API(fmi2Status) fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{{
    (void)c; (void)on; (void)n; (void)cat;
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Component) fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String where,
                                             const fmi2CallbackFunctions *f, fmi2Boolean visible,
                                             fmi2Boolean logging)
{{
    component *c;
    (void)where; (void)visible; (void)logging;
    if (f == NULL || type != fmi2CoSimulation || guid == NULL || strcmp(guid, GUID) != 0) {{
        if (f != NULL && f->logger != NULL)
            f->logger(f->componentEnvironment, name ? name : "", fmi2Error, "logStatusError",
                      "fmi2Instantiate: %s", type != fmi2CoSimulation ? "this FMU is co-simulation only"
                                                                      : "the GUID is not this FMU's");
        return NULL;
    }}
    c = (component *)calloc(1, sizeof *c);
    if (c == NULL)
        return NULL;
    c->logger = f->logger;
    c->env = f->componentEnvironment;
    snprintf(c->name, sizeof c->name, "%s", name ? name : "");
    reset(c);
    return c;
}}

LFJC_FMI2_API(void) fmi2FreeInstance(fmi2Component c) {{ free(c); }}

LFJC_FMI2_API(fmi2Status) fmi2SetupExperiment(fmi2Component c_, fmi2Boolean tolDef, fmi2Real tol, fmi2Real t0,
                                              fmi2Boolean stopDef, fmi2Real t1)
{{
    component *c = valid(c_, "fmi2SetupExperiment");
    (void)tolDef; (void)tol; (void)t0; (void)stopDef; (void)t1;
    if (c == NULL) return fmi2Error;
    if (c->phase != INSTANTIATED) return refuse(c, "fmi2SetupExperiment", "only after fmi2Instantiate");
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2EnterInitializationMode(fmi2Component c_)
{{
    component *c = valid(c_, "fmi2EnterInitializationMode");
    if (c == NULL) return fmi2Error;
    if (c->phase != INSTANTIATED) return refuse(c, "fmi2EnterInitializationMode", "only after fmi2Instantiate");
    c->phase = INITIALIZING;
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2ExitInitializationMode(fmi2Component c_)
{{
    component *c = valid(c_, "fmi2ExitInitializationMode");
    char buf[200];
    const char *why;
    if (c == NULL) return fmi2Error;
    if (c->phase != INITIALIZING) return refuse(c, "fmi2ExitInitializationMode", "not in initialization mode");
    if ((why = gains_problem(c, buf, sizeof buf)) != NULL) {{
        c->phase = FAILED;
        return refuse(c, "fmi2ExitInitializationMode", why);
    }}
    c->gains_changed = 0;
    c->phase = STEPPING;
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2Terminate(fmi2Component c_)
{{
    component *c = valid(c_, "fmi2Terminate");
    if (c == NULL) return fmi2Error;
    c->u = 0.0;
    c->phase = TERMINATED;
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2Reset(fmi2Component c_)
{{
    component *c = valid(c_, "fmi2Reset");
    if (c == NULL) return fmi2Error;
    reset(c);
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2GetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2Real v[])
{{
    component *c = valid(c_, "fmi2GetReal");
    size_t i;
    if (c == NULL) return fmi2Error;
    for (i = 0; i < nvr; i++) {{
        fmi2ValueReference r = vr[i];
        if (r < NIN) v[i] = c->in[r];
        else if (r == VR_U) v[i] = c->u;
        else if (r < VR_P) v[i] = c->diag[r - VR_DIAG];
        else if (r < NREAL) v[i] = (double)c->p[r - VR_P];
        else return refuse(c, "fmi2GetReal", "unknown value reference");
    }}
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2GetInteger(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                         fmi2Integer v[])
{{
    component *c = valid(c_, "fmi2GetInteger");
    size_t i;
    if (c == NULL) return fmi2Error;
    for (i = 0; i < nvr; i++) {{
        if (vr[i] == 0) v[i] = c->status;
        else if (vr[i] == 1) v[i] = c->sample;
        else return refuse(c, "fmi2GetInteger", "unknown value reference");
    }}
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2GetBoolean(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                         fmi2Boolean v[])
{{
    component *c = valid(c_, "fmi2GetBoolean");
    size_t i;
    if (c == NULL) return fmi2Error;
    for (i = 0; i < nvr; i++) {{
        if (vr[i] != 0) return refuse(c, "fmi2GetBoolean", "unknown value reference");
        v[i] = c->start_at_rest;
    }}
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2GetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr, fmi2String v[])
{{
    component *c = valid(c_, "fmi2GetString");
    (void)vr; (void)v;
    if (c == NULL) return fmi2Error;
    return nvr == 0 ? fmi2OK : refuse(c, "fmi2GetString", "this FMU has no String variable");
}}

LFJC_FMI2_API(fmi2Status) fmi2SetReal(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                      const fmi2Real v[])
{{
    component *c = valid(c_, "fmi2SetReal");
    size_t i;
    if (c == NULL) return fmi2Error;
    if (c->phase == FAILED || c->phase == TERMINATED) return refuse(c, "fmi2SetReal", "the instance has ended");
    for (i = 0; i < nvr; i++) {{
        fmi2ValueReference r = vr[i];
        if (r < NIN) {{
            if (c->phase == INSTANTIATED) return refuse(c, "fmi2SetReal", "inputs are set from initialization on");
            c->in[r] = v[i];
        }} else if (r >= VR_P && r < NREAL) {{
            c->p[r - VR_P] = (lfjc_real)v[i];
            c->gains_changed = 1;
        }} else {{
            return refuse(c, "fmi2SetReal", "an output or an unknown value reference");
        }}
    }}
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2SetInteger(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                         const fmi2Integer v[])
{{
    component *c = valid(c_, "fmi2SetInteger");
    (void)vr; (void)v;
    if (c == NULL) return fmi2Error;
    return nvr == 0 ? fmi2OK : refuse(c, "fmi2SetInteger", "the Integer variables are outputs");
}}

LFJC_FMI2_API(fmi2Status) fmi2SetBoolean(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                         const fmi2Boolean v[])
{{
    component *c = valid(c_, "fmi2SetBoolean");
    size_t i;
    if (c == NULL) return fmi2Error;
    for (i = 0; i < nvr; i++) {{
        if (vr[i] != 0) return refuse(c, "fmi2SetBoolean", "unknown value reference");
        if (c->phase != INSTANTIATED && c->phase != INITIALIZING)
            return refuse(c, "fmi2SetBoolean", "start_at_rest is fixed after initialization");
        c->start_at_rest = v[i] != fmi2False;
    }}
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2SetString(fmi2Component c_, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2String v[])
{{
    component *c = valid(c_, "fmi2SetString");
    (void)vr; (void)v;
    if (c == NULL) return fmi2Error;
    return nvr == 0 ? fmi2OK : refuse(c, "fmi2SetString", "this FMU has no String variable");
}}

LFJC_FMI2_API(fmi2Status) fmi2DoStep(fmi2Component c_, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{{
    component *c = valid(c_, "fmi2DoStep");
    lfjc_meas y;
    lfjc_ref r;
    lfjc_real u = 0, d[NDIAG];
    char buf[200];
    const char *why;
    int rc, i;
    (void)noSetPrior;
    if (c == NULL) return fmi2Error;
    if (c->phase != STEPPING) return refuse(c, "fmi2DoStep", "not in step mode");
    if (!(fabs(h - LFJC_T_S) <= 1e-9 * LFJC_T_S))
        return fail(c, "%s: communication step %.17g s is not the law's sample period %.17g s", "fmi2DoStep", h,
                    LFJC_T_S);
    if (c->gains_changed) {{
        if ((why = gains_problem(c, buf, sizeof buf)) != NULL)
            return fail(c, "%s (the gains set before the step at t = %.17g s)", why, t, 0.0);
        c->gains_changed = 0;
    }}
    y.x_c = (lfjc_real)c->in[0]; y.x_jc = (lfjc_real)c->in[1];
    y.v_c = (lfjc_real)c->in[2]; y.v_jc = (lfjc_real)c->in[3];
    r.r = (lfjc_real)c->in[4]; r.r_d1 = (lfjc_real)c->in[5]; r.r_d2 = (lfjc_real)c->in[6];
    r.r_d3 = (lfjc_real)c->in[7]; r.r_d4 = (lfjc_real)c->in[8];
    if (!c->started) {{
        lfjc_meas y0 = y;
        if (c->start_at_rest)
            y0.v_c = y0.v_jc = 0;
        rc = lfjc_{n}_init_p(&y0, &r, &c->s, c->p);
        if (rc != LFJC_OK) {{
            c->status = rc;
            return fail(c, "%s at t = %.17g s (return code %.0f)",
                        "the law's initialisation failed: an input or the initial state is not finite", t, rc);
        }}
        c->started = 1;
    }}
    rc = lfjc_{n}_step_p(&y, &r, &c->s, &u, d, c->p);
    c->status = rc;
    c->sample++;
    if (rc != LFJC_OK)
        return fail(c, "%s at t = %.17g s (return code %.0f)",
                    "the law's step failed: an input, the state or a result is not finite", t, rc);
    c->u = (double)u;
    for (i = 0; i < NDIAG; i++)
        c->diag[i] = (double)d[i];
    return fmi2OK;
}}

LFJC_FMI2_API(fmi2Status) fmi2CancelStep(fmi2Component c) {{ return refuse(valid(c, ""), "fmi2CancelStep", "steps are not asynchronous"); }}

/* The status queries are for asynchronous steps, which this FMU does not run: a status it
 * cannot give is fmi2Discard (the instance stays usable), not fmi2Error. */
LFJC_FMI2_API(fmi2Status) fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
LFJC_FMI2_API(fmi2Status) fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
LFJC_FMI2_API(fmi2Status) fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
LFJC_FMI2_API(fmi2Status) fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}
LFJC_FMI2_API(fmi2Status) fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v)
{{ (void)c; (void)s; (void)v; return fmi2Discard; }}

LFJC_FMI2_API(fmi2Status) fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{{ (void)s; return refuse(valid(c, ""), "fmi2GetFMUstate", "not supported"); }}
LFJC_FMI2_API(fmi2Status) fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{{ (void)s; return refuse(valid(c, ""), "fmi2SetFMUstate", "not supported"); }}
LFJC_FMI2_API(fmi2Status) fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{{ (void)s; return refuse(valid(c, ""), "fmi2FreeFMUstate", "not supported"); }}
LFJC_FMI2_API(fmi2Status) fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{{ (void)s; (void)n; return refuse(valid(c, ""), "fmi2SerializedFMUstateSize", "not supported"); }}
LFJC_FMI2_API(fmi2Status) fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{{ (void)s; (void)b; (void)n; return refuse(valid(c, ""), "fmi2SerializeFMUstate", "not supported"); }}
LFJC_FMI2_API(fmi2Status) fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{{ (void)b; (void)n; (void)s; return refuse(valid(c, ""), "fmi2DeSerializeFMUstate", "not supported"); }}
LFJC_FMI2_API(fmi2Status) fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                                       const fmi2ValueReference k[], size_t nk,
                                                       const fmi2Real dk[], fmi2Real du[])
{{
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return refuse(valid(c, ""), "fmi2GetDirectionalDerivative", "not provided");
}}
LFJC_FMI2_API(fmi2Status) fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                      const fmi2Integer o[], const fmi2Real v[])
{{
    (void)vr; (void)n; (void)o; (void)v;
    return refuse(valid(c, ""), "fmi2SetRealInputDerivatives", "inputs are sampled, not interpolated");
}}
LFJC_FMI2_API(fmi2Status) fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                                       const fmi2Integer o[], fmi2Real v[])
{{
    (void)vr; (void)n; (void)o; (void)v;
    return refuse(valid(c, ""), "fmi2GetRealOutputDerivatives", "outputs are sampled");
}}
"""


def _guid(law, cfg, sources: dict[str, bytes]) -> str:
    """A GUID fixed by what the FMU holds: the same law, config and sources give the same one."""
    h = hashlib.sha256()
    h.update(law.name.encode())
    h.update(cfg.sha256.encode())
    for name in sorted(sources):
        h.update(name.encode() + b"\0" + sources[name])
    d = h.hexdigest()
    return "{" + f"{d[:8]}-{d[8:12]}-{d[12:16]}-{d[16:20]}-{d[20:32]}" + "}"


class FmuBuildError(RuntimeError):
    """The C compiler rejected the FMU's sources; the message holds its output."""


def _compile(sources: dict[str, bytes], identifier: str, cc: str) -> bytes:
    with tempfile.TemporaryDirectory() as tmp:
        for name, data in sources.items():
            Path(tmp, name).write_bytes(data)
        so = Path(tmp, identifier + ".so")
        cmd = [cc, *BINARY_FLAGS, "-o", str(so), *sorted(n for n in sources if n.endswith(".c")), "-lm"]
        r = subprocess.run(cmd, cwd=tmp, capture_output=True, text=True)
        if r.returncode != 0:
            raise FmuBuildError(f"{' '.join(cmd)}\n{r.stdout}{r.stderr}")
        return so.read_bytes()


def _zip(entries: dict[str, bytes]) -> bytes:
    """A zip with fixed timestamps and order, so the same entries give the same bytes."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            z.writestr(info, entries[name])
    return buf.getvalue()


def fmu_archive(cfg, law, tree: dict[str, bytes], cc: str | None = None, binary: bool = True) -> bytes:
    """The bytes of ``lfjc_<law>.fmu``: model description, sources and, when ``binary`` and a
    compiler and an FMI platform name exist, the shared library for this platform."""
    p_default = [float(v) for v in law.p]
    sources = law_sources(tree, law)
    sources["lfjc_fmi2.h"] = FMI2_HEADER.encode()
    wrapper = wrapper_source(law)
    body = {**sources, f"lfjc_{law.name}_fmu.c": wrapper.encode()}
    guid = _guid(law, cfg, body)
    body[f"lfjc_{law.name}_fmu.c"] = wrapper.replace("@GUID@", guid).encode()
    c_files = sorted(n for n in body if n.endswith(".c"))
    entries = {f"sources/{name}": data for name, data in body.items()}
    entries["modelDescription.xml"] = model_description(law, cfg, p_default, guid, c_files).encode()
    plat = platform_dir()
    if binary and plat is not None:
        cc = cc or shutil.which("gcc") or shutil.which("cc")
        if cc is None:
            raise FmuBuildError("no C compiler (gcc or cc) to build the FMU's binary")
        ext = {"linux64": ".so", "darwin64": ".dylib", "win64": ".dll"}[plat]
        entries[f"binaries/{plat}/lfjc_{law.name}{ext}"] = _compile(body, f"lfjc_{law.name}", cc)
    return _zip(entries)

