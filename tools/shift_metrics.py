"""Shift detection and shift-quality metrics (estimation-and-control.md §6.1) from a log.

A log is a dict ``{name: numpy array}`` with ``time`` [s] and plant outputs under their
plant names (interface.md: what ``fmpy.simulate_fmu`` or ``tools/dctsim.Sim.run`` return,
or a CSV read with ``load_log``). Required columns (``REQUIRED``): the speeds ``eng_speed``,
``dct_w_in1``, ``dct_w_in2``, ``dct_w_diff`` [rad/s], the ground truth ``dct_gear_1``,
``dct_gear_2``, ``clu1_T``, ``clu2_T`` [N.m], ``veh_a`` [m/s²] and ``dct_T_halfshaft``
[N.m]. Optional: ``clu1_stuck``/``clu2_stuck`` (else a lock is ``|Δω| < 1 rad/s``),
``ctl_phase`` (phase boundaries), ``ctl_gear_tgt`` (the shift command), ``ctl_slip_ref``
(slip tracking), ``ctl_fault``, ``dct_tieup_fault``, ``act_x_*`` (interlock checks).

**Shift detection.** The *locked gear* at a sample is the engaged gear of the shaft whose
clutch is locked (``cluK_stuck``, or ``|ω_e − ω_inK| < 1 rad/s`` without that column).
Lock intervals shorter than ``MIN_LOCK`` = 50 ms are dropped (§6.1: ``t_lock`` is the first
time after which the on-coming clutch stays stuck for ≥ 50 ms). A shift a → b is a lock
interval of gear b that follows one of gear a ≠ b; ``t_lock`` is the start of the b interval.
The launch from rest (no earlier lock) is not a shift, and neither is a take-up by the launch
control (with ``ctl_phase`` logged: phase 7 between the two lock intervals — the clutch opened
when braking took the gear's shaft to idle, and the launch control engaged 1st and took the
drive up again, at rest or rolling; measured as a shift, its launch speed read as a flare of
hundreds of rpm against a command of the cycle before). Same-shaft skip shifts (5 → 3) are
detected the same way.

**Phases.** With ``ctl_phase`` logged (§4.2 enum, taken mod 10), the torque phase is the time
in phase 2 and the inertia phase the time in phase 3 between the command and ``t_lock``.
Otherwise, from the plant signals: ``t_start`` = start of the torque-phase hand-over, the
last time before the off-going clutch unlocks at which the on-coming clutch torque rose
through ``T_THR`` = 10 N.m (above the open-clutch drag of plant-model check #6, ≤ 8.3 N.m)
while the off-going clutch was still locked — or the off-going unlock itself if the
on-coming clutch carried less than ``T_THR`` then (no hand-over: the engine flares); the
*inertia phase* starts at ``t_ip_start``, the first sample from ``t_start`` on at which
neither clutch is locked, and ends at ``t_lock``; the *torque phase* is
``[t_start, t_ip_start)``. The command time ``t_cmd`` is the last change of
``ctl_gear_tgt`` to b before ``t_lock``, else ``t_start`` (then ``t_shift`` excludes the fill
and ``t_cmd_source`` says so).

**Metrics** (window ``[t_cmd, t_lock + 0.5 s]``, per §6.1):
``t_shift = t_lock − t_cmd``; ``t_tp``, ``t_ip``; jerk from ``veh_a`` low-pass filtered by a
2nd-order Butterworth at 20 Hz run forward and backward (zero phase; the magnitude is the
square of the single pass, −6 dB at 20 Hz, as ``scipy.signal.filtfilt``) and differentiated
by central differences (``numpy.gradient``): ``j_peak``, ``j_peak_excl`` (without the 50 ms
after ``t_lock``), ``j_rms``, ``a_p2p``; torque dip ``D`` and ``D_excess`` on
``dct_T_halfshaft`` with ``T_ax,pre`` the mean over the 100 ms before ``t_start``;
overshoot ``O`` with the max over ``[t_ip_start, t_lock + 0.3 s]`` and ``T_ax,post`` the mean
over ``[t_lock + 0.3, t_lock + 0.5] s``; flare ``F`` [rpm]: upshift ``max(ω_e − R_a ω_w, 0)``
over ``[t_start, t_lock]``, downshift ``max(ω_e − R_b ω_w, 0)`` from the first time
``ω_e ≥ R_b ω_w`` to the window end or the end of the new gear's lock, whichever is first
(a clutch released after the shift, the fall-back to creep when braking below the gear's idle
speed, leaves the idling engine above ``R_b ω_w``: no flare of the shift); clutch energy ``E_k = ∫|T_k (ω_e − ω_inK)| dt`` over the
window; slip tracking ``e_rms``/``e_max`` of ``Δω_on − ctl_slip_ref`` over the inertia phase,
also relative to ``Δω_0`` = ``|Δω_on|`` at the start of the inertia phase; lock-up slip rate
``|Δω_on(t_lock) − Δω_on(t_lock − 20 ms)| / 20 ms``; post-lock ``T_ax`` peak-to-peak over
``[t_lock, t_lock + 0.5 s]``. A metric that cannot be formed (a phase that did not occur, a
column not logged, a window past the log's end) is NaN.

**Faults** (``detect_faults``): *tie-up* — both clutches locked on different gears, or both
carrying more than ``T_THR`` with opposite signs and the smaller more than 30 % of the
larger (I2: ``T_off < −0.3 T_in``), for at least 20 ms; *interlock* — the plant's
``dct_tieup_fault`` (two gears on one shaft), a non-zero ``ctl_fault``, or a change of the
engaged gear of a shaft whose clutch carries more than ``T_THR`` (I3: no fork motion on a
loaded shaft).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

RPM = math.pi / 30.0  # rad/s per rpm
# overall ratios engine / differential (gear x final drive), the plant's defaults
RATIOS: dict[int, float] = {1: 3.462 * 4.058, 2: 2.050 * 4.058, 3: 1.300 * 4.058,
                            4: 0.902 * 4.058, 5: 0.914 * 3.136, 6: 0.756 * 3.136,
                            -1: -3.987 * 3.136}
SHAFT: dict[int, int] = {1: 1, 3: 1, 5: 1, -1: 1, 2: 2, 4: 2, 6: 2}

REQUIRED = ("time", "eng_speed", "dct_w_in1", "dct_w_in2", "dct_w_diff", "dct_gear_1",
            "dct_gear_2", "clu1_T", "clu2_T", "veh_a", "dct_T_halfshaft")
# optional columns used when present (plant ground truth and the controller's diagnostics)
OPTIONAL = ("clu1_stuck", "clu2_stuck", "dct_tieup_fault", "ctl_phase", "ctl_gear_tgt",
            "ctl_slip_ref", "ctl_fault")
# what a master should record for these metrics (without `time`, which every log has)
LOG_COLUMNS = REQUIRED[1:] + OPTIONAL
T_THR = 10.0  # N.m: a clutch "carries torque" above this (open-clutch drag is below)
DW_LOCK = 1.0  # rad/s: lock fallback without the stuck flags (§6.1)
MIN_LOCK = 0.050  # s
MIN_TIEUP = 0.020  # s
TIEUP_RATIO = 0.3  # I2
POST = 0.5  # s after t_lock: window end
JERK_FC = 20.0  # Hz
PHASE_FILL, PHASE_TORQUE, PHASE_INERTIA, PHASE_LAUNCH = 1, 2, 3, 7


class LogError(ValueError):
    """A log that cannot be analysed (a missing column, mismatched lengths, bad time)."""


@dataclass
class Shift:
    """One detected shift and its §6.1 metrics (SI units except ``F_rpm``; NaN = n/a)."""

    gear_from: int
    gear_to: int
    kind: str  # "up" (R_b < R_a) or "down"
    power_on: bool  # the axle torque before the shift was positive (traction)
    clutch_off: int  # 1 or 2
    clutch_on: int
    t_cmd: float
    t_cmd_source: str  # "ctl_gear_tgt" or "t_start" (fill not included)
    t_start: float
    t_ip_start: float
    t_lock: float
    t_end: float
    phase_source: str  # "ctl_phase" or "signals"
    t_shift: float = math.nan
    t_tp: float = math.nan
    t_ip: float = math.nan
    t_lat: float = math.nan
    j_peak: float = math.nan
    j_peak_excl: float = math.nan
    j_rms: float = math.nan
    a_p2p: float = math.nan
    T_ax_pre: float = math.nan
    T_ax_post: float = math.nan
    D: float = math.nan
    D_excess: float = math.nan
    O: float = math.nan
    F_rpm: float = math.nan
    E_on: float = math.nan
    E_off: float = math.nan
    E: float = math.nan
    e_rms: float = math.nan
    e_rms_rel: float = math.nan
    e_max: float = math.nan
    e_max_rel: float = math.nan
    slip_rate_lock: float = math.nan
    post_lock_p2p: float = math.nan
    tieup: bool = False
    faults: list[str] = field(default_factory=list)

    def as_dict(self) -> dict:
        """Plain dict (for a JSON summary)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Fault:
    """A fault interval: ``kind`` is "tieup" or "interlock", ``detail`` says which rule."""

    kind: str
    detail: str
    t_begin: float
    t_end: float


# ---- signal helpers ------------------------------------------------------------------------
def butter2_lowpass(fc: float, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients (b, a) of the digital 2nd-order Butterworth low-pass (bilinear transform
    with pre-warping), as ``scipy.signal.butter(2, fc, fs=fs)``."""
    if not 0.0 < fc < fs / 2.0:
        raise ValueError(f"cut-off {fc} Hz must be in (0, fs/2 = {fs / 2} Hz)")
    k = math.tan(math.pi * fc / fs)
    norm = 1.0 + math.sqrt(2.0) * k + k * k
    b0 = k * k / norm
    b = np.array([b0, 2.0 * b0, b0])
    a = np.array([1.0, 2.0 * (k * k - 1.0) / norm, (1.0 - math.sqrt(2.0) * k + k * k) / norm])
    return b, a


def _lfilter2(b: np.ndarray, a: np.ndarray, x: np.ndarray, x0: float) -> np.ndarray:
    """Direct form II transposed biquad, started in the steady state of a constant x0."""
    # steady state of z for a constant input x0 (output y0 = x0 since the DC gain is 1)
    y0 = x0 * b.sum() / a.sum()
    z1 = b[1] * x0 - a[1] * y0 + (b[2] * x0 - a[2] * y0)
    z2 = b[2] * x0 - a[2] * y0
    # the recursion y_n = b0 x_n + z1, z1 = b1 x_n - a1 y_n + z2, z2 = b2 x_n - a2 y_n in C
    # (scipy's lfilter: the same values to ~1e-14 of a Python loop over the samples, which
    # took 3 ms for the 1.6 s of a sweep case, a third of its metrics' cost)
    from scipy.signal import lfilter
    return lfilter(b, a, np.asarray(x, dtype=float), zi=np.array([z1, z2]))[0]


def filtfilt2(b: np.ndarray, a: np.ndarray, x: np.ndarray, padlen: int) -> np.ndarray:
    """Zero-phase forward-backward filtering with odd-reflection padding of ``padlen``
    samples at both ends (as ``scipy.signal.filtfilt``)."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n < 2:
        return x.copy()
    p = max(0, min(padlen, n - 1))
    ext = np.concatenate([2 * x[0] - x[p:0:-1], x, 2 * x[-1] - x[-2:-p - 2:-1]]) if p else x
    y = _lfilter2(b, a, ext, ext[0])
    y = _lfilter2(b, a, y[::-1], y[-1])[::-1]
    return y[p:p + n]


def jerk(time: np.ndarray, accel: np.ndarray, fc: float = JERK_FC) -> tuple[np.ndarray,
                                                                             np.ndarray]:
    """(filtered acceleration, jerk) per the §6.1 definition; uniform sampling assumed."""
    dt = float(np.median(np.diff(time)))
    fs = 1.0 / dt
    b, a = butter2_lowpass(fc, fs)
    a_f = filtfilt2(b, a, accel, padlen=int(3 * fs / fc))
    return a_f, np.gradient(a_f, time)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[begin, end) index pairs of the True runs of a boolean array."""
    m = np.concatenate([[False], np.asarray(mask, dtype=bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def check_log(log: dict) -> None:
    """Raises LogError if a required column is missing or the columns do not line up."""
    missing = [c for c in REQUIRED if c not in log]
    if missing:
        raise LogError(f"log lacks the column(s) {missing} (needs {list(REQUIRED)})")
    n = len(log["time"])
    for k, v in log.items():
        if len(v) != n:
            raise LogError(f"column {k!r} has {len(v)} samples, 'time' has {n}")
    if n < 3 or np.any(np.diff(log["time"]) <= 0):
        raise LogError("'time' must be strictly increasing with at least 3 samples")


def locked(log: dict, clutch: int) -> np.ndarray:
    """Boolean lock state of clutch 1 or 2 (stuck flag, or the slip fallback)."""
    name = f"clu{clutch}_stuck"
    if name in log:
        return np.asarray(log[name]) > 0.5
    return np.abs(log["eng_speed"] - log[f"dct_w_in{clutch}"]) < DW_LOCK


def locked_gear(log: dict) -> np.ndarray:
    """Per sample: the gear the engine is locked to (0 if none; at most one clutch locked on
    an engaged gear, else the sample is a tie-up and reported as 0)."""
    g1 = np.rint(log["dct_gear_1"]).astype(int)
    g2 = np.rint(log["dct_gear_2"]).astype(int)
    l1 = locked(log, 1) & (g1 != 0)
    l2 = locked(log, 2) & (g2 != 0)
    out = np.zeros(len(g1), dtype=int)
    out[l1 & ~l2] = g1[l1 & ~l2]
    out[l2 & ~l1] = g2[l2 & ~l1]
    return out


def _window(t: np.ndarray, t0: float, t1: float) -> np.ndarray:
    return (t >= t0 - 1e-12) & (t <= t1 + 1e-12)


def _mean(x: np.ndarray) -> float:
    return float(np.mean(x)) if len(x) else math.nan


def _max(x: np.ndarray) -> float:
    return float(np.max(x)) if len(x) else math.nan


# ---- detection -----------------------------------------------------------------------------
def detect_shifts(log: dict, t_thr: float = T_THR) -> list[Shift]:
    """All shifts of a log with their §6.1 metrics (see the module doc)."""
    check_log(log)
    t = np.asarray(log["time"], dtype=float)
    dt = float(np.median(np.diff(t)))
    g = locked_gear(log)
    runs = [(i, j) for (i, j) in _runs(g != 0) if t[j - 1] - t[i] + dt >= MIN_LOCK - 1e-9]
    # split runs where the gear changes without an unlocked sample in between
    lock_runs: list[tuple[int, int, int]] = []
    for i, j in runs:
        k = i
        for m in range(i + 1, j + 1):
            if m == j or g[m] != g[k]:
                lock_runs.append((k, m, int(g[k])))
                k = m
    a_f, j_sig = jerk(t, np.asarray(log["veh_a"], dtype=float))
    faults = detect_faults(log, t_thr)
    phase = np.rint(log["ctl_phase"]).astype(int) % 10 if "ctl_phase" in log else None
    shifts = []
    for (i0, j0, ga), (i1, j1, gb) in zip(lock_runs, lock_runs[1:]):
        if ga == gb:
            continue
        if phase is not None and np.any(phase[j0:i1] == PHASE_LAUNCH):
            continue  # a launch control's take-up, not a shift
        shifts.append(_measure(log, t, dt, ga, gb, j0, (i1, j1), a_f, j_sig, faults, t_thr,
                               phase))
    return shifts


def _measure(log, t, dt, ga, gb, j_off_end, lock_run, a_f, j_sig, faults, t_thr,
             phase) -> Shift:
    i_lock, j_lock_end = lock_run
    c_off, c_on = SHAFT[ga], SHAFT[gb]
    if c_off == c_on:  # same-shaft shift: the clutch re-engages on the new gear
        c_off_t = c_on_t = c_on
    else:
        c_off_t, c_on_t = c_off, c_on
    we, ww = log["eng_speed"], log["dct_w_diff"]
    T_on, T_off = log[f"clu{c_on_t}_T"], log[f"clu{c_off_t}_T"]
    off_locked = locked(log, c_off_t)
    t_lock = float(t[i_lock])
    # start of the hand-over: search back from the off-going lock end for the last rise of
    # the on-coming clutch torque through t_thr while the off-going clutch was locked
    k = j_off_end - 1
    if c_on_t != c_off_t:
        while k > 0 and off_locked[k - 1] and abs(T_on[k - 1]) > t_thr:
            k -= 1
    i_start = k if (c_on_t != c_off_t and abs(T_on[k]) > t_thr) else j_off_end
    i_start = min(i_start, i_lock)
    t_start = float(t[i_start])
    # command
    t_cmd, src = t_start, "t_start"
    if "ctl_gear_tgt" in log:
        tgt = np.rint(log["ctl_gear_tgt"]).astype(int)
        ch = np.flatnonzero((tgt[1:i_lock + 1] == gb) & (tgt[:i_lock] != gb)) + 1
        if len(ch):
            t_cmd, src = float(t[ch[-1]]), "ctl_gear_tgt"
    t_end = t_lock + POST
    win = _window(t, t_cmd, t_end)
    in_shift = _window(t, t_cmd, t_lock)
    # phases
    neither = ~off_locked & ~locked(log, c_on_t)
    after = np.flatnonzero(neither & (t >= t_start - 1e-12) & (t <= t_lock))
    i_ip = int(after[0]) if len(after) else i_lock
    t_ip_start = float(t[i_ip])
    if phase is not None:  # ctl_phase logged (mod 10, from detect_shifts)
        phase_source = "ctl_phase"
        t_tp = float(np.count_nonzero(in_shift & (phase == PHASE_TORQUE)) * dt)
        t_ip = float(np.count_nonzero(in_shift & (phase == PHASE_INERTIA)) * dt)
        fills = np.flatnonzero(in_shift & (phase == PHASE_FILL))
        t_lat = float(t[fills[0]] - t_cmd) if (len(fills) and src == "ctl_gear_tgt") \
            else math.nan
    else:
        phase_source = "signals"
        t_tp = t_ip_start - t_start
        t_ip = t_lock - t_ip_start if len(after) else math.nan
        t_lat = math.nan
    r_a, r_b = RATIOS[ga], RATIOS[gb]
    kind = "up" if abs(r_b) < abs(r_a) else "down"
    tax = np.asarray(log["dct_T_halfshaft"], dtype=float)
    pre = _window(t, t_start - 0.1, t_start - dt / 2) if i_start > 0 else np.zeros_like(win)
    T_pre = _mean(tax[pre])
    post = _window(t, t_lock + 0.3, t_lock + 0.5)
    complete = t[-1] >= t_end - 1e-9
    T_post = _mean(tax[post]) if complete else math.nan
    s = Shift(gear_from=ga, gear_to=gb, kind=kind, power_on=bool(T_pre > 0),
              clutch_off=c_off, clutch_on=c_on, t_cmd=t_cmd, t_cmd_source=src,
              t_start=t_start, t_ip_start=t_ip_start, t_lock=t_lock, t_end=t_end,
              phase_source=phase_source, t_shift=t_lock - t_cmd, t_tp=t_tp, t_ip=t_ip,
              t_lat=t_lat, T_ax_pre=T_pre, T_ax_post=T_post)
    # jerk
    if complete:
        jw = np.abs(j_sig[win])
        s.j_peak = _max(jw)
        s.j_rms = float(np.sqrt(np.mean(j_sig[win] ** 2)))
        excl = win & ~((t > t_lock) & (t < t_lock + 0.05))
        s.j_peak_excl = _max(np.abs(j_sig[excl]))
        s.a_p2p = float(np.ptp(a_f[win]))
        s.post_lock_p2p = float(np.ptp(tax[_window(t, t_lock, t_end)]))
    # torque dip in the torque phase
    tp_win = _window(t, t_start, t_ip_start)
    if T_pre and np.isfinite(T_pre) and np.any(tp_win) and t_ip_start > t_start:
        tmin = float(np.min(tax[tp_win]))
        s.D = (T_pre - tmin) / T_pre
        s.D_excess = ((r_b / r_a) * T_pre - tmin) / T_pre
    if complete and T_post:
        s.O = (_max(tax[_window(t, t_ip_start, t_lock + 0.3)]) - T_post) / T_post
    # flare
    if kind == "up":
        s.F_rpm = max(0.0, _max((we - r_a * ww)[_window(t, t_start, t_lock)])) / RPM
    else:
        # after the synchronisation, while the new gear drives: once its clutch opens again
        # (the vehicle braked below the gear's idle speed, the fall-back to creep in 1st) the
        # idling engine above R_b ω_w is no flare of this shift
        d_b = we - r_b * ww
        driving = win & (np.arange(len(t)) < j_lock_end)
        reached = np.flatnonzero(driving & (d_b >= 0.0))
        s.F_rpm = (max(0.0, _max(d_b[reached[0]:][driving[reached[0]:]])) / RPM
                   if len(reached) else 0.0)
    # clutch energies over the window
    e = {}
    for c in (1, 2):
        p = np.abs(log[f"clu{c}_T"] * (we - log[f"dct_w_in{c}"]))
        e[c] = float(np.trapezoid(p[win], t[win])) if np.count_nonzero(win) > 1 else 0.0
    s.E_on, s.E_off = e[c_on], e[c_off] if c_off != c_on else 0.0
    s.E = s.E_on + s.E_off if c_off != c_on else e[c_on]
    # slip tracking and lock-up
    slip_on = we - log[f"dct_w_in{c_on_t}"]
    ip = _window(t, t_ip_start, t_lock)
    if "ctl_slip_ref" in log and np.count_nonzero(ip) > 1:
        err = (slip_on - log["ctl_slip_ref"])[ip]
        s.e_rms = float(np.sqrt(np.mean(err ** 2)))
        s.e_max = float(np.max(np.abs(err)))
        dw0 = abs(float(slip_on[i_ip]))
        if dw0 > 0:
            s.e_rms_rel, s.e_max_rel = s.e_rms / dw0, s.e_max / dw0
    k20 = int(round(0.020 / dt))
    if i_lock - k20 >= 0:
        s.slip_rate_lock = abs(float(slip_on[i_lock] - slip_on[i_lock - k20])) / (k20 * dt)
    for f in faults:
        if f.t_end >= t_cmd and f.t_begin <= t_end:
            s.faults.append(f"{f.kind}:{f.detail}@{f.t_begin:.3f}")
            s.tieup = s.tieup or f.kind == "tieup"
    return s


def analyze(log: dict, t_thr: float = T_THR) -> tuple[list[Shift], list[Fault]]:
    """(detect_shifts(log), detect_faults(log)): the shifts and every fault of the log."""
    return detect_shifts(log, t_thr), detect_faults(log, t_thr)


def detect_faults(log: dict, t_thr: float = T_THR) -> list[Fault]:
    """Tie-up and interlock intervals over the whole log (see the module doc)."""
    check_log(log)
    t = np.asarray(log["time"], dtype=float)
    dt = float(np.median(np.diff(t)))
    T1, T2 = np.asarray(log["clu1_T"], float), np.asarray(log["clu2_T"], float)
    g1 = np.rint(log["dct_gear_1"]).astype(int)
    g2 = np.rint(log["dct_gear_2"]).astype(int)
    out: list[Fault] = []

    def add(mask, kind, detail, min_len):
        for i, j in _runs(mask):
            if (j - i) * dt >= min_len - 1e-9:
                out.append(Fault(kind, detail, float(t[i]), float(t[j - 1])))

    both_locked = locked(log, 1) & locked(log, 2) & (g1 != 0) & (g2 != 0) & (g1 != g2)
    add(both_locked, "tieup", "both clutches locked on different gears", MIN_TIEUP)
    small = np.minimum(np.abs(T1), np.abs(T2))
    opposed = ((T1 * T2 < 0) & (small > t_thr)
               & (small > TIEUP_RATIO * np.maximum(np.abs(T1), np.abs(T2))))
    add(opposed & ~both_locked, "tieup", "clutch torques opposed", MIN_TIEUP)
    if "dct_tieup_fault" in log:
        add(np.asarray(log["dct_tieup_fault"]) > 0.5, "interlock", "dct_tieup_fault", 0.0)
    if "ctl_fault" in log:
        add(np.rint(log["ctl_fault"]).astype(int) != 0, "interlock", "ctl_fault", 0.0)
    for c, gs, T in ((1, g1, T1), (2, g2, T2)):
        moved = np.concatenate([[False], gs[1:] != gs[:-1]])
        add(moved & (np.abs(T) > t_thr), "interlock",
            f"gear change on loaded shaft {c}", 0.0)
    return sorted(out, key=lambda f: f.t_begin)


# ---- §6.4 nominal shift band (power-on upshifts at the E1 operating point) -----------------
# metric -> (lower, upper); None = unbounded. post_lock_rel = post-lock T_ax p-p / T_ax,post.
NOMINAL_BAND: dict[str, tuple[float | None, float | None]] = {
    "t_tp": (0.10, 0.25), "t_ip": (0.25, 0.50), "t_shift": (None, 0.80),
    "j_peak": (None, 10.0), "D_excess": (None, 0.10), "O": (None, 0.15), "F_rpm": (None, 30.0),
    "e_rms_rel": (None, 0.05), "slip_rate_lock": (None, 100.0), "post_lock_rel": (None, 0.2),
}


# §6.4 "every shift type": power-on downshifts (kickdown skips included; F of a downshift is
# the engine's overshoot over the target gear's speed) and coast (power-off) shifts
POWER_ON_DOWN_BAND: dict[str, tuple[float | None, float | None]] = {
    "t_shift": (None, 0.80), "j_peak": (None, 15.0), "F_rpm": (None, 50.0),
}
COAST_BAND: dict[str, tuple[float | None, float | None]] = {
    "j_peak": (None, 10.0), "F_rpm": (None, 30.0),
}


# the §6.4 shift types, as shift_type names them
SHIFT_TYPES = ("power-on up", "power-on down", "coast up", "coast down")


def shift_type(s: Shift) -> str:
    """"power-on up", "power-on down", "coast up" or "coast down" (§6.4 shift types; power
    on = traction before the shift, T_ax,pre > 0)."""
    return f"{'power-on' if s.power_on else 'coast'} {s.kind}"


def band_of(s: Shift) -> dict[str, tuple[float | None, float | None]]:
    """The §6.4 band of the shift's type: the nominal band for power-on upshifts."""
    return {"power-on up": NOMINAL_BAND, "power-on down": POWER_ON_DOWN_BAND}.get(
        shift_type(s), COAST_BAND)


def band_check(s: Shift) -> dict[str, bool]:
    """Pass/fail of each §6.4 threshold of the shift's type ([`band_of`]) for one shift (a
    metric that could not be formed, NaN, fails), plus "tieup" (no tie-up) and "faults" (no
    fault in the window)."""
    values = {**s.as_dict(), "post_lock_rel": (s.post_lock_p2p / s.T_ax_post
                                              if s.T_ax_post else math.nan)}
    out = {}
    for name, (lo, hi) in band_of(s).items():
        v = values[name]
        out[name] = bool(np.isfinite(v) and (lo is None or v >= lo) and (hi is None or v <= hi))
    out["tieup"] = not s.tieup
    out["faults"] = not s.faults
    return out


# ---- output --------------------------------------------------------------------------------
REPORT_COLUMNS = (("shift", None, ""), ("t_lock", "t_lock", "{:.3f}"),
                  ("t_shift [s]", "t_shift", "{:.3f}"), ("t_tp [s]", "t_tp", "{:.3f}"),
                  ("t_ip [s]", "t_ip", "{:.3f}"), ("j_peak [m/s³]", "j_peak", "{:.1f}"),
                  ("j_rms [m/s³]", "j_rms", "{:.2f}"), ("D", "D", "{:.3f}"),
                  ("D_excess", "D_excess", "{:.3f}"), ("O", "O", "{:.3f}"),
                  ("F [rpm]", "F_rpm", "{:.0f}"), ("E_on [J]", "E_on", "{:.0f}"),
                  ("E_off [J]", "E_off", "{:.0f}"), ("e_rms [rad/s]", "e_rms", "{:.2f}"),
                  ("slip rate [rad/s²]", "slip_rate_lock", "{:.0f}"),
                  ("faults", None, ""))


def report(shifts: list[Shift]) -> str:
    """A markdown table of the shifts (one row each; n/a for metrics that do not apply)."""
    head = "| " + " | ".join(c[0] for c in REPORT_COLUMNS) + " |"
    rows = [head, "|" + "---|" * len(REPORT_COLUMNS)]
    for s in shifts:
        cells = []
        for title, attr, fmt in REPORT_COLUMNS:
            if title == "shift":
                cells.append(f"{s.gear_from}→{s.gear_to} ({s.kind}, "
                             f"{'power-on' if s.power_on else 'coast'})")
            elif title == "faults":
                cells.append(", ".join(s.faults) if s.faults else "none")
            else:
                v = getattr(s, attr)
                cells.append("n/a" if v is None or (isinstance(v, float) and math.isnan(v))
                             else fmt.format(v))
        rows.append("| " + " | ".join(cells) + " |")
    if not shifts:
        rows.append("| (no shifts) |" + " |" * (len(REPORT_COLUMNS) - 1))
    return "\n".join(rows) + "\n"


def plot_drive(log: dict, shifts: list[Shift], path: str | Path, title: str = "") -> Path:
    """One PNG per drive: speeds, clutch torques, axle torque, acceleration and jerk, gears,
    with the shift windows shaded."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = log["time"]
    a_f, j_sig = jerk(t, np.asarray(log["veh_a"], dtype=float))
    fig, ax = plt.subplots(5, 1, figsize=(11, 13), sharex=True)
    ax[0].plot(t, log["eng_speed"] / RPM, label="engine")
    ax[0].plot(t, log["dct_w_in1"] / RPM, label="shaft 1")
    ax[0].plot(t, log["dct_w_in2"] / RPM, label="shaft 2")
    ax[0].set_ylabel("speed [rpm]")
    ax[1].plot(t, log["clu1_T"], label="K1")
    ax[1].plot(t, log["clu2_T"], label="K2")
    ax[1].set_ylabel("clutch torque [N·m]")
    ax[2].plot(t, log["dct_T_halfshaft"], label="T_ax")
    ax[2].set_ylabel("axle torque [N·m]")
    ax[3].plot(t, log["veh_a"], lw=0.5, alpha=0.5, label="veh_a")
    ax[3].plot(t, a_f, label="filtered 20 Hz")
    ax3b = ax[3].twinx()
    ax3b.plot(t, j_sig, color="k", lw=0.5, label="jerk")
    ax3b.set_ylabel("jerk [m/s³]")
    ax[3].set_ylabel("accel. [m/s²]")
    ax[4].step(t, log["dct_gear_1"], where="post", label="gear shaft 1")
    ax[4].step(t, log["dct_gear_2"], where="post", label="gear shaft 2")
    ax[4].plot(t, locked_gear(log), "k:", label="locked gear")
    ax[4].set_ylabel("gear")
    ax[4].set_xlabel("time [s]")
    for a in ax:
        for s in shifts:
            a.axvspan(s.t_cmd, s.t_lock, color="orange", alpha=0.2)
        a.legend(loc="upper right", fontsize=7)
        a.grid(True, lw=0.3)
    fig.suptitle(title or f"{len(shifts)} shifts")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def load_log(path: str | Path) -> dict[str, np.ndarray]:
    """A CSV log (first column ``time``, header of variable names, as fmpy writes it)."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    if not rows:
        raise LogError(f"{path}: empty file")
    names = [h.strip().strip('"') for h in rows[0]]
    if names[0] != "time":
        raise LogError(f"{path}: the first column is {names[0]!r}, not 'time'")
    data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    return {n: data[:, k] for k, n in enumerate(names)}
