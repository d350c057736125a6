"""The native closed-loop runner (runner/, ``dct-run``) from Python.

``dct-run`` loads both packed FMUs through the Rust ``fmi`` crate and runs the equal-name closed
loop of closed_loop.run_closed_loop without a Python call per step; its log is a ``.npy`` file of
structured records (runner/src/npy.rs) that ``load_log`` reads into {name: array}.

    from dct_tools.runner import run_native
    log = run_native({"duration": 2.0, "drv_pedal": [(0, 0.3)], "plant_start": {...}})
    log["veh_v"], log["_error"]

``Runner`` keeps one ``dct-run --serve`` process (the FMUs extracted once) for many runs; a run
that exceeds its timeout kills the process (the next run starts a new one).
"""

from __future__ import annotations

import json
import os
import queue
import subprocess
import tempfile
import threading
from pathlib import Path

import numpy as np

from . import CONTROLLER_FMU, PLANT_FMU, ROOT


class RunnerError(RuntimeError):
    """The runner could not run a case (it is missing, it died, it timed out)."""


def runner_binary() -> Path:
    """``$DCT_RUN`` or target/release/dct-run (``cargo build --release -p dct-runner``)."""
    path = Path(os.environ.get("DCT_RUN", ROOT / "target" / "release" / "dct-run"))
    if not path.is_file():
        raise RunnerError(f"{path} does not exist: build it with "
                          f"cargo build --release -p dct-runner")
    return path


def scenario_json(sc: dict) -> dict:
    """A closed_loop scenario dict as plain JSON values (tuples to lists, numpy to float)."""
    out = {}
    for k, v in sc.items():
        if k in ("plant_start", "controller_start"):
            out[k] = {n: float(x) for n, x in (v or {}).items()}
        elif k == "sensor_faults":
            # [{"name", "t", "kind": stuck | offset | noise | zero, "value"?, "seed"?}, ...]
            out[k] = [{n: (x if n in ("name", "kind") else int(x) if n == "seed" else float(x))
                       for n, x in f.items()} for f in v]
        elif isinstance(v, (list, tuple)):
            out[k] = [[float(t), float(x)] for t, x in v]
        else:
            out[k] = float(v)
    return out


# np.load reads the .npy header with ast.literal_eval, and CPython 3.11's AST constructor keeps
# its recursion depth in state shared between threads: two threads parsing at once can raise
# "SystemError: AST constructor recursion depth mismatch" (python/cpython#106905; seen in
# tools/sensor_faults.py's thread pool on a fresh clone), so the loads take turns
_LOAD_LOCK = threading.Lock()


def load_log(path) -> dict[str, np.ndarray]:
    """A dct-run log (.npy of structured records) as {name: float array}."""
    with _LOAD_LOCK:
        rec = np.load(path, allow_pickle=False)
    return {n: np.ascontiguousarray(rec[n]) for n in rec.dtype.names}


class Runner:
    """One ``dct-run --serve`` process over both FMUs (extracted once when it starts)."""

    def __init__(self, plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU, binary=None):
        self.cmd = [str(binary or runner_binary()), "--serve", "--plant", str(plant_fmu),
                    "--controller", str(controller_fmu)]
        self.proc: subprocess.Popen | None = None
        self._lines: queue.Queue = queue.Queue()
        self._stderr: list[str] = []

    def _start(self):
        self.proc = subprocess.Popen(self.cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, bufsize=1)
        self._lines = queue.Queue()
        self._stderr = []
        proc, lines, errs = self.proc, self._lines, self._stderr
        threading.Thread(target=lambda: [lines.put(x) for x in proc.stdout] + [lines.put(None)],
                         daemon=True).start()
        threading.Thread(target=lambda: errs.extend(proc.stderr), daemon=True).start()

    def run(self, scenario: dict, out, timeout: float | None = None, record=(),
            no_op_steps=False, step=None, restore_every=None) -> dict:
        """Runs one scenario, writes its log to `out`; dct-run's JSON answer ({"ok", "error",
        "steps", "loop_s", "per_step_us", "plant_guid", "controller_guid"}). Raises
        RunnerError if the process dies or the run takes longer than `timeout` [s].
        `restore_every` [s]: both FMUs continue in fresh instances restored from their
        serialized states at every multiple of it."""
        if self.proc is None or self.proc.poll() is not None:
            self._start()
        req = {"scenario": scenario_json(scenario), "out": str(out), "record": list(record),
               "no_op_steps": bool(no_op_steps)}
        if step is not None:
            req["step"] = float(step)
        if restore_every is not None:
            req["restore_every"] = float(restore_every)
        try:
            self.proc.stdin.write(json.dumps(req) + "\n")
            self.proc.stdin.flush()
            line = self._lines.get(timeout=timeout)
        except queue.Empty:
            self.close(kill=True)
            raise RunnerError(f"timeout: the run took longer than {timeout} s") from None
        except OSError as e:
            line = None
            self._stderr.append(str(e))
        if line is None:
            code = self.proc.wait()
            tail = "".join(self._stderr)[-500:].strip()
            self.proc = None
            raise RunnerError(f"dct-run exited with status {code}: {tail}")
        return json.loads(line)

    def close(self, kill=False):
        if self.proc is not None:
            try:
                if kill:
                    self.proc.kill()
                else:
                    self.proc.stdin.close()  # dct-run --serve ends at the end of its input
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait()
            self.proc = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def run_native(scenario: dict, plant_fmu=PLANT_FMU, controller_fmu=CONTROLLER_FMU,
               record=(), no_op_steps=False, step=None, restore_every=None) -> dict:
    """closed_loop.run_closed_loop through dct-run: {name: array} of the log plus "_error"
    (None or the message of the FMU call that failed; the log ends there) and "_run" (the
    runner's answer: loop wall time, per-step time, both GUIDs). `restore_every`: see
    Runner.run."""
    with tempfile.TemporaryDirectory() as tmp, Runner(plant_fmu, controller_fmu) as r:
        out = Path(tmp) / "log.npy"
        reply = r.run(scenario, out, record=record, no_op_steps=no_op_steps, step=step,
                      restore_every=restore_every)
        log = load_log(out) if out.is_file() else {}
    log["_error"] = reply.get("error")
    log["_run"] = reply
    return log
