"""The metrics registry (imptune.scenario.metrics): the docs' table, the result's keys and the
schema's checks all follow it; and the schema's closed lists (laws, presets, surface shapes)
come from their registries."""

from __future__ import annotations

import typing
from pathlib import Path

import pytest

import imptune
from imptune import controllers
from imptune.robot.presets import PRESET_JOINTS, PRESETS
from imptune.scenario import metrics as registry
from imptune.scenario.schema import ControllerSpec, PlateSpec, RobotSpec
from imptune.scenario.shapes import SHAPES
from tests.messages import field

DOC = Path(__file__).resolve().parents[1] / "docs" / "scenarios.md"


def test_the_docs_table_is_the_registrys():
    text = DOC.read_text()
    begin, end = "<!-- metrics table: begin -->\n", "<!-- metrics table: end -->"
    assert begin in text and end in text
    table = text[text.index(begin) + len(begin) : text.index(end)]
    assert table == registry.markdown_table(), (
        "docs/scenarios.md's metrics table is not the registry's: paste the output of "
        "python -m imptune.scenario.metrics between its markers"
    )


def test_a_run_reports_every_registered_metric_and_no_other():
    r = imptune.simulate("paper")
    keys = set(r.metrics) | {"objective"}
    per_segment = {k for k in keys if "_seg" in k}
    assert keys - per_segment == set(registry.METRIC_NAMES)
    assert all(registry.is_metric(k) for k in per_segment)


def test_every_metric_has_a_unit_its_name_agrees_with():
    suffix_units = {"_m": "m", "_n": "N", "_s": "s", "_nm": "N m", "_rad": "rad",
                    "_rad_s": "rad/s", "_m_s": "m s", "_n_s": "N s", "_pct": "%"}  # fmt: skip
    for m in registry.METRICS:
        suffix = max((s for s in suffix_units if m.name.endswith(s)), key=len, default=None)
        if suffix is not None:
            assert m.unit == suffix_units[suffix], m
        assert m.meaning.strip() and m.kind in ("run", "transient", "stability"), m
    assert registry.metric("settling_time_s_seg2").unit == "s"
    assert registry.metric("rms_force_error_n_seg1") is None  # per segment: transients only


def test_the_schemas_closed_lists_are_the_registries():
    # the law is checked against the registry at validation (a registered law is accepted)
    for name in controllers.LAWS:
        assert ControllerSpec(law=name, gains=controllers.law(name).default_gains(1)).law == name
    with pytest.raises(ValueError, match=field("law", "'pid'", "'impedance'")):
        ControllerSpec(law="pid")
    preset = typing.get_args(RobotSpec.model_fields["preset"].annotation)[0]
    assert typing.get_args(preset) == tuple(PRESETS) == tuple(PRESET_JOINTS)
    assert typing.get_args(PlateSpec.model_fields["shape"].annotation) == tuple(SHAPES)


def test_the_kernel_knows_every_registered_shape():
    from imptune.sim import plan

    assert set(plan._SHAPE) == set(SHAPES)
