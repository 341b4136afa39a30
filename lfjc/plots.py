"""Figures of simulated or logged runs (matplotlib, Agg backend, written atomically)."""

from __future__ import annotations

import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save_figure(fig, path) -> None:
    """Save ``fig`` to ``path`` via a temporary file and a rename, then close it."""
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        fig.savefig(tmp, dpi=120)
        tmp.replace(path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)


def plot_run(res, path) -> None:
    """Positions against the reference, and the voltage, of one run."""
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    a1.plot(res.t, res.ref[:, 0] * 1e3, "k--", lw=1, label="reference r")
    a1.plot(res.t, res.x[:, 0] * 1e3, label="cart $x_c$")
    a1.plot(res.t, res.x[:, 1] * 1e3, label="joint cart $x_{jc}$")
    a1.set_ylabel("position (mm)")
    a1.legend(loc="upper right")
    a1.grid(True, alpha=0.3)
    a1.set_title(f"{res.controller.upper()}, sensor: {res.sensor}")
    a2.plot(res.t, res.u, color="tab:red")
    a2.set_ylabel("motor voltage $V_m$ (V)")
    a2.set_xlabel("time (s)")
    a2.grid(True, alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)
