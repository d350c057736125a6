"""A third-party shift controller: timers, fixed ramps and fixed shift speeds, no model.

It shows that DctPlant needs nothing from the project's controller: it reads only the
sensors of interface.md (``eng_speed``, ``dct_w_diff``, ``act_x_*``) and writes only the
actuator inputs (``eng_throttle_cmd``, ``hyd_i_N215``/``N216``/``N217``, ``hyd_u_N88`` …
``N92``), the way a simple bench TCU would. From a standstill in neutral it engages 1st and
preselects 2nd (mux A: N88 → SF13 to 1st, N90 → SF24 to 2nd), launches on K1 with a fill
pulse and a pressure ramp, then does clutch-to-clutch upshifts 1→2 and 2→3 at fixed output
speeds (for 2→3 the fork SF13 goes from 1st to 3rd with N89 once K1 is open, retried if
the sleeve does not engage).

The pressure → current map is the plant's documented static characteristic
(``scenarios.current_for_pressure``, plant-model §6.2), the fill pulse ``FILL_CURRENT`` for
``FILL_TIME``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from scenarios import BAR, FILL_CURRENT, FILL_TIME, current_for_pressure, piecewise_linear

X_ENGAGED = 0.007  # m: a fork beyond this is taken as engaged (plant: +-8 mm)
X_BACK = 0.002  # m: back-off target after a dog clash (before the cone, plant s_1 = 3 mm)
W_IDLE = 78.54  # rad/s (750 rpm)
# output speeds [rad/s] for the upshifts (about 19 and 32 km/h with r_w = 0.31 m)
W_UP = {1: 17.0, 2: 29.0}
# clutch-to-clutch hand-over from the shift start (s, pressure): fill pulse first on `on`
ON_PROFILE = [(FILL_TIME, 1.0 * BAR), (0.15, 1.2 * BAR), (0.30, 4.5 * BAR),
              (0.60, 5.5 * BAR), (0.90, 10.0 * BAR)]
OFF_PROFILE = [(0.0, 10.0 * BAR), (0.10, 10.0 * BAR), (0.20, 2.0 * BAR), (0.35, 0.0)]
SHIFT_DONE = 1.0  # s after the shift start


@dataclass
class TimerController:
    """Call ``step(t, sensors)`` once per communication step; it returns the actuator
    commands (a dict of interface names) to set before that step."""

    throttle: float = 0.20  # rad, during the drive
    t_launch: float = 0.5  # s: launch start (after the forks engaged)
    gear: int = 0  # gear the controller believes is driving (0 before the launch)
    log: list[tuple[float, str]] = field(default_factory=list)
    _idle_i: float = 0.0
    _shift_t0: float | None = None
    _shift_to: int = 0
    _fork_t0: float | None = None
    _fork_tries: int = 0
    _backing: bool = False

    def _idle_throttle(self, w_e: float, h: float) -> float:
        err = W_IDLE - w_e
        self._idle_i = min(0.1, max(-0.02, self._idle_i + 0.002 * err * h))
        return min(0.2, max(0.0, 0.026 + self._idle_i + 0.002 * err))

    def step(self, t: float, s: dict[str, float], h: float = 1e-3) -> dict[str, float]:
        """Commands for the step starting at ``t`` from the sensor values ``s``."""
        cmd: dict[str, float] = {"hyd_i_N217": 0.35, "hyd_u_N92": False,
                                 "hyd_u_N88": False, "hyd_u_N89": False,
                                 "hyd_u_N90": False, "hyd_u_N91": False}
        p1 = p2 = 0.0
        fill1 = fill2 = False
        if self.gear == 0:  # standstill: engage 1st and 2nd, then launch on K1
            cmd["hyd_u_N88"] = s["act_x_SF13"] < X_ENGAGED
            cmd["hyd_u_N90"] = s["act_x_SF24"] < X_ENGAGED
            cmd["eng_throttle_cmd"] = self._idle_throttle(s["eng_speed"], h)
            if t >= self.t_launch and s["act_x_SF13"] >= X_ENGAGED:
                self.gear = 1
                self._shift_t0 = t
                self._shift_to = 1
                self.log.append((t, "launch"))
        if self.gear >= 1:
            cmd["eng_throttle_cmd"] = self.throttle
        if self._shift_to == 1 and self.gear == 1 and self._shift_t0 is not None:
            tau = t - self._shift_t0
            fill1 = tau < FILL_TIME
            p1 = piecewise_linear([(0.0, 1.0 * BAR), (0.1, 1.6 * BAR), (1.0, 5.0 * BAR),
                                   (1.4, 10.0 * BAR)], tau)
            if tau > 1.5:
                self._shift_t0, self._shift_to = None, 0
        elif self._shift_t0 is not None:  # clutch-to-clutch upshift in progress
            tau = t - self._shift_t0
            p_on = piecewise_linear(ON_PROFILE, tau)
            p_off = piecewise_linear(OFF_PROFILE, tau)
            on_is_2 = self._shift_to % 2 == 0
            fill1, fill2 = (False, tau < FILL_TIME) if on_is_2 else (tau < FILL_TIME, False)
            p1, p2 = (p_off, p_on) if on_is_2 else (p_on, p_off)
            if tau >= SHIFT_DONE:
                self.log.append((t, f"in {self._shift_to}"))
                self.gear, self._shift_t0 = self._shift_to, None
                if self.gear == 2:  # K1 is open: move SF13 from 1st to 3rd
                    self._fork_t0, self._fork_tries = t, 1
        elif self.gear >= 1:  # driving in a gear: hold its clutch, watch the shift speed
            p1, p2 = (10.0 * BAR, 0.0) if self.gear % 2 == 1 else (0.0, 10.0 * BAR)
            nxt = self.gear + 1
            ready = nxt == 2 or (nxt == 3 and s["act_x_SF13"] <= -X_ENGAGED)
            if self.gear in W_UP and s["dct_w_diff"] > W_UP[self.gear] and ready:
                self._shift_t0, self._shift_to = t, nxt
                self.log.append((t, f"shift {self.gear}->{nxt}"))
        if self._fork_t0 is not None:  # preselection of 3rd, backed off and retried
            x = s["act_x_SF13"]
            if x <= -X_ENGAGED:
                self._fork_t0 = None
                self.log.append((t, "3rd preselected"))
            elif not self._backing and t - self._fork_t0 < 0.4:
                cmd["hyd_u_N89"] = True
            elif not self._backing and self._fork_tries < 5:
                self._backing = True  # dog clash: pull the sleeve back before the cone
                self._fork_t0 = t
                self.log.append((t, f"back off 3rd at {x * 1e3:.1f} mm"))
            elif self._backing and x < -X_BACK and t - self._fork_t0 < 0.3:
                cmd["hyd_u_N88"] = True
            elif self._backing:
                self._backing = False
                self._fork_t0, self._fork_tries = t, self._fork_tries + 1
                self.log.append((t, "retry 3rd"))
            else:
                self._fork_t0 = None
                self.log.append((t, "3rd failed"))
        cmd["hyd_i_N215"] = FILL_CURRENT if fill1 else current_for_pressure(p1)
        cmd["hyd_i_N216"] = FILL_CURRENT if fill2 else current_for_pressure(p2)
        cmd["eng_spark_adv"] = 20.0
        return cmd


SENSORS = ("eng_speed", "dct_w_in1", "dct_w_in2", "dct_w_diff", "hyd_p_c1", "hyd_p_c2",
           "hyd_p_line", "act_x_SF13", "act_x_SF24", "act_x_SF5N", "act_x_SF6R", "oil_T",
           "eng_p_man")


def run_timer_drive(duration: float = 12.0, record: tuple[str, ...] = (),
                    start_values: dict | None = None,
                    controller: TimerController | None = None) -> tuple[dict, TimerController]:
    """Runs the controller against a fresh DctPlant (fmpy, 1 ms, standstill idle start);
    returns ({name: array} of ``record``, the controller with its event log)."""
    from dctsim import Sim

    ctl = controller or TimerController()
    sv = {"init_mode": 0, **(start_values or {})}
    with Sim(start_values=sv) as sim:
        def control(s: Sim) -> None:
            sensors = dict(zip(SENSORS, s.get_many(SENSORS)))
            s.set(**ctl.step(s.t, sensors, s.h))

        res = sim.run(duration, record=record, control=control)
    return res, ctl
