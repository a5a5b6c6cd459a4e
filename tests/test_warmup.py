"""``imptune warmup`` compiles a scenario's kernels ahead of its first run."""

from __future__ import annotations

import time

from imptune.cli import main
from imptune.sim.rollout import warm_up


def test_warm_up_leaves_nothing_to_compile(capsys):
    warm_up("paper", screen=True)
    capsys.readouterr()
    seconds = warm_up("paper", screen=True)
    # everything is compiled in this process now: no notice, and quick
    assert "compiling" not in capsys.readouterr().err
    assert seconds < 30.0


def test_warmup_command_names_each_scenario(capsys):
    assert main(["warmup", "paper", "paper-calibrated"]) == 0
    out = capsys.readouterr().out
    assert "paper: kernels ready in" in out and "paper-calibrated: kernels ready in" in out


def test_warmup_refuses_an_unknown_scenario_before_compiling(capsys):
    assert main(["warmup", "paper", "no-such-scenario"]) == 2
    assert "no-such-scenario" in capsys.readouterr().err


def test_warmup_in_the_background_returns_at_once(tmp_path, capsys):
    log = tmp_path / "warmup.log"
    t0 = time.perf_counter()
    assert main(["warmup", "paper", "--background", "--log", str(log)]) == 0
    assert time.perf_counter() - t0 < 10.0
    assert "compiling in the background (process" in capsys.readouterr().out
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline:
        if log.exists() and "kernels ready" in log.read_text():
            break
        time.sleep(0.5)
    assert "paper: kernels ready in" in log.read_text()


def test_warmup_background_log_must_be_writable(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["warmup", "--background", "--log", str(blocker / "x.log")]) == 2
    assert "--log" in capsys.readouterr().err
