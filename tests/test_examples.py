"""The example scenarios in examples/ load, run and press as they say."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import imptune

EXAMPLES = sorted((Path(__file__).resolve().parents[1] / "examples").glob("*.toml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_runs_and_holds_its_force(path):
    sc = imptune.load_scenario(path)
    r = imptune.simulate(sc)
    assert not r.diverged, r.status
    pressing = r.force_desired > 0
    target = r.force_desired[pressing].max()
    assert abs(np.median(r.normal_force[pressing]) - target) < 0.1 * target
    # peaks are taken once the force has reached its target: no initial-loading "dip"
    assert r.metrics["force_peak_min_n"] > 0.5 * target
    assert r.metrics["force_peak_max_n"] < 1.5 * target


def test_examples_exist():
    expected = {"polishing-tilted-plate", "puma560-press", "polishing-dome"}
    assert {p.stem for p in EXAMPLES} >= expected
