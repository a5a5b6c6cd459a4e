"""Tuning runs: resume after a kill, Dask equals local, CLI commands, bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.scenario import save_scenario, with_values
from imptune.sim.plan import gains_to_axes, prepare
from imptune.sim.reference import reference_rollout
from imptune.tuning import TuningSettings, tune
from imptune.tuning.folder import load_checkpoint, load_history

from .messages import field


@pytest.fixture(scope="module")
def quick():
    """The paper scenario on a shorter task, so a tuning run takes seconds."""
    sc = imptune.paper_scenario()
    # tracked far outside any safety limit: the screen has its own tests (test_safety.py)
    d = {f"task.segments[{k}].duration": 0.4 for k in range(7)}
    return with_values(sc, {**d, "safety.enabled": False})


def settings(sc, iterations=6, seed=3):
    return TuningSettings.from_scenario(sc, iterations=iterations, seed=seed)


def test_resume_after_kill_equals_uninterrupted(quick, tmp_path):
    """A run killed mid-way and resumed ends with exactly the uninterrupted result."""
    # long enough (about 2 s here) that the kill lands mid-way even when the test's own
    # polling is slowed by other work (the suite runs on two workers): 12 iterations
    # were once all done before the poll saw the third
    n = 200
    full = tune(quick, settings(quick, iterations=n), progress=False, figures=False)
    scen = tmp_path / "quick.toml"
    save_scenario(quick, scen)
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "imptune",
        "optimize",
        "-s",
        str(scen),
        "--iterations",
        str(n),
        "--seed",
        "3",
        "--out",
        str(out),
        "--no-progress",
        "--workers",
        "1",
        "--checkpoint-every",
        "0",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    ckpt = out / "checkpoint.pkl"
    deadline = time.time() + 120
    while time.time() < deadline:
        if ckpt.exists() and load_checkpoint(ckpt).checkpoint.nit >= 3:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    done = load_checkpoint(ckpt).checkpoint.nit
    assert 3 <= done < n, "the run should have been killed mid-way"
    assert not (out / "results.json").exists()
    resumed = tune(
        quick,
        settings(quick, iterations=n),
        out_dir=out,
        resume=True,
        progress=False,
        figures=False,
    )
    np.testing.assert_array_equal(resumed.x, full.x)
    assert resumed.fun == full.fun
    np.testing.assert_array_equal(resumed.optimize.history.f, full.optimize.history.f)
    assert json.loads((out / "results.json").read_text())["objective"] == full.fun


def test_resume_checks_the_scenario(quick, tmp_path):
    tune(quick, settings(quick, iterations=2), out_dir=tmp_path, progress=False, figures=False)
    other = with_values(quick, {"plate.stiffness": 5e4})
    with pytest.raises(ValueError, match=field("out_dir", "scenario", "plate.stiffness")):
        tune(other, settings(other, iterations=4), out_dir=tmp_path, resume=True, progress=False)
    with pytest.raises(ValueError, match=field("out_dir", "seed", "3", "9")):
        tune(
            quick,
            settings(quick, iterations=4, seed=9),
            out_dir=tmp_path,
            resume=True,
            progress=False,
        )


def test_dask_wiring_gives_the_local_result(quick):
    """Wiring: a local Dask cluster gives bit-identical results for the same seed.

    Both runs share the kernel; the number check is beside the comparison: the
    best objective is the NumPy reference's at the best gains.
    """
    local = tune(quick, settings(quick, iterations=3), progress=False, figures=False)
    dask = tune(
        quick,
        settings(quick, iterations=3),
        dask="local",
        workers=2,
        progress=False,
        figures=False,
    )
    assert dask.evaluator.startswith("dask")
    np.testing.assert_array_equal(dask.optimize.history.f, local.optimize.history.f)
    np.testing.assert_array_equal(dask.x, local.x)
    ref = reference_rollout(prepare(quick), gains_to_axes(dask.x)[0])
    assert dask.fun == pytest.approx(ref["objective"], rel=1e-9)


def test_optimize_cli_writes_results(quick, tmp_path, capsys):
    scen = tmp_path / "quick.toml"
    save_scenario(quick, scen)
    out = tmp_path / "opt"
    assert (
        main(
            ["optimize", "-s", str(scen), "--iterations", "3", "--out", str(out), "--no-progress"]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "best gains" in printed
    res = json.loads((out / "results.json").read_text())
    assert res["nfev"] == 10 + 2 * 32  # Table 3: n first, then 32 per iteration
    assert res["optimizer"]["options"]["nep"] == 5
    assert res["history"] == {"file": "history.npz", "nfev": 74, "nit": 3}
    assert len(load_history(out).best_per_iteration) == 3
    assert res["scenario"]["plate"]["stiffness"] == quick.plate.stiffness
    assert "numpy" in res["versions"]
    for name in ("convergence.png", "force.png", "path.png", "best_timeseries.csv"):
        assert (out / name).stat().st_size > 0


def test_reproduce_and_compare_cli(quick, tmp_path, capsys):
    scen = tmp_path / "quick.toml"
    save_scenario(quick, scen)
    assert (
        main(
            [
                "reproduce",
                "-s",
                str(scen),
                "--iterations",
                "2",
                "--out",
                str(tmp_path / "rep"),
                "--no-progress",
                "--landscape",
                "none",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "6602.60" in out and "3374.35" in out and "54.01" in out
    report = (tmp_path / "rep" / "report.md").read_text()
    assert (
        "convergence.png" in report and (tmp_path / "rep" / "paper_optimum" / "force.png").exists()
    )
    assert (
        main(
            [
                "compare",
                "-s",
                str(scen),
                "--optimizers",
                "bees,random",
                "--seeds",
                "2",
                "--evals",
                "20",
                "--out",
                str(tmp_path / "cmp"),
                "--no-progress",
            ]
        )
        == 0
    )
    data = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    assert set(data["best"]) == {"bees", "random"} and len(data["best"]["bees"]) == 2


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["optimize", "--optimizer", "nope"], "unknown 'nope'; known: "),
        (["optimize", "--options", '{"e": 9}', "--iterations", "1"], "e"),
        (["optimize", "--options", "{bad", "--iterations", "1"], "--options"),
        (["compare", "--optimizers", "bees,zzz"], "unknown ['zzz']"),
        (["simulate", "--gains", "1,2"], "--gains"),
        (["simulate", "-s", "no-such-file.toml"], "no such scenario file"),
    ],
)
def test_cli_bad_input_is_one_clear_line(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err
    assert "Traceback" not in err


def test_resume_of_an_empty_folder_is_an_error(tmp_path, capsys):
    assert main(["optimize", "--resume", str(tmp_path), "--iterations", "2"]) == 2
    assert "no run to resume" in capsys.readouterr().err


def test_module_entry_point_runs():
    r = subprocess.run(
        [sys.executable, "-m", "imptune", "--version"],
        capture_output=True,
        text=True,
        env={**os.environ},
    )
    assert r.returncode == 0 and "imptune" in r.stdout
    assert Path(imptune.__file__).exists()


def test_resume_from_the_folder_alone_extends_the_run(quick, tmp_path, capsys):
    """`imptune optimize --resume DIR --iterations N` needs nothing else and equals a fresh N."""
    scen = tmp_path / "quick.toml"
    save_scenario(quick, scen)
    a, b = tmp_path / "a", tmp_path / "b"
    base = ["--no-progress", "--seed", "4"]
    assert main(["optimize", "-s", str(scen), "--iterations", "2", "--out", str(a), *base]) == 0
    assert main(["optimize", "--resume", str(a), "--iterations", "4", "--no-progress"]) == 0
    assert main(["optimize", "-s", str(scen), "--iterations", "4", "--out", str(b), *base]) == 0
    ra = json.loads((a / "results.json").read_text())
    rb = json.loads((b / "results.json").read_text())
    assert ra["nit"] == 4
    np.testing.assert_array_equal(load_history(a).f, load_history(b).f)
    assert ra["best_gains"] == rb["best_gains"]


def test_scenario_options_belong_to_the_scenarios_optimizer(quick):
    """Table 3 options go to bees only; another optimizer starts from its own defaults."""
    assert quick.tuning.optimizer == "bees"
    own = TuningSettings.from_scenario(quick)
    assert own.options == dict(quick.tuning.options) and own.optimizer == "bees"
    for other in ("cmaes", "pso", "de", "random"):
        s = TuningSettings.from_scenario(quick, optimizer=other)
        assert s.optimizer == other and s.options == {}
