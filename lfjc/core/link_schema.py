"""The frames the STM32F4 image sends the host: one definition of each layout.

Used by the host (``lfjc.hardware.board``: every frame it unpacks) and emitted by ``lfjc
codegen`` as ``generated_c/lfjc_link_frames.h`` (the C structs the image fills,
``firmware_harness/stm32f4/link.h``), with compile-time checks that the compiler lays each
struct out as the host reads it (size and every field's offset, no padding). A field added
here reaches both sides; :data:`MAGIC` names the layout version, checked in the hello frame.
"""

from __future__ import annotations

import struct

__all__ = ["MAGIC", "FRAMES", "fmt", "size", "unpack", "c_header"]

MAGIC = "LFJCSTM3"

# (name, C type, count, meaning); a count > 1 is an array (char arrays are strings).
_CODES = {"uint32_t": "I", "int32_t": "i", "float": "f", "char": "s"}

FRAMES: dict[str, tuple] = {
    "hello": (
        ("magic", "char", 8, "LINK_MAGIC"),
        ("io", "uint32_t", 1, "LINK_IO_*"),
        ("output", "uint32_t", 1, "LINK_OUT_*"),
        ("real_size", "uint32_t", 1, "sizeof(lfjc_real)"),
        ("ndiag_max", "uint32_t", 1, "largest ndiag of the controllers in the image"),
        ("runtime_gains", "uint32_t", 1, "1: the image runs lfjc_<ctrl>_step_p with settable gains"),
        ("sample_rate_hz", "uint32_t", 1, "the timer interrupt's rate"),
        ("T_s", "float", 1, "LFJC_T_S"),
        ("stamp_hz", "uint32_t", 1, "time stamps: cycles (board) or virtual ns (QEMU) per second"),
        ("cpu_hz", "uint32_t", 1, "core clock the image set up (0: the clock setup failed)"),
        ("zero_code", "uint32_t", 1, "the output code of 0 V"),
        ("volts_per_code", "float", 1, "output LSB, V"),
        ("ref_offset", "float", 1, "LFJC_REF_OFFSET"),
        ("controllers", "char", 24, "the laws the image runs (src/controller_list.h), NUL-padded"),
        ("config_sha256", "char", 64, "LFJC_CONFIG_SHA256, hex"),
        ("host_timeout_ms", "uint32_t", 1, "a run ends after this long without a byte from the host"),
        ("braking_margin", "float", 1, "the supervisor's braking zone: factor on the coasting distance, 0 = off"),
        ("rms_limit_v", "float", 1, "the supervisor's RMS voltage limit, 0 = off"),
        ("rms_window_s", "float", 1, "its time constant"),
        ("reset_flags", "uint32_t", 1, "RCC_CSR's reset flags (bits 24-31) as found at start, then cleared "
                                       "(0 in emulation: QEMU models no RCC)"),
        ("stack_size", "uint32_t", 1, "bytes of RAM reserved for the stack (its high-water mark: link_end)"),
        ("estop_input", "uint32_t", 1, "1: an E-stop input is checked every sample (board: PB5 pulled up, "
                                       "open = stop; emulation: the virtual cart's flag), 0: none"),
    ),
    "end": (
        ("cause", "uint32_t", 1, "fw_cause of firmware_harness/src/supervisor.h"),
        ("exit_code", "int32_t", 1, "fw_cause_exit_code(cause)"),
        ("steps", "uint32_t", 1, "rows sent"),
        ("stop_step", "int32_t", 1, "sample of a stop cause, or -1"),
        ("interrupts", "uint32_t", 1, "timer interrupts taken while the run was active"),
        ("missed", "uint32_t", 1, "interrupts that found the previous exchange incomplete"),
        ("rows_dropped", "uint32_t", 1, "rows lost to a full transmit buffer"),
        ("last_voltage", "float", 1, "volts of the last output code written"),
        ("last_code", "int32_t", 1, "that code"),
        ("worst_isr", "uint32_t", 1, "stamps: ISR entry to ISR end, worst"),
        ("worst_output", "uint32_t", 1, "stamps: ISR entry to the output write, worst"),
        ("worst_step", "uint32_t", 1, "stamps: across lfjc_<ctrl>_step, worst"),
        ("detail", "uint32_t", 1, "LINK_DETAIL_*"),
        ("worst_wait", "uint32_t", 1, "stamps: output write to the cart's answer complete (QEMU), worst"),
        ("stack_used", "uint32_t", 1, "bytes of the stack ever used since reset (painted at start: the high-water mark)"),
    ),
    "status": (
        ("state", "uint32_t", 1, "LINK_STATE_*"),
        ("code", "int32_t", 1, "the output code written last (the 0 V code between runs)"),
        ("host_timeout_ms", "uint32_t", 1, "as in the hello frame"),
        ("runs_ended", "uint32_t", 1, "runs ended since reset; 0: `end` is all zero"),
        ("last_rx_step", "int32_t", 1, "sample at which the last byte from the host arrived in the last run"),
        ("end", "end", 1, "the end frame of the last run that ended"),
    ),
    "fault": (
        ("ipsr", "uint32_t", 1, "exception number"),
        ("cfsr", "uint32_t", 1, "SCB->CFSR"),
        ("pc", "uint32_t", 1, "stacked PC"),
        ("zero_code", "int32_t", 1, "the code written"),
    ),
}


def _codes(frame: str) -> str:
    out = []
    for _name, ctype, n, _what in FRAMES[frame]:
        if ctype in FRAMES:
            out.append(_codes(ctype))
        elif ctype == "char":
            out.append(f"{n}s")
        else:
            out.append((str(n) if n > 1 else "") + _CODES[ctype])
    return "".join(out)


def fmt(frame: str) -> str:
    """The :mod:`struct` format of a frame's payload (little-endian, no padding)."""
    return "<" + _codes(frame)


def size(frame: str) -> int:
    return struct.calcsize(fmt(frame))


def unpack(frame: str, payload: bytes) -> dict:
    """``{field: value}`` of a payload; a nested frame is a dict of its own, strings are
    bytes as sent."""
    values = list(struct.unpack(fmt(frame), payload))
    return _take(frame, values)


def _take(frame: str, values: list) -> dict:
    out = {}
    for name, ctype, n, _what in FRAMES[frame]:
        if ctype in FRAMES:
            out[name] = _take(ctype, values)
        elif n > 1 and ctype != "char":
            out[name] = tuple(values.pop(0) for _ in range(n))
        else:
            out[name] = values.pop(0)
    return out


def _offsets(frame: str, base: int = 0, prefix: str = ""):
    """``(C member path, byte offset)`` of every scalar field, for the header's checks."""
    off = base
    for name, ctype, n, _what in FRAMES[frame]:
        if ctype in FRAMES:
            yield from _offsets(ctype, off, f"{prefix}{name}.")
            off += size(ctype)
        else:
            yield prefix + name, off
            off += struct.calcsize("<" + (f"{n}s" if ctype == "char" else str(n) + _CODES[ctype]))


def c_header() -> str:
    lines = ["/* Generated by `lfjc codegen` from lfjc/core/link_schema.py: the frames the STM32F4",
             " * image sends the host (firmware_harness/stm32f4/link.h). Do not edit: change the schema and",
             " * regenerate; lfjc.hardware.board reads the same layouts. */",
             "#ifndef LFJC_LINK_FRAMES_H", "#define LFJC_LINK_FRAMES_H", "", "#include <stddef.h>",
             "#include <stdint.h>", "", f'#define LINK_MAGIC "{MAGIC}"', ""]
    for frame, fields in FRAMES.items():
        lines.append(f"struct link_{frame} {{")
        for name, ctype, n, what in fields:
            if "*/" in what or "\n" in what:
                raise ValueError(f"link_{frame}.{name}: its meaning must not end a C comment or a line")
            c = f"struct link_{ctype}" if ctype in FRAMES else ctype
            decl = f"    {c} {name}{f'[{n}]' if n > 1 else ''};"
            lines.append(f"{decl:<30} /* {what} */")
        lines.append("};")
        lines.append("")
    lines.append("/* The layouts the host reads: sizes and offsets, no padding. */")
    for frame in FRAMES:
        lines.append(f"typedef char link_{frame}_size[(sizeof(struct link_{frame}) == {size(frame)}u) ? 1 : -1];")
        for member, off in _offsets(frame):
            tag = member.replace(".", "_")
            lines.append(f"typedef char link_{frame}_{tag}_at[(offsetof(struct link_{frame}, {member}) == "
                         f"{off}u) ? 1 : -1];")
    lines += ["", "#endif /* LFJC_LINK_FRAMES_H */", ""]
    return "\n".join(lines)
