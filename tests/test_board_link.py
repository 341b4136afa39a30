"""The STM32F4 image's safety paths that need no emulator: the host's stop of a board run
(lfjc.hardware.board.stop_run, run_serial) against a fake link that loses stops, and the
board's output conversion and debug-register setup (firmware_harness/stm32f4/io_board.c)
compiled with the host's gcc, the latter against a fake register block."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import time
from collections import deque

import pytest

from lfjc.hardware import board

FW = board.FW_DIR
ROOT = FW.parent.parent
ZERO = 2048


# ---- the host's stop ----------------------------------------------------------------------
def _end(cause="sigint", steps=3, stop_step=3) -> bytes:
    return board.END.pack(board.CAUSE_INDEX[cause], dict(board.CAUSES)[cause], steps, stop_step, steps, 0, 0, 0.0,
                          ZERO, 0, 0, 0, 0, 0, 1024)


def _row(k: int) -> bytes:
    return board.struct.pack("<I6f", k, *([0.0] * 6))


class FakeBoard:
    """A board's side of the link: each 'stop' it does not drop is answered with a row still
    in flight, 'A stop' and the end frame; ``interrupt`` raises KeyboardInterrupt from the
    first ``frame`` call (a second Ctrl-C while the host waits for the acknowledgement),
    ``signal_self`` sends this process SIGINT instead."""

    def __init__(self, drop_stops=0, answer=True, refuse=False, interrupt=False, signal_self=False):
        self.sent, self.queue = [], deque()
        self.drop, self.answer, self.refuse = drop_stops, answer, refuse
        self.interrupt, self.signal_self = interrupt, signal_self

    def send(self, line: str) -> None:
        self.sent.append(line)
        if line.split() == ["stop"]:
            if self.drop > 0:
                self.drop -= 1
            elif self.answer:
                ack = ("X", b"stop: no run is active") if self.refuse else ("A", b"stop")
                self.queue.extend([("R", _row(2)), ack, ("E", _end())])

    def frame(self, timeout: float):
        if self.interrupt:
            self.interrupt = False
            raise KeyboardInterrupt
        if self.signal_self:
            self.signal_self = False
            os.kill(os.getpid(), signal.SIGINT)
        if self.queue:
            return self.queue.popleft()
        time.sleep(min(timeout, 0.002))
        return None

    def stops(self) -> int:
        return sum(line.split() == ["stop"] for line in self.sent)


def _stop(link, **kw):
    res = board.SerialRun()
    board.stop_run(link, res, ack_timeout=0.01, end_timeout=0.5, **kw)
    return res


@pytest.mark.parametrize("dropped", [0, 1, 5])
def test_stop_is_resent_until_the_board_acknowledges_it(dropped):
    link = FakeBoard(drop_stops=dropped)
    res = _stop(link)
    assert link.stops() == res.stops_sent == dropped + 1
    assert board.CAUSES[res.end["cause"]][0] == "sigint" and [k for k, _ in res.rows] == [2]
    # every stop starts on a fresh line: one cut short by a signal cannot swallow it
    assert all(line == "\nstop" for line in link.sent)


def test_a_stop_never_acknowledged_gives_up_with_one_line_saying_the_board_may_run():
    link = FakeBoard(answer=False)
    with pytest.raises(board.BoardError, match="may still be running") as exc:
        _stop(link, tries=4)
    assert link.stops() == 4 and "\n" not in str(exc.value)


def test_a_run_that_had_ended_already_counts_as_stopped():
    link = FakeBoard(refuse=True)
    res = _stop(link)
    assert link.stops() == 1 and res.end is not None


def test_a_second_ctrl_c_during_the_stop_does_not_cut_it_short():
    link = FakeBoard(drop_stops=2, interrupt=True)
    res = _stop(link)
    assert res.end is not None and link.stops() == 3


def test_a_second_sigint_during_the_stop_is_held_off_and_the_handler_restored():
    before = signal.getsignal(signal.SIGINT)
    link = FakeBoard(drop_stops=1, signal_self=True)
    res = _stop(link)                      # would raise KeyboardInterrupt without the deferral
    assert res.end is not None and link.stops() == 2
    assert signal.getsignal(signal.SIGINT) is before


class FakeLink(board.Link):
    """run_serial's Link over a FakeBoard-like script: hello, status (idle), the commands'
    acknowledgements, then ``rows`` rows ``row_s`` apart; Ctrl-C after ``ctrl_c_at`` rows."""

    instances = []

    def __init__(self, port, timeout=5.0, rows=100, row_s=0.0, ctrl_c_at=None, drop_stops=0):
        self.port, self.fd, self._sock, self._buf = port, -1, None, bytearray()
        self._last_send = 0.0
        self.last_frame_at = time.monotonic()
        self.board = FakeBoard(drop_stops=drop_stops)
        self.rows, self.row_s, self.ctrl_c_at, self.k = rows, row_s, ctrl_c_at, None
        FakeLink.instances.append(self)

    def close(self):
        pass

    def send(self, line: str) -> None:
        self._last_send = time.monotonic()
        from lfjc.derive import CONTROLLERS
        b, words = self.board, line.split()
        b.send(line)
        if words == ["hello"]:
            b.queue.append(("H", board.HELLO.pack(board.LINK_MAGIC, 2, 1, 4, 20, 0, 1000, 1e-3, 10 ** 9, 0, ZERO,
                                                  20 / 4096, 0.0, ",".join(CONTROLLERS).encode(), b"0" * 64, 250,
                                                  1.5, 6.0, 10.0, 0, 16384, 1)))
        elif words == ["status"]:
            b.queue.append(("S", board.STATUS.pack(0, ZERO, 250, 0, -1, *board.END.unpack(bytes(board.END.size)))))
        elif words and words[0] in ("ctrl", "ref", "start"):
            b.queue.append(("A", " ".join(words[:2] if words[0] == "ctrl" else words[:1]).encode()))
            if words[0] == "start":
                self.k = 0

    def frame(self, timeout: float):
        b = self.board
        if b.queue:
            f = b.queue.popleft()
            self.last_frame_at = time.monotonic()
            return f
        if self.k is None or self.k >= self.rows or b.stops():
            time.sleep(min(timeout, 0.002))
            return None
        if self.ctrl_c_at is not None and self.k == self.ctrl_c_at:
            self.ctrl_c_at = None
            raise KeyboardInterrupt
        time.sleep(self.row_s)
        self.k += 1
        self.last_frame_at = time.monotonic()
        if self.k == self.rows:
            b.queue.append(("E", _end("completed", self.rows, -1)))
        return "R", _row(self.k - 1)


def _run(monkeypatch, **kw):
    FakeLink.instances.clear()
    monkeypatch.setattr(board, "Link", lambda port, timeout=5.0: FakeLink(port, timeout, **kw))
    monkeypatch.setattr(board, "STOP_ACK_S", 0.01)
    monkeypatch.setattr(board.stop_run, "__defaults__", (board.STOP_TRIES, 0.01, 5.0))
    res = board.run_serial("fake", "lqr", "square", 0.2, 0.02, 10 ** 6, timeout=0.3)
    return res, FakeLink.instances[0].board


def test_ctrl_c_during_a_run_resends_stop_until_acknowledged_and_keeps_the_rows(monkeypatch):
    res, fb = _run(monkeypatch, rows=1000, ctrl_c_at=40, drop_stops=3)
    assert fb.stops() == res.stops_sent == 4
    assert board.CAUSES[res.end["cause"]][0] == "sigint" and len(res.rows) == 41


def test_a_silent_board_is_stopped_rather_than_left_running(monkeypatch):
    res, fb = _run(monkeypatch, rows=0, drop_stops=1)      # no row after the start: timeout
    assert "no frame from the board" in res.detail and fb.stops() == 2 and res.end is not None


def test_the_host_sends_a_heartbeat_during_a_run(monkeypatch):
    res, fb = _run(monkeypatch, rows=150, row_s=0.002)     # 0.3 s of rows
    beats = [line for line in fb.sent if line == ""]       # an empty line: no answer, just a byte
    assert res.end is not None and len(res.rows) == 150 and fb.stops() == 0
    assert len(beats) >= 4, fb.sent


# ---- io_board.c on the host ----------------------------------------------------------------
_need_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")

_CODE_MAIN = r"""
#include <stdint.h>
#include <stdio.h>
int32_t io_volts_to_code(double volts);
int main(void)
{
    double v;
    while (scanf("%lf", &v) == 1)
        printf("%ld\n", (long)io_volts_to_code(v));
    return 0;
}
"""

_FAKE_REGS_H = r"""
#include <stdint.h>
volatile uint32_t *fake_reg(uint32_t addr);
#define REG32(addr) (*fake_reg((uint32_t)(addr)))
"""

# Every access to a register of interest prints the state before it: DAC_CR, DAC_DHR12R1,
# DBGMCU_APB1_FZ and the address accessed.
# A register block of up to 64 addresses, each starting at RESET_VALUE (defined by the main).
_FAKE_BLOCK = r"""
#include <stdint.h>
#include <stdio.h>
#include "io.h"
#define N 64
static uint32_t addr[N], val[N];
static int n;
static uint32_t *slot(uint32_t a)
{
    int i;
    for (i = 0; i < n; i++)
        if (addr[i] == a)
            return &val[i];
    addr[n] = a;
    val[n] = RESET_VALUE;
    return &val[n++];
}
"""

_REGS_MAIN = "#define RESET_VALUE 0u\n" + _FAKE_BLOCK + r"""
volatile uint32_t *fake_reg(uint32_t a)
{
#ifdef CLOCK_OK   /* the oscillators answer: RCC_CR's ready flags follow their ON bits, SWS follows SW */
    if (a == 0x40023800u)
        *slot(a) |= ((*slot(a) >> 16) & 1u) << 17 | ((*slot(a) >> 24) & 1u) << 25;
    if (a == 0x40023808u)
        *slot(a) = (*slot(a) & ~0xCu) | ((*slot(a) & 3u) << 2);
#endif
    if (a == 0x40007400u || a == 0x40007408u || a == 0xE0042008u || a == 0x40003000u)
        printf("%08x %u %u %u\n", (unsigned)a, (unsigned)*slot(0x40007400u), (unsigned)*slot(0x40007408u),
               (unsigned)*slot(0xE0042008u));
    return slot(a);
}
int main(void)
{
    *slot(0xE0042008u) = 0x1800u | 0x3u;   /* as OpenOCD leaves it, and two timer freeze bits */
    printf("hz %u\n", (unsigned)io_init());
    io_watchdog_start();
    printf("init %u %u %u\n", (unsigned)*slot(0x40007400u), (unsigned)*slot(0x40007408u), (unsigned)*slot(0xE0042008u));
    *slot(0xE0042008u) |= 0x1800u;          /* a debugger attached since */
    (void)io_run_open();
    printf("open %u\n", (unsigned)*slot(0xE0042008u));
    return 0;
}
"""


def _compile(tmp_path, name, main_src, defs=(), fake_regs=False):
    (tmp_path / f"{name}_main.c").write_text(main_src)
    cmd = ["gcc", "-std=c99", "-O1", "-Wall", "-Wextra", "-Werror", f"-I{FW}", f"-I{board.GENERATED_DIR / 'single'}",
           *defs]
    if fake_regs:
        (tmp_path / "fake_regs.h").write_text(_FAKE_REGS_H)
        cmd += ["-include", str(tmp_path / "fake_regs.h")]
    exe = tmp_path / name
    p = subprocess.run([*cmd, str(FW / "io_board.c"), str(tmp_path / f"{name}_main.c"), "-o", str(exe), "-lm"],
                       capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    return exe


def _top_code(pwm):
    """The largest code magnitude the config lets each build write: the stage's reach (the
    smaller of the law's limit and the DAC swing, or of the bridge supply x the duty cap)."""
    from lfjc.core.config import load_config
    cfg = load_config()
    st, lim = cfg.stm32, cfg.limits.voltage_limit
    if pwm:
        return int(min(lim, st.pwm_supply * st.pwm_max_duty) / (st.pwm_supply / 4200) + 1e-9), st.pwm_supply / 4200
    return int(min(lim, st.output_range) / (20.0 / 4096)), 20.0 / 4096


@_need_gcc
@pytest.mark.parametrize("variant", ["dac", "pwm"])
def test_volts_to_code_maps_non_finite_and_out_of_range_to_zero_volts(tmp_path, variant):
    """Up to the law's limit a command saturates at what the output stage reaches ([stm32]);
    NaN, +-inf and anything beyond the limit give the 0 V code."""
    pwm = variant == "pwm"
    exe = _compile(tmp_path, "code", _CODE_MAIN, ["-DLFJC_OUTPUT_PWM"] if pwm else [])
    top, lsb = _top_code(pwm)
    zero = 0 if pwm else ZERO
    lo, hi = zero - top, zero + top
    assert (top, hi) == ((3990, 3990) if pwm else (1798, 3846))   # 9.5 V, 8.78 V: the shipped [stm32]
    cases = {"nan": zero, "-nan": zero, "inf": zero, "-inf": zero, "1e30": zero, "-1e30": zero,
             "10.000001": zero, "-10.000001": zero, "1e300": zero, "-1e308": zero,
             "10": hi, "-10": lo, "9.999": hi, "9": zero + min(top, round(9 / lsb)), "-9": zero - min(top, round(9 / lsb)), repr(top * lsb): hi, repr((top - 1) * lsb): hi - 1,
             "0": zero, "-0": zero, "1e-30": zero,
             repr(lsb): zero + 1, repr(-lsb): zero - 1, repr(0.49 * lsb): zero, repr(0.51 * lsb): zero + 1,
             repr(-0.51 * lsb): zero - 1, "5": zero + round(5 / lsb), "-5": zero - round(5 / lsb)}
    out = subprocess.run([str(exe)], input="\n".join(cases) + "\n", capture_output=True, text=True, check=True)
    got = dict(zip(cases, map(int, out.stdout.split())))
    assert got == cases


_PWM_MAIN = "#define RESET_VALUE 0u\n" + _FAKE_BLOCK + r"""
static long egr, rcc;
volatile uint32_t *fake_reg(uint32_t a)
{
    if (a == 0x40023800u)
        rcc++;
    if (a == 0x40000814u)
        egr++;
    if (a == 0x40020418u)   /* GPIOB_BSRR: the state the pin write finds */
        printf("bsrr ccr1=%u egr=%ld rcc=%ld\n", (unsigned)*slot(0x40000834u), egr, rcc);
    return slot(a);
}
int main(void)
{
    static const int32_t seq[] = {100, 200, -150, -3990, 50, 0, -1, -1, 3990};
    unsigned i;
    (void)io_init();
    printf("init\n");
    for (i = 0; i < sizeof seq / sizeof seq[0]; i++) {
        long e0 = egr;
        io_write_code(seq[i], 0);
        printf("code %d ccr1=%u bsrr=%u egr=%ld\n", (int)seq[i], (unsigned)*slot(0x40000834u),
               (unsigned)*slot(0x40020418u), egr - e0);
    }
    return 0;
}
"""


@_need_gcc
def test_the_pwm_build_turns_the_direction_only_at_zero_duty_and_drives_its_pins_low_first(tmp_path):
    """The PWM build against a fake register block: at reset the pins are driven low before the
    clock is touched; a change of direction sets the duty to 0 and loads it (UG) before the
    direction pin turns, so the bridge never drives the old duty the new way; a write in the
    same direction touches only the duty."""
    exe = _compile(tmp_path, "pwm", _PWM_MAIN, ["-DLFJC_OUTPUT_PWM"], fake_regs=True)
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()
    cut = lines.index("init")
    boot = [dict(kv.split("=") for kv in ln.split()[1:]) for ln in lines[:cut] if ln.startswith("bsrr")]
    assert boot and boot[0]["rcc"] == "0", "the first pin write comes after the clock set-up"
    neg = False
    body = lines[cut + 1:]
    for i, ln in enumerate(body):
        if not ln.startswith("code"):
            continue
        f = ln.split()
        code = int(f[1])
        state = dict(kv.split("=") for kv in f[2:])
        turned = (code < 0) != neg
        prev = [j for j in range(i) if body[j].startswith("code")]
        pins_now = [dict(kv.split("=") for kv in b.split()[1:])
                    for b in body[(prev[-1] + 1 if prev else 0):i] if b.startswith("bsrr")]
        assert int(state["ccr1"]) == abs(code), ln
        if turned:
            assert len(pins_now) == 1 and pins_now[0]["ccr1"] == "0" and int(state["egr"]) >= 1, (ln, pins_now)
            assert int(state["bsrr"]) == (1 << 7 if code < 0 else 1 << 23), ln
            neg = code < 0
        else:
            assert not pins_now and state["egr"] == "0", (ln, pins_now)


@_need_gcc
def test_the_dac_holds_zero_volts_before_it_is_enabled_and_a_halt_does_not_freeze_the_watchdog(tmp_path):
    """io_init against a fake register block: DAC_DHR12R1 holds the 0 V code at every
    access after DAC_CR's EN1 is set; DBG_IWDG_STOP and DBG_WWDG_STOP are cleared (other
    freeze bits kept) before the watchdog is started, and again at each run's open."""
    exe = _compile(tmp_path, "regs", _REGS_MAIN, ["-DCLOCK_OK"], fake_regs=True)
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()
    assert "hz 168000000" in lines
    trace = [ln.split() for ln in lines if not ln.startswith(("init", "open", "hz"))]
    init = [ln for ln in lines if ln.startswith("init")][0].split()
    opened = [ln for ln in lines if ln.startswith("open")][0].split()
    assert (int(init[1]) & 1, int(init[2]), int(init[3])) == (1, ZERO, 0x3)
    assert int(opened[1]) == 0x3
    states = [(a, int(cr), int(dhr), int(fz)) for a, cr, dhr, fz in trace]
    assert any(cr & 1 for _, cr, _, _ in states) or int(init[1]) & 1
    assert all(dhr == ZERO for _, cr, dhr, _ in states if cr & 1), states
    kr = [fz for a, _, _, fz in states if a == "40003000"]
    assert kr and all(fz & 0x1800 == 0 for fz in kr), states


@_need_gcc
def test_a_clock_failure_leaves_zero_volts_and_no_watchdog_to_reset_the_board(tmp_path):
    """With no HSE (the ready flags never come), io_init gives up within its bounded waits and
    reports 0 Hz; the DAC holds the 0 V code, and the watchdog is not started (nothing would
    reload it: the board would reset every 10 ms instead of answering that runs are refused)."""
    exe = _compile(tmp_path, "noclk", _REGS_MAIN, fake_regs=True)
    lines = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()
    assert "hz 0" in lines
    trace = [ln.split() for ln in lines if not ln.startswith(("init", "open", "hz"))]
    assert not [t for t in trace if t[0] == "40003000"], "the IWDG was touched after a clock failure"
    init = [ln for ln in lines if ln.startswith("init")][0].split()
    assert int(init[2]) == ZERO


@_need_gcc
def test_the_host_link_baud_is_valid_on_the_pll_and_on_the_fallback_clock(tmp_path):
    """USART2's BRR (usart_brr.h, RM0390 25.4.4): 2 Mbaud from APB1 at 42 MHz (PLL) with
    oversampling by 16, and from the 16 MHz HSI after a clock failure with oversampling by 8
    (by 16 its mantissa would be 0, an invalid setting); a clock too slow for any gives 0."""
    src = tmp_path / "brr.c"
    src.write_text('#include <stdio.h>\n#include "usart_brr.h"\nint main(void) {\n'
                   '    static const unsigned f[][2] = {{42000000u, 2000000u}, {16000000u, 2000000u},\n'
                   '        {42000000u, 115200u}, {16000000u, 115200u}, {84000000u, 2000000u}, {20000000u, 2000000u}, {12000000u, 2000000u},\n'
                   '        {8000000u, 2000000u}};\n'
                   '    unsigned i;\n    for (i = 0; i < sizeof f / sizeof f[0]; i++) {\n'
                   '        int o8; unsigned b = usart_brr(f[i][0], f[i][1], &o8);\n'
                   '        printf("%u %d %.6f\\n", b, o8, usart_baud(f[i][0], b, o8) / f[i][1] - 1.0);\n    }\n'
                   '    return 0;\n}\n')
    exe = tmp_path / "brr"
    subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", f"-I{FW}", str(src), "-o", str(exe)],
                   check=True)
    rows = [ln.split() for ln in subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.splitlines()]
    got = [(int(b), int(o8), round(float(err), 4)) for b, o8, err in rows]
    assert got == [(21, 0, 0.0),            # 42 MHz: USARTDIV 1.3125 by 16
                   (0x10, 1, 0.0),          # 16 MHz (HSI): USARTDIV 1.0 by 8
                   (365, 0, -0.0011),       # 42 MHz, 115200 baud
                   (139, 0, -0.0008),       # 16 MHz, 115200 baud
                   (42, 0, 0.0),            # 84 MHz (APB2)
                   (0x12, 1, 0.0),          # 20 MHz: USARTDIV 1.25 by 8, BRR[3] clear
                   (0, 0, -1.0),            # 12 MHz: fewer than 8 clocks a bit, no setting
                   (0, 0, -1.0)]


@_need_gcc
@pytest.mark.slow
def test_a_stop_sent_into_a_flood_during_the_control_interrupt_is_obeyed_every_time(tmp_path):
    """The receive path fw.c runs (rx_ring.h, link_parse.c) under a cycle model of the
    interrupts (tests/data/rx_interleave.c): 1,000 tries of a "stop" line whose bytes arrive
    at 2 Mbaud inside a flood of other commands, during the control interrupt. With the
    receive interrupt above the control interrupt, as fw.c sets them, every stop is parsed
    and nothing overruns, with the interrupt at its measured worst (2,447 instructions, two
    cycles each) and at three times that; below it, as the image was before, stops are lost."""
    src = (FW / "fw.c").read_text()
    prio = {name: int(v) for name, v in re.findall(r"#define PRIO_(USART2|TIM3) (\d+)u", src)}
    assert prio["USART2"] < prio["TIM3"], prio         # a lower number preempts
    exe = tmp_path / "rxi"
    subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{FW}",
                    str(ROOT / "tests" / "data" / "rx_interleave.c"), str(FW / "link_parse.c"), "-o", str(exe)],
                   check=True)

    def run(order, cycles):
        out = subprocess.run([str(exe), order, str(cycles), "1000"], capture_output=True, text=True, check=True)
        return dict(zip(*[iter(out.stdout.split())] * 2))

    for cycles in (2 * 2447, 3 * 2 * 2447):
        assert run("above", cycles) == {"tries": "1000", "obeyed": "1000", "overruns": "0", "dropped": "0"}
    below = run("below", 2 * 2447)
    assert int(below["obeyed"]) < 1000 and int(below["overruns"]) > 0, below


def test_the_frames_are_one_definition_the_c_compiler_lays_out_as_the_host_reads(tmp_path):
    """lfjc_link_frames.h (generated from lfjc.core.link_schema) carries compile-time checks of
    every struct's size and field offsets; the host's struct formats come from the same schema.
    A header whose layout the compiler pads differently does not compile."""
    from lfjc.core import link_schema
    header = board.GENERATED_DIR / "single" / "lfjc_link_frames.h"
    assert header.read_text() == link_schema.c_header()
    assert board.HELLO.size == link_schema.size("hello") and board.LINK_MAGIC == link_schema.MAGIC.encode()
    assert board.STATUS.size == 20 + board.END.size
    src = tmp_path / "frames.c"
    src.write_text('#include "lfjc_link_frames.h"\nint main(void) { return 0; }\n')
    ok = subprocess.run(["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", f"-I{header.parent}",
                         str(src), "-o", str(tmp_path / "a")], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    # a field the compiler aligns apart from the schema's offsets is caught
    bad = header.read_text().replace("    uint32_t io;", "    double io;", 1)
    (tmp_path / "lfjc_link_frames.h").write_text(bad)
    p = subprocess.run(["gcc", "-std=c99", f"-I{tmp_path}", str(src), "-o", str(tmp_path / "b")],
                       capture_output=True, text=True)
    assert p.returncode != 0 and "link_hello" in p.stderr


def test_the_hello_frame_names_the_reset_cause():
    h = board.Hello("board", "dac", 4, 20, True, 1000, 1e-3, 168_000_000, 168_000_000, 2048, 20 / 4096, 0.0,
                    ("agdi",), "0" * 64, reset_flags=(1 << 29) | (1 << 26))
    assert h.reset_causes == ("reset pin", "independent watchdog")
    assert board.Hello("emu", "dac", 4, 20, True, 1000, 1e-3, 10 ** 9, 0, 2048, 20 / 4096, 0.0,
                       ("agdi",), "0" * 64).reset_causes == ()


def test_the_stop_causes_are_one_table_the_harness_and_the_host_read_alike(tmp_path):
    """fw_cause's index, exit_reason, exit code and message, as the harness's supervisor.c has
    them (built from the generated lfjc_stop_causes.h) and as the host reads the board's end
    frame (lfjc.core.stop_causes). A host that read supervisor.c by pattern lost the causes
    whose names have digits (sigusr1, sigusr2) and shifted every later index."""
    from lfjc.core import stop_causes
    gen = board.GENERATED_DIR
    src = tmp_path / "causes.c"
    src.write_text('#include <stdio.h>\n#include "supervisor.h"\n'
                   'int main(void) { int i; for (i = 0; i < FW_N_CAUSES; i++) '
                   'printf("%s|%d|%s\\n", fw_cause_name((fw_cause)i), fw_cause_exit_code((fw_cause)i), '
                   'fw_cause_message((fw_cause)i)); return 0; }\n')
    exe = tmp_path / "causes"
    p = subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Wno-unused-parameter", "-Werror", f"-I{FW.parent / 'src'}", f"-I{gen}",
                        str(src), str(FW.parent / "src" / "supervisor.c"), str(gen / "lfjc_plant.c"),
                        str(gen / "lfjc_plant_casadi.c"), "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    rows = [ln.split("|") for ln in subprocess.run([str(exe)], capture_output=True, text=True,
                                                    check=True).stdout.splitlines()]
    assert [(n, int(c), m) for n, c, m in rows] == [(c.name, c.exit_code, c.message) for c in stop_causes.CAUSES]
    assert board.CAUSES == tuple((n, int(c)) for n, c, _ in rows)
    assert board.CAUSES[board.CAUSE_INDEX["sigpipe"]] == ("sigpipe", 141)
    assert len({c.name for c in stop_causes.CAUSES}) == len(stop_causes.CAUSES)


# reset values are not relied on: every bit set
_ESTOP_MAIN = "#define RESET_VALUE 0xFFFFFFFFu\n" + _FAKE_BLOCK + r"""
volatile uint32_t *fake_reg(uint32_t a) { return slot(a); }
int main(void)
{
    const uint32_t gpiob = 0x40020400u;
    int closed, open;
    (void)io_init();
    *slot(gpiob + 0x10u) = ~(1u << 5);   /* IDR: PB5 held low by a closed switch */
    closed = io_estop_tripped(NULL);
    *slot(gpiob + 0x10u) = 1u << 5;      /* open: the pull-up reads high */
    open = io_estop_tripped(NULL);
    printf("%u %u %d %d\n", (unsigned)((*slot(gpiob) >> 10) & 3u), (unsigned)((*slot(gpiob + 0x0Cu) >> 10) & 3u),
           closed, open);
    return 0;
}
"""


@_need_gcc
def test_the_estop_input_is_pb5_pulled_up_and_open_means_stop(tmp_path):
    """io_init against a fake register block (every bit set before): PB5 becomes an input
    (MODER 00) with its pull-up (PUPDR 01); io_estop_tripped reads 0 while a normally-closed
    switch holds it low and 1 once it opens (a pressed switch or a cut wire)."""
    exe = _compile(tmp_path, "estop", _ESTOP_MAIN, fake_regs=True)
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["0", "1", "0", "1"], out
