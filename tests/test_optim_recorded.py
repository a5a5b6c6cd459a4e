"""Recorded seeded runs: each optimizer's first evaluations, pinned.

The conformance suite checks properties (bounds, seeding, convergence) that
a changed search rule can still pass; this file pins what the optimizers
actually do, as nevergrad's ``recorded_recommendations.csv`` does. When an
optimizer is changed on purpose, regenerate the record (never edit it by
hand) and say so in the commit::

    IMPTUNE_REGENERATE=1 python -m pytest tests/test_optim_recorded.py
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from imptune.optim import available_optimizers, make_optimizer, minimize, replay

from .messages import mentions

RECORD = Path(__file__).resolve().parent / "data" / "recorded_optimizer_runs.json"
BOUNDS = [(-5.0, 5.0), (-1.0, 3.0), (0.0, 10.0)]
CENTRE = np.array([1.2, 0.4, 7.7])


def bowl(X):
    return np.sum((X - CENTRE) ** 2 * [1.0, 3.0, 0.5], axis=1)


def run(name):
    res = minimize(bowl, BOUNDS, name, seed=2024, max_evals=60, vectorized=True)
    return {"X": res.history.X.tolist(), "f": res.history.f.tolist(),
            "batch_sizes": [int(b) for b in res.history.batch_sizes]}  # fmt: skip


@pytest.mark.skipif(not os.environ.get("IMPTUNE_REGENERATE"), reason="regenerates the record")
def test_regenerate_the_record():
    RECORD.write_text(json.dumps({n: run(n) for n in available_optimizers()}, indent=1) + "\n")


@pytest.mark.parametrize("name", available_optimizers())
def test_seeded_run_is_the_recorded_one(name):
    record = json.loads(RECORD.read_text())
    assert name in record, f"no recorded run for {name!r}: regenerate the record"
    got = run(name)
    assert got["batch_sizes"] == record[name]["batch_sizes"]
    np.testing.assert_allclose(got["X"], record[name]["X"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got["f"], record[name]["f"], rtol=1e-9, atol=1e-12)


def test_replay_detects_a_changed_truncated_last_batch():
    """A run cut short mid-batch: the replay checks the recorded tail of that batch too."""
    res = minimize(bowl, BOUNDS, "pso", seed=3, max_evals=50, vectorized=True)
    ck = res.checkpoint
    assert sum(ck.batch_sizes) < len(ck.f)  # the last batch was truncated
    replay(make_optimizer("pso", BOUNDS, seed=3), ck.X, ck.f, ck.batch_sizes)  # fine as is
    X = np.array(ck.X, copy=True)
    X[-1, 0] += 1e-3  # a point of the truncated batch that the optimizer would not ask
    with pytest.raises(RuntimeError, match=mentions("replay", "diverged", "truncated")):
        replay(make_optimizer("pso", BOUNDS, seed=3), X, ck.f, ck.batch_sizes)
