"""Bring-up on the rig: the board profile the harness gets, ``lfjc rig check`` and
``lfjc rig home``, and the calibration file ``lfjc run --daq quanser`` requires.

The profile is the config's ``[rig]`` section (plus the calibration's encoder offsets)
as a ``key=value`` file passed to ``lfjc_fw --rig FILE`` (``firmware_harness/src/
rig_profile.h``); it is not law data and never goes into ``generated_c/``.

Calibration (``lfjc rig home``): with the centre method the user holds both carts at the
centre of the track, the harness reads the raw encoder counters at rest, and their values
become the offsets: a reading is then ``sign * (raw - offset)``. With the end-stop method
the harness drives the cart slowly towards -x until it stalls against the end stop, lets
the carts settle, and shifts the counts there by the measured half travel. The board keeps counting while it
is powered, so a calibration holds until the board is power-cycled or its counters are
reset by other software; home again after either.
"""

from __future__ import annotations

import json
import os
import subprocess
import tempfile
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path

from lfjc.core.atomic import write_text_atomic

CALIBRATION_VERSION = 1
MAX_CALIBRATION_BYTES = 64 * 1024

# Exit codes of lfjc_fw --check / --home (firmware_harness/src/rig_check.h).
CHECK_FAILED = 30
NOT_AT_REST = 31


class RigError(ValueError):
    """A calibration file or rig option is unusable; the message is one line."""


def profile_text(cfg, calibration: dict | None = None, board: str | None = None) -> str:
    """The ``--rig`` file for ``cfg``'s ``[rig]`` section (and the calibration's offsets)."""
    r = cfg.rig
    lines = [
        "# written by lfjc from [rig] of " + Path(cfg.path).name,
        f"board={board or r.board}",
        f"card_id={r.card_id}",
        f"encoder_channels={r.encoder_channel_cart},{r.encoder_channel_joint}",
        f"encoder_signs={r.encoder_sign_cart},{r.encoder_sign_joint}",
        f"motor_channel={r.motor_channel}",
        f"motor_sign={r.motor_sign}",
        f"amplifier_gain={r.amplifier_gain!r}",
        f"dac_range={r.dac_range!r}",
        f"dac_bits={r.dac_bits}",
        f"card_options={r.card_options}",
        f"io_mode={r.io_mode}",
        f"estop_line={r.estop_line}",
        f"estop_active_level={r.estop_active_level}",
        f"rms_limit={r.rms_limit!r}",
        f"rms_window={r.rms_window!r}",
        f"braking_zone={1 if r.braking_zone else 0}",
        f"braking_margin={r.braking_margin!r}",
    ]
    if calibration is not None:
        a, b = calibration["encoder_offsets"]
        lines.append(f"encoder_offsets={a},{b}")
    return "\n".join(lines) + "\n"


@contextmanager
def profile_file(cfg, calibration: dict | None = None, board: str | None = None):
    """A temporary ``--rig`` file for the duration of the block."""
    fd, name = tempfile.mkstemp(prefix="lfjc-rig-", suffix=".txt")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(profile_text(cfg, calibration, board))
        yield Path(name)
    finally:
        Path(name).unlink(missing_ok=True)


def _is_int(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def load_calibration(path, cfg, board: str | None = None) -> dict:
    """Read and check a calibration file against the config's ``[rig]`` (board, card,
    channels, signs): a calibration of another wiring is refused."""
    p = Path(path)
    if not p.is_file():
        raise RigError(f"{p}: no such calibration file (run 'lfjc rig home' first)")
    if p.stat().st_size > MAX_CALIBRATION_BYTES:
        raise RigError(f"{p}: more than {MAX_CALIBRATION_BYTES} bytes, not a calibration file")
    try:
        cal = json.loads(p.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RigError(f"{p}: not a calibration file (invalid JSON: {' '.join(str(exc).split())})") from None
    if not isinstance(cal, dict) or cal.get("kind") != "lfjc-rig-calibration":
        raise RigError(f"{p}: not a calibration file (no \"kind\": \"lfjc-rig-calibration\")")
    if cal.get("version") != CALIBRATION_VERSION:
        raise RigError(f"{p}: calibration version {cal.get('version')!r}, expected {CALIBRATION_VERSION}")
    offs = cal.get("encoder_offsets")
    if not (isinstance(offs, list) and len(offs) == 2 and all(_is_int(v) and abs(v) < 2**31 for v in offs)):
        raise RigError(f"{p}: encoder_offsets must be two 32-bit integers")
    if not isinstance(cal.get("date"), str):
        raise RigError(f"{p}: date missing")
    r = cfg.rig
    want = {
        "board": board or r.board,
        "card_id": r.card_id,
        "encoder_channels": [r.encoder_channel_cart, r.encoder_channel_joint],
        "encoder_signs": [r.encoder_sign_cart, r.encoder_sign_joint],
    }
    for key, value in want.items():
        if cal.get(key) != value:
            raise RigError(f"{p}: calibrated with {key} = {cal.get(key)!r}, the config's [rig] has {value!r}: "
                           f"run 'lfjc rig home' again")
    return cal


def _harness_binary(binary):
    from lfjc.hardware import harness
    return Path(binary) if binary is not None else harness.binary_path()


def _run(binary, args: list[str]) -> tuple[int, str]:
    p = subprocess.run([str(binary), *args], capture_output=True, text=True)
    return p.returncode, p.stderr


def check(cfg, out, board: str | None = None, binary=None, extra: list[str] | None = None) -> tuple[int, dict | None, str]:
    """``lfjc_fw --check``: returns (exit code, report or None, stderr). The report is read
    only if this check wrote it (the harness replaces the file by a rename): a check that
    ended before its verdicts leaves an earlier check's report in place, not its own."""
    def stamp():
        try:
            st = Path(out).stat()
            return st.st_ino, st.st_mtime_ns, st.st_size
        except OSError:
            return None
    before = stamp()
    with profile_file(cfg, board=board) as rig:
        rc, err = _run(_harness_binary(binary), ["--check", "--daq", "quanser", "--rig", str(rig),
                                                 "--report", str(out), *(extra or [])])
    after = stamp()
    report = json.loads(Path(out).read_text()) if after is not None and after != before else None
    return rc, report, err


def home(cfg, out, board: str | None = None, binary=None, end_stop_half_travel: float | None = None
         ) -> tuple[int, dict | None, str]:
    """``lfjc_fw --home``, then the calibration file ``out``. Centre method, or with
    ``end_stop_half_travel`` (m, measured from the -x end stop to the centre) the cart
    driven slowly to the -x end stop and the offsets shifted by that distance."""
    with tempfile.TemporaryDirectory(prefix="lfjc-home-") as d:
        centre = Path(d) / "centre.json"
        with profile_file(cfg, board=board) as rig:
            extra = ([] if end_stop_half_travel is None else
                     ["--home-method", "end_stop", "--half-travel", repr(end_stop_half_travel)])
            rc, err = _run(_harness_binary(binary), ["--home", "--daq", "quanser", "--rig", str(rig),
                                                     "--report", str(centre), *extra])
        if rc != 0 or not centre.is_file():
            return rc, None, err
        found = json.loads(centre.read_text())
    r = cfg.rig
    cal = {
        "kind": "lfjc-rig-calibration",
        "version": CALIBRATION_VERSION,
        "date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "method": found["method"],
        "half_travel_m": found["half_travel_m"] if end_stop_half_travel is not None else None,
        "board": board or r.board,
        "card_id": r.card_id,
        "encoder_channels": [r.encoder_channel_cart, r.encoder_channel_joint],
        "encoder_signs": [r.encoder_sign_cart, r.encoder_sign_joint],
        "encoder_offsets": found["encoder_offsets"],
        "counts_spread": found["counts_spread"],
        "encoder_m_per_count": found["encoder_m_per_count"],
        "config_sha256": cfg.sha256,
        "note": "valid while the board stays powered and its counters are not reset",
    }
    write_text_atomic(out, json.dumps(cal, indent=2) + "\n")
    return 0, cal, err
