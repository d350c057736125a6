"""tools/compare_drive.py's judgement (no drive is run here): the tolerance of a metric, its
widening by the round-off noise of --noise, and the perturbations the noise runs use."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tools"))
import compare_drive as cd  # noqa: E402
from support import DIST  # noqa: E402

PLANT = DIST / "DctPlant.fmu"


def test_change_of_missing_and_nan_values():
    assert cd.change(None, None) == 0.0
    assert math.isinf(cd.change(None, 1.0)) and math.isinf(cd.change(1.0, None))
    assert cd.change(math.nan, math.nan) == 0.0
    assert math.isinf(cd.change(math.nan, 1.0))
    assert cd.change(2.0, 1.5) == 0.5


def test_a_metric_passes_within_half_a_percent_or_its_floor():
    # j_peak: 0.5 % of 9.154 is 0.046, its floor 0.05 m/s3
    assert cd.moved("j_peak", 9.154, 9.200)[1]
    assert not cd.moved("j_peak", 9.154, 9.248)[1]
    # near zero only the floor counts (1 rpm of flare)
    assert cd.moved("F_rpm", 0.0, 0.9)[1]
    assert not cd.moved("F_rpm", 0.0, 1.1)[1]
    # a metric that appears or disappears fails
    assert not cd.moved("j_peak", None, 1.0)[1]


def test_the_noise_widens_the_tolerance_by_its_factor():
    # the physical 2-3's j_peak of this session: 9.154 -> 9.248 against a noise of 0.0915
    d, noise = 9.248 - 9.154, 0.0915
    assert d > noise and d < cd.NOISE_FACTOR * noise
    assert cd.moved("j_peak", 9.154, 9.248, cd.NOISE_FACTOR * noise)[1]
    assert not cd.moved("j_peak", 9.154, 9.248, noise)[1]
    # and a real change stays a failure: the reduced 3-4's a_p2p with max_jac_age 4
    assert not cd.moved("a_p2p", 0.5813, 0.5866, cd.NOISE_FACTOR * 1.34e-4)[1]


def test_noise_runs_perturb_one_parameter_each_far_below_the_accuracy():
    starts = {name: cd.start_value(PLANT, name) for name, _ in cd.NOISE_STEPS}
    assert starts["solver_rtol"] == pytest.approx(1e-4)
    seen = []
    for k in range(1, 7):
        (name, value), = cd.noise_start(PLANT, k).items()
        step = dict(cd.NOISE_STEPS)[name]
        j = (k + 2) // 3
        assert value == starts[name] * (1.0 + j * step)
        assert value != starts[name]
        # a relative change of at most 1e-8 (the solver's tolerance is 1e-4)
        assert abs(value / starts[name] - 1.0) <= 1e-8
        seen.append(name)
    assert seen == [n for n, _ in cd.NOISE_STEPS] * 2
