"""Bad input to the tables, files and commands that came after v0.1: refused by name.

Each test hands in one bad value and asserts a clean error that names the
field or flag (matched on the name, not on the sentence), raised before any
kernel compile or any write.
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import imptune
from imptune.cli import main
from imptune.scenario import ScenarioError, scenario_from_dict, scenario_to_dict, with_values
from imptune.scenario.schema import PlateSpec

from .messages import field


@pytest.fixture(scope="module")
def paper():
    return imptune.paper_scenario()


EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _paper_toml() -> str:
    return (resources.files("imptune") / "data" / "scenarios" / "paper.toml").read_text()


# -- height-map files ----------------------------------------------------------------
def _heightmap(path) -> dict:
    return {"shape": "heightmap", "heights_file": str(path), "spacing": [0.1, 0.1]}


def _npy_files(tmp_path):
    """Damaged and wrong .npy files, each with the cause its error must name."""
    grid = np.arange(12.0).reshape(3, 4) / 100
    np.save(tmp_path / "good.npy", grid)
    good = (tmp_path / "good.npy").read_bytes()
    files = {
        "empty": (b"", "empty"),
        "garbage": (bytes(range(256)) * 2, "not a .npy file"),
        "truncated": (good[:-20], "truncated"),
        "header-cut": (good[:30], "header"),
        "pickled": (b"\x80\x04\x95\x05\x00\x00\x00\x00\x00\x00\x00K\x01.", "not a .npy file"),
    }
    out = {}
    for name, (data, cause) in files.items():
        (tmp_path / f"{name}.npy").write_bytes(data)
        out[name] = (tmp_path / f"{name}.npy", cause)
    arrays = {
        "complex": (grid * (1 + 1j), "complex"),
        "objects": (np.array([[1, 2], [3, None]], dtype=object), "Python objects"),
        "text": (np.array([["a", "b"], ["c", "d"]]), "dtype"),
        "booleans": (np.ones((2, 2), dtype=bool), "booleans"),
        "1-d": (np.zeros(4), "2-D"),
        "nan": (np.array([[0.0, np.nan], [0.0, 0.0]]), "finite"),
    }
    for name, (array, cause) in arrays.items():
        np.save(tmp_path / f"{name}.npy", array, allow_pickle=True)
        out[name] = (tmp_path / f"{name}.npy", cause)
    return out


def test_a_bad_npy_heights_file_is_refused_naming_file_and_field(tmp_path):
    for name, (path, cause) in _npy_files(tmp_path).items():
        with pytest.raises(ValueError) as err:
            PlateSpec(**_heightmap(path))
        text = str(err.value)
        assert "heights_file" in text and str(path) in text and cause in text, (name, text)
        # never advice to unpickle a file a user handed in
        assert "allow_pickle" not in text and "pickle.load" not in text, (name, text)


def test_no_heights_file_is_unpickled(tmp_path, monkeypatch):
    import pickle

    def refuse(*args, **kwargs):
        raise AssertionError("a heights file was unpickled")

    monkeypatch.setattr(pickle, "load", refuse)
    monkeypatch.setattr(pickle, "loads", refuse)
    path = tmp_path / "objects.npy"
    np.save(path, np.array([[1, 2], [3, None]], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match=field("heights_file")):
        PlateSpec(**_heightmap(path))


@pytest.mark.parametrize(
    ("text", "cause"),
    [
        ("1,2\n3,4j\n", ("row 1", "column 1", "'4j'")),
        ("1,2\n3\n", ("rectangular",)),
        ("", ("no heights",)),
        ("1,1_0\n3,4\n", ("'1_0'",)),
        ("1,2\n3,inf\n", ("finite", "row 1", "column 1")),
    ],
)
def test_a_bad_csv_heights_file_is_refused_naming_the_cell(tmp_path, text, cause):
    path = tmp_path / "map.csv"
    path.write_text(text)
    with pytest.raises(ValueError, match=field("heights_file", str(path), *cause)):
        PlateSpec(**_heightmap(path))


def test_a_heights_file_error_reads_as_one_field_path(paper, tmp_path):
    path = tmp_path / "empty.npy"
    path.write_bytes(b"")
    data = scenario_to_dict(paper)
    data["plate"] = {**_heightmap(path), "point": [0.0, 0.0, 0.25]}
    with pytest.raises(ScenarioError, match=field("plate.heights_file", "empty.npy")):
        scenario_from_dict(data)


def test_heights_read_from_a_file_equal_numpys(tmp_path):
    grid = np.random.default_rng(3).normal(size=(5, 7)) / 100
    np.save(tmp_path / "map.npy", grid)
    np.savetxt(tmp_path / "map.csv", grid, delimiter=",", fmt="%.17g")
    for name in ("map.npy", "map.csv"):
        spec = PlateSpec(**_heightmap(tmp_path / name))
        assert np.array_equal(np.array(spec.heights), grid), name


# -- field paths ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("changes", "field", "cause"),
    [
        ({"controller.null_space_stiffness": -1.0}, "controller.null_space_stiffness", ">= 0"),
        ({"controller.null_space_stiffness": "x"}, "controller.null_space_stiffness", "a list"),
        ({"controller.orientation_damping": [1.0, 2.0]}, "controller.orientation_damping", "3"),
        ({"plate.shape": "heightmap"}, "plate.heights", "needed"),
    ],
)
def test_field_paths_show_no_pydantic_internals(paper, changes, field, cause):
    with pytest.raises(ScenarioError) as err:
        with_values(paper, changes)
    lines = str(err.value).splitlines()[1:]
    assert lines and all(line.startswith(f"{field}: ") for line in lines), lines
    assert cause in lines[0]
    assert "constrained" not in str(err.value)


# -- sensor delays ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("changes", "name"),
    [
        ({"sensor.pose_delay": 1e6}, "sensor.pose_delay"),
        ({"sensor.pose_delay": 1e300}, "sensor.pose_delay"),
        ({"sensor.force_delay": 14.0}, "sensor.force_delay"),  # the run's whole length
        (
            {"uncertainty": {"sensor": {"pose_delay": {"uniform": [0.0, 1e300]}}}},
            "uncertainty.sensor.pose_delay",
        ),
        (
            {"uncertainty": {"sensor": {"force_delay": {"log_uniform": [1e-3, 20.0]}}}},
            "uncertainty.sensor.force_delay",
        ),
    ],
)
def test_a_delay_not_shorter_than_the_run_is_refused(paper, changes, name):
    with pytest.raises(ScenarioError, match=field(name, "14 s")) as err:
        with_values(paper, changes)
    assert len(str(err.value)) < 400  # no 300-digit step count


def test_a_delay_within_the_run_is_accepted(paper):
    sc = with_values(paper, {"sensor.pose_delay": 0.01, "sensor.force_delay": 13.999})
    assert sc.sensor.pose_delay == 0.01


def test_a_huge_delay_in_a_file_is_one_error_line(tmp_path, capsys):
    path = tmp_path / "late.toml"
    path.write_text(_paper_toml() + "\n[sensor]\npose_delay = 1e300\n")
    assert main(["simulate", "-s", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "sensor.pose_delay" in err and "Traceback" not in err and len(err) < 600
    assert not (tmp_path / "out").exists()


# -- resuming a run folder ---------------------------------------------------------------
@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    """A finished one-iteration run of the paper scenario (10 evaluations).

    Nothing it finds passes the safety screen (status 3); the folder holds the run.
    """
    run = tmp_path_factory.mktemp("runs") / "run"
    args = ["optimize", "--iterations", "1", "--out", str(run), "--no-progress"]
    assert main([*args, "--no-figures", "--workers", "1"]) == 3
    return run


def _copy_run(finished_run, tmp_path, edit=None):
    import json
    import shutil

    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    if edit is not None:
        saved = json.loads((run / "run.json").read_text())
        edit(saved)
        (run / "run.json").write_text(json.dumps(saved))
    return run


def _folder_state(run):
    return {p.name: p.read_bytes() for p in sorted(run.iterdir())}


def _set(table, key, value):
    def edit(saved):
        saved[table][key] = value

    return edit


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (_set("settings", "iterations", "2"), "settings.iterations"),
        (_set("settings", "seed", "0"), "settings.seed"),
        (_set("settings", "evals", 3.5), "settings.evals"),
        (_set("settings", "p_min", ["0", 0, 0]), "settings.p_min"),
        (_set("settings", "optimizer", 5), "settings.optimizer"),
        (_set("settings", "extra", 1), "'extra'"),
        (lambda saved: saved["settings"]["options"].update(n=[10]), "settings.options.n"),
        (lambda saved: saved["settings"].pop("seed"), "seed missing"),
        (lambda saved: saved["settings"].update(evals=40), "iterations and evals"),
        (lambda saved: saved["scenario"]["plate"].update(stiffness=2e5), "its scenario"),
    ],
)
def test_a_resume_of_an_edited_run_json_names_what_is_wrong(
    finished_run, tmp_path, capsys, edit, named
):
    run = _copy_run(finished_run, tmp_path, edit)
    before = _folder_state(run)
    assert main(["optimize", "--resume", str(run), "--no-progress", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --resume: ") and named in err, err
    assert "Traceback" not in err
    assert _folder_state(run) == before


def test_a_resume_with_another_scenario_names_the_fields(finished_run, tmp_path, capsys):
    def edit(saved):
        saved["scenario"]["plate"]["stiffness"] = 2e5
        saved["scenario"]["task"]["segments"][2]["force"] = 3.0

    run = _copy_run(finished_run, tmp_path, edit)
    args = ["optimize", "--resume", str(run), "-s", "paper", "--no-progress", "--workers", "1"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "plate.stiffness (200000.0 there, 100000.0 in this run)" in err
    assert "task.segments[2].force" in err


def test_a_resume_without_its_checkpoint_is_refused(finished_run, tmp_path, capsys):
    run = _copy_run(finished_run, tmp_path)
    (run / "checkpoint.pkl").unlink()
    before = _folder_state(run)
    assert main(["optimize", "--resume", str(run), "--no-progress", "--workers", "1"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "checkpoint.pkl is missing" in err and "--overwrite" in err
    assert _folder_state(run) == before


# -- budgets ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("args", "flag"),
    [
        (["pareto", "--pop", "10000000", "--generations", "1000"], "--pop"),
        (["pareto", "--pop", "10000", "--generations", "1001"], "--generations"),
        (["stability", "--points", "10000000"], "--points"),
    ],
)
def test_a_budget_too_large_is_refused_up_front(tmp_path, capsys, args, flag):
    out = tmp_path / "out"
    assert main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {flag}: ") and "limit" in err, err
    assert not out.exists()


# -- limits on metrics a run cannot have -------------------------------------------------------
def _limit(metric):
    return {"objective.constraints": [{"metric": metric, "max": 1.0}]}


@pytest.mark.parametrize(
    ("metric", "cause"),
    [
        ("settling_time_s_seg99", ("99", "7 segments")),
        ("settling_time_s_seg8", ("8", "7 segments")),
        ("impact_force_peak_n_seg5", ("5", "does not press")),
    ],
)
def test_a_limit_on_a_segment_the_task_does_not_press_is_refused(paper, metric, cause):
    with pytest.raises(ScenarioError, match=field("objective.constraints[0].metric", *cause)):
        with_values(paper, _limit(metric))
    assert with_values(paper, _limit("settling_time_s_seg3")).objective.constraints


@pytest.mark.parametrize(
    ("table", "named"),
    [
        ({"controller": {"law": "admittance"}}, "controller.law"),
        ({"plate": {"shape": "sphere", "center": [0.8, 0.8, -0.75], "radius": 1.0}}, "surface"),
    ],
)
def test_a_stability_limit_the_certificate_cannot_give_is_refused_at_load(paper, table, named):
    data = scenario_to_dict(with_values(paper, _limit("stability_margin")))
    data.pop("tuning")  # the law's own bounds
    data.update(table)
    with pytest.raises(ScenarioError, match=field("objective.constraints[0].metric", named)):
        scenario_from_dict(data)


# -- uncertainty laws --------------------------------------------------------------------------
@pytest.mark.parametrize(
    "law",
    [{"normal": [0.0, 1000.0]}, {"normal": [0.0, 12.7]}, {"normal": [85.0, 1.0]}],
)
def test_a_normal_tilt_law_that_can_leave_89_degrees_is_refused(paper, law):
    changes = {"uncertainty": {"plate": {"tilt_y_deg": law}}}
    with pytest.raises(ScenarioError, match=field("uncertainty.plate.tilt_y_deg", "89 deg")):
        with_values(paper, changes)


def test_every_draw_of_an_accepted_normal_tilt_law_is_within_89_degrees(paper):
    from imptune.scenario.uncertainty import world_table

    law = {"normal": [0.0, 12.6]}
    table = {"plate": {"tilt_x_deg": law}, "samples": 4096, "sampling": "random", "seed": 1}
    sc = with_values(paper, {"uncertainty": table})
    drawn = np.array([w["plate.tilt_x_deg"] for w in world_table(sc)])
    assert drawn.size == 4096 and np.all(np.abs(drawn) < 89)
    # the extreme uniforms the sampler can hand out stay inside too
    from imptune.scenario.schema import NORMAL_REACH, UNIFORM_EDGE
    from imptune.scenario.uncertainty import inverse_cdf

    edges = inverse_cdf(sc.uncertainty.plate.tilt_x_deg, np.array([UNIFORM_EDGE]))
    assert abs(edges[0]) == pytest.approx(12.6 * NORMAL_REACH) and abs(edges[0]) < 89


# -- what an arm's joints allow ------------------------------------------------------------------
def test_the_preset_joint_counts_are_the_arms():
    from imptune.scenario.schema import PRESET_JOINTS

    for name, n in PRESET_JOINTS.items():
        if name in ("panda", "ur5"):
            pytest.importorskip("pinocchio")
        assert imptune.robot_preset(name).n_joints == n, name


@pytest.mark.parametrize("orientation", ["fixed", "surface-normal"])
def test_orientation_on_the_3_joint_arm_is_refused_at_load(paper, orientation):
    with pytest.raises(
        ScenarioError, match=field("controller.orientation", "6 joints", "3 joints")
    ):
        with_values(paper, {"controller.orientation": orientation})


@pytest.mark.parametrize(
    ("scenario", "changes", "name"),
    [
        ("paper", {"controller.null_space_stiffness": 5.0}, "null_space_stiffness"),
        ("paper", {"controller.null_space_damping": [0.0, 1.0, 0.0]}, "null_space_damping"),
        (
            "puma560-press",
            {"controller.null_space_damping": 2.0, "controller.orientation": "fixed"},
            "null_space_damping",
        ),
    ],
)
def test_posture_gains_on_an_arm_without_a_null_space_are_refused(paper, scenario, changes, name):
    from imptune.scenario import load_scenario

    sc = paper if scenario == "paper" else load_scenario(EXAMPLES / f"{scenario}.toml")
    with pytest.raises(ScenarioError, match=field(f"controller.{name}", "null space")):
        with_values(sc, changes)


def test_posture_gains_on_a_redundant_task_are_accepted():
    from imptune.scenario import load_scenario

    puma = load_scenario(EXAMPLES / "puma560-press.toml")  # 6 joints, 3 task rows
    assert with_values(puma, {"controller.null_space_stiffness": 5.0}).controller


# -- robot description files -------------------------------------------------------------------
ROBOTS = Path(__file__).resolve().parent / "data" / "robots"


def _mimic_urdf(tmp_path):
    """branchy.urdf with j2 (on the chain to the tcp) mimicking j1."""
    text = (ROBOTS / "branchy.urdf").read_text()
    coupled = text.replace(
        '<limit effort="30" velocity="3.0"/>',
        '<limit effort="30" velocity="3.0"/>\n    <mimic joint="j1" multiplier="2" offset="0.1"/>',
    )
    assert coupled != text
    path = tmp_path / "mimic.urdf"
    path.write_text(coupled)
    return path


def _with_robot(paper, robot):
    return with_values(paper, {"robot": robot})


def test_a_mimic_joint_on_the_chain_is_refused_unless_allowed(paper, tmp_path):
    pytest.importorskip("pinocchio")
    from imptune.scenario.build import build_robot

    file = str(_mimic_urdf(tmp_path))
    robot = {"file": file, "base_link": "base_link", "tip_link": "tcp"}
    with pytest.raises(ScenarioError, match=field("robot.tip_link", "'j2'", "'j1'", "'mimic'")):
        build_robot(_with_robot(paper, robot).robot)
    with pytest.warns(UserWarning, match="mimic"):
        arm = build_robot(_with_robot(paper, {**robot, "allow": ["mimic"]}).robot)
    assert arm.joint_names == ("j1", "j2", "j3")
    # off the chain a mimic joint is locked like any other
    assert build_robot(_with_robot(paper, {**robot, "tip_link": "link1"}).robot).n_joints == 1


def test_a_base_off_the_path_to_the_tip_is_refused_unless_allowed(paper):
    pytest.importorskip("pinocchio")
    from imptune.scenario.build import build_robot

    robot = {"file": str(ROBOTS / "branchy.urdf"), "base_link": "sensor", "tip_link": "tcp"}
    with pytest.raises(ScenarioError, match=field("robot.base_link", "'sensor'", "'tcp'")):
        build_robot(_with_robot(paper, robot).robot)
    with pytest.warns(UserWarning, match="base-off-path"):
        arm = build_robot(_with_robot(paper, {**robot, "allow": ["base-off-path"]}).robot)
    assert arm.joint_names == ("j2", "j3")
    # on a side branch, not fixed to the path: always refused
    side = {**robot, "base_link": "aux", "allow": ["base-off-path"]}
    with pytest.raises(ScenarioError, match=field("robot.base_link", "'aux'", "'tcp'")):
        build_robot(_with_robot(paper, side).robot)


def test_allow_is_for_description_files_only(paper):
    with pytest.raises(ScenarioError, match=field("robot.allow", "'file'")):
        with_values(paper, {"robot.allow": ["mimic"]})
    with pytest.raises(ScenarioError, match=field("robot.allow[0]", "'everything'")):
        _with_robot(paper, {"file": str(ROBOTS / "arm3.xml"), "allow": ["everything"]})


@pytest.mark.parametrize(
    ("text", "cause"),
    [
        (
            '<robot name="x"><link name="a"/><joint name="j" type="revolute"><parent link="a"/>'
            '<child link="b"/></joint></robot>',
            "does not specify limits",
        ),
        ('<robot name="x"><link name="a"></robot>', "XML_ERROR_MISMATCHED_ELEMENT"),
    ],
)
def test_a_broken_urdf_error_carries_the_parsers_cause(tmp_path, capfd, text, cause):
    pytest.importorskip("pinocchio")
    path = tmp_path / "broken.urdf"
    path.write_text(text)
    with pytest.raises(ValueError, match=field("file", "broken.urdf", cause)):
        imptune.load_robot(path)
    assert cause not in capfd.readouterr().err  # in the error line, not as noise on stderr


def test_a_waypoint_out_of_reach_of_a_file_chain_names_the_links(paper):
    pytest.importorskip("pinocchio")
    robot = {"file": str(ROBOTS / "branchy.urdf"), "base_link": "link2", "tip_link": "tcp"}
    sc = with_values(paper, {"robot": robot, "task.unreachable": "error"})
    named = field("task.waypoints[0]", "robot.base_link 'link2'", "robot.tip_link 'tcp'", "j3")
    with pytest.raises(ScenarioError, match=named):
        imptune.simulate(sc)


def test_orientation_on_a_3_joint_file_arm_is_refused_before_planning(paper):
    pytest.importorskip("pinocchio")
    robot = {"file": str(ROBOTS / "branchy.urdf"), "base_link": "base_link", "tip_link": "tcp"}
    sc = with_values(paper, {"robot": robot, "controller.orientation": "fixed"})
    with pytest.raises(
        ScenarioError, match=field("controller.orientation", "6 joints", "3 joints")
    ):
        imptune.simulate(sc)


# -- output files ------------------------------------------------------------------------------
def _unwritable(tmp_path):
    """Places no file can be written: under a file, and (Linux) in /proc, even for root."""
    (tmp_path / "afile").write_text("")
    places = [(tmp_path / "afile" / "x", "not a folder")]
    if Path("/proc/self").exists():
        places.append((Path("/proc") / f"imptune-{tmp_path.name}", "cannot write"))
    return places


@pytest.mark.parametrize(
    "command",
    [
        ["export", "--gains", "1,2,3", "--format", "yaml", "--accept-unsafe"],
        ["mujoco-export", "paper"],
        ["stability", "--no-limit", "--points", "1"],
    ],
)
def test_an_unwritable_output_file_names_the_flag(tmp_path, capsys, command):
    if command[0] == "mujoco-export":
        pytest.importorskip("mujoco")
    suffix = {"export": ".yaml", "mujoco-export": ".xml", "stability": ".json"}[command[0]]
    for place, cause in _unwritable(tmp_path):
        out = place.with_suffix(suffix)
        assert main([*command, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.startswith("error: --out: ") and cause in err, err
        assert "tmp" not in err.replace(str(tmp_path), "")  # no temporary file named
        assert not list(out.parent.glob("*tmp*")) if out.parent.is_dir() else True
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


# -- the kernel cache ---------------------------------------------------------------------------
#: a small cached kernel (compiles in about a second): the end point of a 2-link pose
_KERNEL = """
import numpy as np
from imptune.robot import kernels
R = np.stack([np.eye(3)] * 3)
o = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.5, 0.5, 0]])
p = np.zeros(3)
kernels.end_point(R, o, np.array([0.25, 0.125, 1.0]), p)
print("POINT", repr(p.tolist()))
"""


def _run_kernel(cache):
    import os
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "XDG_CACHE_HOME")}
    env |= {"IMPTUNE_CACHE_DIR": str(cache), "IMPTUNE_PREBUILT": "0"}
    return subprocess.run(
        [sys.executable, "-c", _KERNEL], env=env, capture_output=True, text=True, timeout=300
    )


def _damages():
    def truncate(data):
        return data[: len(data) // 2]

    def garble(data):  # bytes changed in the middle, the length kept
        mid = len(data) // 2
        return data[:mid] + bytes(b ^ 0x5A for b in data[mid : mid + 16]) + data[mid + 16 :]

    return {
        "empty": lambda data: b"",
        "truncated": truncate,
        "garbled": garble,
        "cut at the end": lambda data: data[:-1],
    }


@pytest.fixture(scope="module")
def kernel_cache(tmp_path_factory):
    """A cache folder holding the small kernel, and what it prints."""
    cache = tmp_path_factory.mktemp("cache")
    first = _run_kernel(cache)
    assert first.returncode == 0, first.stderr
    point = next(line for line in first.stdout.splitlines() if line.startswith("POINT"))
    assert point == "POINT [1.75, 0.625, 1.0]"
    return cache, point


@pytest.mark.parametrize("kind", ["nbi", "nbc"])
@pytest.mark.parametrize("damage", list(_damages()))
def test_a_damaged_cache_file_is_reported_once_and_recompiled(
    kernel_cache, tmp_path, kind, damage
):
    import shutil

    source, point = kernel_cache
    cache = tmp_path / "cache"
    shutil.copytree(source, cache)
    (path,) = cache.rglob(f"*end_point*.{kind}")
    path.write_bytes(_damages()[damage](path.read_bytes()))
    res = _run_kernel(cache)
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    assert point in res.stdout.splitlines()  # the right numbers
    notices = [line for line in res.stderr.splitlines() if "is damaged" in line]
    assert len(notices) == 1 and path.name in notices[0], res.stderr
    # healed: the next process loads the recompiled entry without a word
    again = _run_kernel(cache)
    assert again.returncode == 0 and point in again.stdout.splitlines()
    assert "damaged" not in again.stderr, again.stderr


def test_cache_files_are_sealed_and_numba_still_reads_them(kernel_cache):
    import pickle

    from imptune.infra.numba_setup import _unsealed

    cache, _ = kernel_cache
    (index,) = cache.rglob("*end_point*.nbi")
    (data,) = cache.rglob("*end_point*.nbc")
    for path in (index, data):
        assert _unsealed(path.read_bytes()) is not None, path
    # pickle stops at its end mark: the seal does not stop Numba's own reader
    assert isinstance(pickle.loads(data.read_bytes()), tuple)


# -- properties of the new tables (Hypothesis) ----------------------------------------------
PROPERTY = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
#: any number a file or a caller could hand in, the awkward ones included
ANY_NUMBER = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-1e3, 1e3),
    st.sampled_from([0.0, 1e-3, 0.0105, 14.0, 1e300, -0.0]),
    st.integers(-(10**6), 10**6),
)


def _refused_by_name(changes, paper, *names):
    """``with_values(paper, changes)``: the scenario, or None when refused naming a field."""
    try:
        return with_values(paper, changes)
    except ScenarioError as err:
        lines = str(err).splitlines()[1:]
        assert lines and all(any(n in line for n in names) for line in lines), str(err)
        assert "constrained" not in str(err) and "Traceback" not in str(err)
        return None


@PROPERTY
@given(
    pose=ANY_NUMBER,
    force=ANY_NUMBER,
    noise=st.one_of(ANY_NUMBER, st.just("0.1")),
    seed=st.one_of(st.integers(-5, 2**70), st.floats()),
)
def test_property_a_sensor_table_loads_sound_or_is_refused_by_field(
    paper, pose, force, noise, seed
):
    changes = {
        "sensor.pose_delay": pose,
        "sensor.force_delay": force,
        "sensor.position_noise": noise,
        "sensor.seed": seed,
    }
    sc = _refused_by_name(changes, paper, "sensor.")
    if sc is None:
        return
    dt, duration = sc.simulation.dt, sc.duration
    for delay in (sc.sensor.pose_delay, sc.sensor.force_delay):
        steps = delay / dt
        assert 0 <= delay < duration and abs(steps - round(steps)) < 1e-6
    assert sc.sensor.position_noise >= 0 and math.isfinite(sc.sensor.position_noise)


_UNCERTAIN = [
    "plate.stiffness",
    "plate.damping",
    "plate.offset",
    "plate.tilt_x_deg",
    "plate.tilt_y_deg",
    "plate.friction",
    "payload_mass",
    "sensor.pose_delay",
    "sensor.force_noise",
]


@PROPERTY
@given(
    field=st.sampled_from(_UNCERTAIN),
    law=st.sampled_from(["uniform", "log_uniform", "normal"]),
    a=ANY_NUMBER,
    b=ANY_NUMBER,
    samples=st.one_of(st.integers(-2, 40), st.just(10**6)),
    sampling=st.sampled_from(["latin-hypercube", "random"]),
)
def test_property_every_world_of_an_accepted_uncertainty_table_is_in_range(
    paper, field, law, a, b, samples, sampling
):
    from imptune.scenario.uncertainty import world_table

    table: dict = {"samples": samples, "sampling": sampling}
    group, _, key = field.rpartition(".")
    (table.setdefault(group, {}) if group else table)[key] = {law: [a, b]}
    sc = _refused_by_name({"uncertainty": table}, paper, "uncertainty")
    if sc is None:
        return
    drawn = np.array([w[field] for w in world_table(sc)])
    assert drawn.size == samples and np.all(np.isfinite(drawn))
    if "tilt" in field:
        assert np.all(np.abs(drawn) < 89)
    elif field == "plate.stiffness":
        assert np.all(drawn > 0)
    elif field != "plate.offset":
        assert np.all(drawn >= 0)
    if "delay" in field:
        assert np.all(drawn < sc.duration)


@PROPERTY
@given(
    grid=st.lists(
        st.lists(st.one_of(st.floats(-0.1, 0.1), st.floats()), min_size=0, max_size=5),
        min_size=0,
        max_size=5,
    ),
    spacing=st.lists(ANY_NUMBER, min_size=0, max_size=3),
)
def test_property_an_inline_height_map_loads_as_given_or_is_refused_by_field(paper, grid, spacing):
    changes = {"plate": {"shape": "heightmap", "heights": grid, "spacing": spacing}}
    sc = _refused_by_name(changes, paper, "plate.")
    if sc is None:
        return
    assert sc.plate.heights == grid
    assert len(grid) >= 2 and all(len(r) == len(grid[0]) >= 2 for r in grid)
    assert all(math.isfinite(h) for r in grid for h in r)


@PROPERTY
@given(data=st.binary(max_size=300), suffix=st.sampled_from([".npy", ".csv"]))
def test_property_a_heights_file_of_any_bytes_is_read_or_refused_by_field(
    tmp_path_factory, data, suffix
):
    path = tmp_path_factory.mktemp("maps") / f"map{suffix}"
    path.write_bytes(data)
    try:
        spec = PlateSpec(**_heightmap(path))
    except ValueError as err:
        assert "heights_file" in str(err) and str(path) in str(err), str(err)
        assert "allow_pickle" not in str(err)
        return
    h = np.array(spec.heights)
    assert h.ndim == 2 and min(h.shape) >= 2 and np.all(np.isfinite(h))


@PROPERTY
@given(
    array=st.one_of(
        st.lists(st.lists(st.floats(), min_size=1, max_size=4), min_size=1, max_size=4).map(
            lambda rows: (
                np.array(rows, dtype=object) if len({len(r) for r in rows}) > 1 else np.array(rows)
            )
        ),
        st.sampled_from(
            [
                np.zeros((3, 3), dtype=np.complex128),
                np.zeros((2, 2), dtype=np.float32),
                np.arange(6, dtype=np.int16).reshape(2, 3),
                np.zeros((2, 2, 2)),
                np.array([["1", "2"], ["3", "4"]]),
                np.zeros((2, 2), dtype=">f8"),
            ]
        ),
    )
)
def test_property_a_saved_array_is_read_exactly_or_refused_by_field(tmp_path_factory, array):
    path = tmp_path_factory.mktemp("maps") / "map.npy"
    np.save(path, array, allow_pickle=True)
    try:
        spec = PlateSpec(**_heightmap(path))
    except ValueError as err:
        assert "heights_file" in str(err), str(err)
        return
    assert array.dtype.kind in "iuf" and array.ndim == 2 and min(array.shape) >= 2
    assert np.array_equal(np.array(spec.heights), array.astype(float))
