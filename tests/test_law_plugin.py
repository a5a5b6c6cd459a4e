"""A control law as one module: ``tests/plugin_law.py`` registered with
``imptune.controllers.register`` loads from a scenario, runs in the kernel, the NumPy
reference and MuJoCo, and equals the impedance law with ``i = 0``."""

from __future__ import annotations

import types

import numpy as np
import pytest

import imptune
from imptune import controllers
from imptune.scenario import scenario_from_dict
from imptune.sim.plan import gain_rows, prepare
from imptune.sim.reference import reference_rollout
from tests import plugin_law
from tests.messages import field
from tests.test_controllers import short_press

KP, KD = 230.0, 45.0


@pytest.fixture
def pd_law():
    entry = controllers.register(plugin_law)
    yield entry
    del controllers.LAWS[entry.name], controllers.BY_ID[entry.id]


def test_a_registered_law_loads_runs_and_matches_the_reference(pd_law):
    sc = short_press("pd", gains=[KP, KD])
    assert sc.controller.law == "pd" and pd_law.id >= controllers.PLUGIN_IDS
    assert scenario_from_dict({**sc.model_dump(), "controller": {"law": "pd"}}).controller.gains \
        == list(plugin_law.DEFAULT_GAINS)  # fmt: skip
    ours = imptune.simulate(sc)
    assert not ours.diverged and ours.normal_force.max() > 40.0  # it pushed
    ref = reference_rollout(prepare(sc), gain_rows(sc, [KP, KD])[0])
    assert ours.objective == pytest.approx(ref["objective"], rel=1e-9)
    np.testing.assert_allclose(ours.tau, ref["tau"], rtol=0, atol=1e-9 * np.abs(ref["tau"]).max())


def test_a_registered_law_is_the_impedance_law_without_its_integral(pd_law):
    pd = imptune.simulate(short_press("pd", gains=[KP, KD]))
    imp = imptune.simulate(short_press("impedance", gains=[KP, KD, 0.0]))
    assert pd.objective == pytest.approx(imp.objective, rel=1e-9)
    scale = np.abs(imp.normal_force).max()
    np.testing.assert_allclose(pd.normal_force, imp.normal_force, rtol=0, atol=1e-9 * scale)


def test_a_registered_law_runs_in_mujoco(pd_law):
    pytest.importorskip("mujoco")
    from imptune.bridges.mujoco_run import compare

    c = compare(short_press("pd", gains=[KP, KD]))
    assert not c.diverged
    assert c.relative("objective") < 1e-3 and c.relative("force_peak") < 5e-4, c.table()


def test_register_names_what_a_module_lacks_or_a_taken_name():
    bare = types.ModuleType("bare")
    bare.NAME = "bare"
    with pytest.raises(ValueError, match=field("bare", "control")):
        controllers.register(bare)
    with pytest.raises(ValueError, match=field("imptune.controllers.impedance", "'impedance'")):
        controllers.register(controllers.LAWS["impedance"].module)
    assert "pd" not in controllers.LAWS  # the fixture took it back
