"""Issue 8: a run folder is a transaction; nothing hangs; bad input is refused clearly.

One test (or parametrised group) per class of the issue:

- run folders: checks before writes, one writer (lock naming the holder,
  stale lock taken over), whole files (SIGKILL at random moments in every
  phase), checkpoints bound to their run, budgets below what is done, SIGTERM;
- nothing hangs: a Dask address that accepts but never answers, huge work
  refused up front with its size;
- refused, not guessed: --gains, API arrays, NaN/inf calibration numbers,
  messages naming the flag, the file and the expected form, no warnings
  before an error;
- what the user sees: progress bars end on the best value, whole names in the
  sensitivity table, diverged runs marked on the map, optimizer names in
  ``optimize --help``.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.infra.errors import InputError
from imptune.infra.runfolder import LOCK, TMP_SUFFIX, FolderLock, temp_name, write_text
from imptune.scenario import ScenarioError, save_scenario, with_values
from imptune.tuning import TuningSettings, tune
from imptune.tuning.folder import load_checkpoint, load_history

from .messages import field

SRC = Path(imptune.__file__).parent


@pytest.fixture(scope="module")
def quick():
    """The paper scenario on a shorter task: a tuning iteration takes milliseconds."""
    sc = imptune.paper_scenario()
    # tracked far outside any safety limit: the screen has its own tests (test_safety.py)
    d = {f"task.segments[{k}].duration": 0.4 for k in range(7)}
    return with_values(sc, {**d, "safety.enabled": False})


@pytest.fixture(scope="module")
def quick_file(quick, tmp_path_factory):
    path = tmp_path_factory.mktemp("scen") / "quick.toml"
    save_scenario(quick, path)
    return path


@pytest.fixture(scope="module")
def finished(quick_file, tmp_path_factory):
    """A finished 4-iteration run folder (copy it before changing it)."""
    out = tmp_path_factory.mktemp("finished") / "run"
    argv = ["optimize", "-s", str(quick_file), "--iterations", "4", "--seed", "1"]
    assert main([*argv, "--out", str(out), "--no-progress", "--workers", "1"]) == 0
    return out


@pytest.fixture(scope="module")
def reference(quick):
    """The uninterrupted 8-iteration run the folder extends to."""
    s = TuningSettings.from_scenario(quick, iterations=8, seed=1)
    return tune(quick, s, progress=False, figures=False, workers=1)


def snapshot(folder: Path) -> dict[str, str]:
    """Content hash of every file (the lock file aside: it is not run content)."""
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != LOCK
    }


def cli(argv, capsys) -> tuple[int, str]:
    rc = main(argv)
    return rc, capsys.readouterr().err


def imptune_cmd(*args: str) -> list[str]:
    return [sys.executable, "-m", "imptune", *args]


# ======================================================================= run folders
@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--resume", "{run}", "--dask", "nohost"], "--dask: expected 'local' or a scheduler"),
        (["--resume", "{run}", "--workers", "0"], "--workers: must be >= 1"),
        (["--resume", "{run}", "--iterations", "2"], "--iterations: 2 is below the 4"),
        (["--resume", "{run}", "--evals", "5"], "--evals: 5 is below the 106"),
        (["--resume", "{run}", "--checkpoint-every", "-1"], "--checkpoint-every"),
        (["--resume", "{run}", "-s", "paper"], "another scenario"),
        (["--out", "{run}", "-s", "{scen}", "--iterations", "2"], "already holds a finished run"),
        (["--out", "{run}", "--optimizer", "nope"], "--optimizer: unknown 'nope'"),
        (["--out", "{run}", "--options", '{"zz": 1}'], "zz"),
        (["--out", "{run}", "--iterations", "0"], "--iterations: must be >= 1"),
        (["--out", "{run}", "--overwrite", "--dask", "h:0"], "--dask: expected"),
    ],
)
def test_a_failing_command_leaves_a_finished_run_untouched(
    finished, quick_file, tmp_path, capsys, extra, message
):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    before = snapshot(run)
    argv = [a.replace("{run}", str(run)).replace("{scen}", str(quick_file)) for a in extra]
    rc, err = cli(["optimize", "--no-progress", *argv], capsys)
    assert rc == 2 and err.startswith("error: ") and message in err, err
    assert "Traceback" not in err
    assert snapshot(run) == before


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "--no-figures"], "holds a tuning run (imptune optimize / reproduce)"),
        (["compare", "--seeds", "1", "--evals", "3"], "holds a tuning run"),
        (["sensitivity", "--grid", "2"], "holds a tuning run"),
    ],
)
def test_another_command_does_not_write_into_a_run_folder(
    finished, tmp_path, capsys, argv, message
):
    """`simulate --out RUN` would replace the run's force.png, `compare` its convergence.png."""
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    before = snapshot(run)
    rc, err = cli([*argv, "--out", str(run)], capsys)
    assert rc == 2 and f"--out: {run} {message}" in err, err
    assert snapshot(run) == before
    other = tmp_path / "sim"
    assert main(["simulate", "--no-figures", "--out", str(other)]) == 0
    rc, err = cli(["optimize", "--out", str(other), "--iterations", "1"], capsys)
    assert rc == 2 and "holds the output of imptune simulate" in err


def test_a_failed_command_does_not_create_its_folder(tmp_path, capsys):
    out = tmp_path / "new"
    rc, err = cli(["optimize", "--out", str(out), "--dask", "x:99999"], capsys)
    assert rc == 2 and "--dask" in err
    assert not out.exists()


def test_a_complete_run_is_reported_and_not_rewritten(finished, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    before = snapshot(run)
    assert main(["optimize", "--resume", str(run), "--no-progress"]) == 0
    assert main(["optimize", "--resume", str(run), "--iterations", "4", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "already complete (4 iterations, 106 evaluations); nothing was run or written" in out
    assert snapshot(run) == before


def test_overwrite_replaces_the_old_run_entirely(finished, quick_file, tmp_path, capsys):
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    argv = ["optimize", "-s", str(quick_file), "--evals", "30", "--out", str(run)]
    assert main([*argv, "--overwrite", "--no-progress", "--no-figures"]) == 0
    res = json.loads((run / "results.json").read_text())
    assert res["nfev"] == 30 and res["optimizer"]["evals"] == 30
    assert not (run / "force.png").exists()  # the old run's figures went with it
    assert load_history(run).nfev == 30


def _wait_for(predicate, timeout=60.0, step=0.002):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return False


def _lock_held(folder: Path) -> bool:
    try:
        return (folder / LOCK).stat().st_size > 0
    except FileNotFoundError:
        return False


def test_one_writer_per_folder_and_a_stale_lock_is_taken_over(quick_file, tmp_path, capsys):
    run = tmp_path / "run"
    cmd = imptune_cmd(
        "optimize", "-s", str(quick_file), "--iterations", "100000", "--out", str(run),
        "--no-progress", "--workers", "1", "--checkpoint-every", "0",
    )  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        assert _wait_for(lambda: (run / "checkpoint.pkl").exists() and _lock_held(run))
        for argv in (
            ["optimize", "--resume", str(run), "--no-progress"],
            ["optimize", "-s", str(quick_file), "--out", str(run), "--overwrite"],
        ):
            rc, err = cli(argv, capsys)
            assert rc == 2, err
            assert f"is in use by process {proc.pid} on {socket.gethostname()}" in err
            assert "--iterations 100000" in err  # the holder's command
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    done = load_checkpoint(run / "checkpoint.pkl").checkpoint.nit
    rc = main(["optimize", "--resume", str(run), "--iterations", str(done + 1), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 0 and f"took over the lock of process {proc.pid}" in err
    assert json.loads((run / "results.json").read_text())["nit"] == done + 1
    assert (run / LOCK).stat().st_size == 0  # a clean exit leaves no holder record


def test_temporary_names_are_unique_and_swept(tmp_path):
    target = tmp_path / "results.json"
    names = {temp_name(target) for _ in range(50)}
    assert len(names) == 50 and all(str(os.getpid()) in n.name for n in names)
    # another process's name differs even for the same target
    code = (
        "from pathlib import Path; from imptune.infra.runfolder import temp_name; "
        f"print(temp_name(Path({str(target)!r})).name)"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert other.stdout.strip() not in {n.name for n in names}
    assert f".{os.getpid()}." not in other.stdout
    # a dead writer's leftovers go when the next writer takes the lock
    (tmp_path / f".results.json.99999.abcd{TMP_SUFFIX}").write_text("half")
    write_text(target, "{}")
    with FolderLock(tmp_path):
        assert not list(tmp_path.glob(f"*{TMP_SUFFIX}"))
    assert target.read_text() == "{}"


def _assert_consistent(run: Path, old: dict, reference) -> None:
    """Every file whole; results, history and checkpoint agree with a run of the seed."""
    ref_f = np.asarray(reference.optimize.history.f)
    json.loads((run / "run.json").read_text())
    saved = load_checkpoint(run / "checkpoint.pkl").checkpoint
    np.testing.assert_array_equal(saved.f, ref_f[: saved.nfev])
    res = json.loads((run / "results.json").read_text())
    assert res["nfev"] in (old["nfev"], reference.optimize.nfev)
    history = load_history(run)
    np.testing.assert_array_equal(history.f, ref_f[: res["nfev"]])
    best = float(np.min(history.f))
    assert res["objective"] == best


def test_sigkill_at_any_moment_leaves_the_old_run_or_a_resumable_one(
    finished, reference, quick, tmp_path
):
    """Extend a finished run and SIGKILL it in each phase (start, loop, final writes)."""
    old = json.loads((finished / "results.json").read_text())
    rng = random.Random(8)
    t0 = time.monotonic()
    probe = tmp_path / "probe"
    shutil.copytree(finished, probe)
    cmd = ["optimize", "--resume", "{run}", "--iterations", "8", "--no-progress", "--workers", "1"]
    cmd += ["--checkpoint-every", "0"]
    subprocess.run(imptune_cmd(*[c.format(run=probe) for c in cmd]), check=True)
    span = time.monotonic() - t0

    def changed(name):
        def check(run, start):
            try:
                return (run / name).stat().st_mtime_ns > start
            except FileNotFoundError:
                return False

        return check

    triggers = [
        ("start", lambda run, start: False, 0.0),
        ("run.json", changed("run.json"), None),
        ("loop checkpoint", changed("checkpoint.pkl"), None),
        ("history.npz", changed("history.npz"), None),
        ("figures", changed("convergence.png"), None),
        ("csv", changed("best_timeseries.csv"), None),
    ]
    triggers += [(f"random {k}", lambda run, start: False, rng.uniform(0, span)) for k in range(4)]
    for name, hit, delay in triggers:
        run = tmp_path / name.replace(" ", "-")
        shutil.copytree(finished, run)
        start = time.time_ns()
        args = [c.format(run=run) for c in cmd]
        proc = subprocess.Popen(
            imptune_cmd(*args), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
        )
        if delay is not None:
            time.sleep(delay)
        else:
            _wait_for(
                lambda run=run, start=start, hit=hit, proc=proc: (
                    hit(run, start) or proc.poll() is not None
                )
            )
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        _assert_consistent(run, old, reference)
        resumed = tune(
            quick,
            TuningSettings.from_scenario(quick, iterations=8, seed=1),
            out_dir=run,
            resume=True,
            progress=False,
            figures=False,
            workers=1,
        )
        np.testing.assert_array_equal(resumed.optimize.history.f, reference.optimize.history.f)
        np.testing.assert_array_equal(resumed.x, reference.x)
        assert resumed.fun == reference.fun, name
        assert not list(run.rglob(f"*{TMP_SUFFIX}")), name


def test_sigkill_of_a_fresh_run_leaves_nothing_or_a_resumable_run(
    quick, quick_file, reference, tmp_path
):
    rng = random.Random(80)
    for k in range(4):
        run = tmp_path / f"fresh{k}"
        cmd = imptune_cmd(
            "optimize", "-s", str(quick_file), "--iterations", "8", "--seed", "1",
            "--out", str(run), "--no-progress", "--workers", "1", "--checkpoint-every", "0",
        )  # fmt: skip
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _wait_for(
            lambda run=run, proc=proc: (run / "run.json").exists() or proc.poll() is not None
        )
        time.sleep(rng.uniform(0.0, 1.0))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        if (run / "results.json").exists():  # it finished first: the whole run is there
            res = json.loads((run / "results.json").read_text())
            assert res["nfev"] == reference.optimize.nfev
            continue
        resumed = tune(
            quick,
            TuningSettings.from_scenario(quick, iterations=8, seed=1),
            out_dir=run,
            resume=True,
            progress=False,
            figures=False,
            workers=1,
        )
        np.testing.assert_array_equal(resumed.optimize.history.f, reference.optimize.history.f)


def test_sigterm_saves_an_exact_checkpoint(quick, quick_file, tmp_path):
    run = tmp_path / "run"
    cmd = imptune_cmd(
        "optimize",
        "-s",
        str(quick_file),
        "--iterations",
        "100000",
        "--seed",
        "2",
        "--out",
        str(run),
        "--no-progress",
        "--workers",
        "1",
    )  # fmt: skip  (checkpoint every 30 s: only the signal writes one here)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert _wait_for(lambda: _lock_held(run) and (run / "run.json").exists())
    time.sleep(1.0)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "the same command with --resume" in err and "Traceback" not in err
    saved = load_checkpoint(run / "checkpoint.pkl").checkpoint
    assert saved.nit >= 1 and not (run / "results.json").exists()
    more = saved.nit + 2
    resumed = tune(
        quick,
        TuningSettings.from_scenario(quick, iterations=more, seed=2),
        out_dir=run,
        resume=True,
        progress=False,
        figures=False,
        workers=1,
    )
    fresh = tune(
        quick,
        TuningSettings.from_scenario(quick, iterations=more, seed=2),
        progress=False,
        figures=False,
        workers=1,
    )
    np.testing.assert_array_equal(resumed.optimize.history.f, fresh.optimize.history.f)


def test_a_foreign_checkpoint_is_refused_naming_what_differs(
    finished, quick, quick_file, tmp_path, capsys
):
    run, other = tmp_path / "run", tmp_path / "other"
    shutil.copytree(finished, run)
    base = ["-s", str(quick_file), "--iterations", "2", "--no-progress", "--no-figures"]
    assert main(["optimize", *base, "--seed", "5", "--out", str(other)]) == 0
    shutil.copy(other / "checkpoint.pkl", run / "checkpoint.pkl")
    rc, err = cli(["optimize", "--resume", str(run), "--iterations", "9"], capsys)
    assert rc == 2 and "checkpoint.pkl belongs to another run" in err
    assert "seed (5 there, 1 in this run)" in err
    # same settings, another scenario: the content hash tells them apart
    changed = with_values(quick, {"plate.stiffness": 4e4})
    scen2 = tmp_path / "changed.toml"
    save_scenario(changed, scen2)
    third = tmp_path / "third"
    argv = ["optimize", "-s", str(scen2), "--iterations", "4", "--seed", "1", "--no-progress"]
    assert main([*argv, "--out", str(third), "--no-figures"]) == 0
    shutil.copy(third / "checkpoint.pkl", run / "checkpoint.pkl")
    rc, err = cli(["optimize", "--resume", str(run), "--iterations", "9"], capsys)
    assert rc == 2 and "scenario content" in err
    (run / "checkpoint.pkl").write_bytes(b"\x80\x05junk")
    rc, err = cli(["optimize", "--resume", str(run), "--iterations", "9"], capsys)
    assert rc == 2 and "is not a readable checkpoint" in err


def test_periodic_checkpoints_follow_elapsed_time(quick, tmp_path, monkeypatch):
    """Checkpoints by time, not per iteration: a 0 s interval saves after every one."""
    from imptune.tuning import folder

    saved = []
    real = folder.save_checkpoint
    monkeypatch.setattr(
        folder, "save_checkpoint", lambda *a, **k: (saved.append(a[1].nit), real(*a, **k))
    )
    s = TuningSettings.from_scenario(quick, iterations=5, seed=0)
    tune(quick, s, out_dir=tmp_path / "a", progress=False, figures=False, checkpoint_every=3600)
    assert saved == [5]  # only the final one
    saved.clear()
    tune(quick, s, out_dir=tmp_path / "b", progress=False, figures=False, checkpoint_every=0)
    assert saved == [1, 2, 3, 4, 5, 5]


# ======================================================================= nothing hangs
@pytest.fixture
def silent_port():
    """A TCP port that accepts connections and never says a word."""
    server = socket.socket()
    server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    server.bind(("127.0.0.1", 0))
    server.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                pass

    t = threading.Thread(target=accept, daemon=True)
    t.start()
    yield server.getsockname()[1]
    stop.set()
    t.join()
    for c in held:
        c.close()
    server.close()


def test_a_dask_address_that_never_answers_fails_in_bounded_time(
    silent_port, finished, tmp_path, capsys, monkeypatch
):
    from imptune.tuning import evaluators

    monkeypatch.setattr(evaluators, "CONNECT_TIMEOUT_S", 1.5)
    run = tmp_path / "run"
    shutil.copytree(finished, run)
    before = snapshot(run)
    t0 = time.monotonic()
    argv = ["optimize", "--resume", str(run), "--iterations", "6"]
    rc, err = cli([*argv, "--dask", f"127.0.0.1:{silent_port}"], capsys)
    elapsed = time.monotonic() - t0
    # bounded: Dask's own default would wait 30 s; the margin is for a loaded machine
    # (the suite runs on two workers)
    assert rc == 2 and elapsed < 12.0, (elapsed, err)
    assert (
        f"--dask: the scheduler at tcp://127.0.0.1:{silent_port} did not answer within 1.5 s"
        in (err)
    )
    assert snapshot(run) == before


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"simulation.dt": 1e-12}, field("simulation.max_steps", "1.4e+13", "GB", "5000000")),
        ({"task.segments[0].duration": 1e9}, field("simulation.max_steps", "1e+09 s", "1e+12")),
        ({"task.final_hold": 1e7}, field("simulation.max_steps", "1e+07 s", "1e+10")),
    ],
)
def test_huge_runs_are_refused_with_their_size(changes, message):
    with pytest.raises(ScenarioError, match=message):
        with_values(imptune.paper_scenario(), changes)


def test_a_huge_run_may_be_asked_for_explicitly():
    sc = with_values(
        imptune.paper_scenario(), {"simulation.dt": 2e-6, "simulation.max_steps": 7_000_001}
    )
    assert sc.duration / sc.simulation.dt > 5_000_000


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (
            ["sensitivity", "--grid", "100000"],
            r"--grid: 100000 x 100000 = 1e\+10 runs .* limit is",
        ),
        (["compare", "--evals", "10000000", "--seeds", "1000"], r"--evals: .* GB; the limit is"),
        (["compare", "--seeds", "1000000"], r"--seeds: 1000000 is more than the limit"),
        (["optimize", "--evals", "1.5"], r"argument --evals: invalid int value"),
        (["optimize", "--evals", "60000000"], r"--evals: .* 1.92 GB of history; the limit is"),
        (["optimize", "--iterations", "10000000000"], r"--iterations: .* GB of history"),
    ],
)
def test_huge_work_is_refused_up_front(argv, message, capsys):
    with pytest.raises(SystemExit) if "1.5" in argv else _nothing():
        rc, err = cli(argv, capsys)
        assert rc == 2 and re.search(message, err), err
    if "1.5" in argv:
        assert re.search(message, capsys.readouterr().err)


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_a_dask_batch_that_does_not_come_back_in_time_is_an_error(quick):
    from imptune.infra.errors import EvaluationError
    from imptune.tuning.evaluators import DaskEvaluator

    ev = DaskEvaluator(quick, "local", n_workers=1, batch_timeout=0.05)
    try:
        X = np.tile([79.17, 32.41, 6.65], (400, 1))  # seconds of work on one worker
        t0 = time.monotonic()
        with pytest.raises(EvaluationError, match=field("dask", "400", "0.05 s")):
            ev(X)
        assert time.monotonic() - t0 < 5.0
    finally:
        ev.close()


def test_every_network_wait_is_bounded():
    """Each wait on Dask in the evaluator carries a timeout."""
    text = (SRC / "tuning" / "evaluators.py").read_text()
    assert "Client(address, timeout=" in text
    assert "wait(futures, timeout=" in text
    assert "callback_timeout=" in text
    assert "asyncio.wait_for(ask(), timeout)" in text


# ======================================================================= refused
@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("", "--gains: empty"),
        ("1,,2,3", "--gains: an empty value in '1,,2,3'"),
        ("1,2,", "--gains: an empty value"),
        (",", "--gains: an empty value"),
        ("a,b,c", "--gains: expected numbers"),
        ("nan,1,1", "--gains: must be finite"),
        ("inf,1,1", "--gains: must be finite"),
        ("1,2", "--gains: expected 3 values"),
        ("-1,2,3", "--gains: must be >= 0"),
        ("1_0,1,1", "--gains: expected numbers"),
    ],
)
def test_malformed_gains_are_refused(value, message, capsys, tmp_path):
    out = tmp_path / "o"
    rc, err = cli(["simulate", f"--gains={value}", "--out", str(out)], capsys)
    assert rc == 2 and message in err, err
    rc, err = cli(["sensitivity", f"--gains={value}", "--out", str(out)], capsys)
    assert rc == 2 and message in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("gains", "message"),
    [
        (np.array([[1 + 2j, 2, 3]]), field("gains", "complex")),
        ([["1", "2", "3"]], field("gains", "text", "['1', '2', '3']")),
        ("79,32,6", field("gains", "text", "'79,32,6'")),
        (np.array([[None, 1, 2]], dtype=object), field("gains", "NoneType")),
        (np.array([["1", 2, 3]], dtype=object), field("gains", "int, str")),
        (np.array([[True, False, True]]), field("gains", "bool")),
        ([[1, 2, 3], [1, 2]], field("gains", "rectangular")),
        ([[np.nan, 1, 2]], field("gains", "finite")),
    ],
)
def test_the_api_rejects_non_real_arrays(gains, message):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no ComplexWarning on the way
        with pytest.raises(ValueError, match=message):
            imptune.evaluate(imptune.paper_scenario(), gains)
        if isinstance(gains, np.ndarray):  # one gain vector, through simulate
            with pytest.raises(ValueError, match=message):
                imptune.simulate(imptune.paper_scenario(), gains[0])


@pytest.mark.parametrize(
    ("line", "field"),
    [
        ("value = nan", "targets[0].value: must be a finite number"),
        ("value = inf", "targets[0].value: must be a finite number"),
        ("value = -inf", "targets[0].value: must be a finite number"),
        ("value = 1.0\nweight = nan", "targets[0].weight"),
        ("value = 1.0\ngains = [nan, 1, 1]", "targets[0].gains[0]"),
    ],
)
def test_nan_and_infinite_calibration_numbers_are_refused(line, field, tmp_path, capsys):
    spec = tmp_path / "targets.toml"
    spec.write_text(
        '[[parameters]]\npath = "plate.damping"\nmin = 100\nmax = 900\n\n'
        f"[[targets]]\n{line}\n" + ("gains = [1, 1, 1]\n" if "gains" not in line else "")
    )
    rc, err = cli(["calibrate", "--targets", str(spec), "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and field in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "argv",
    [
        ["optimize", "--out="],
        ["optimize", "--resume="],
        ["optimize", "--optimizer="],
        ["optimize", "--dask="],
        ["simulate", "--scenario="],
        ["simulate", "--out", " "],
        ["calibrate", "--targets="],
        ["compare", "--optimizers=bees", "--out="],
    ],
)
def test_an_empty_option_is_an_error_not_a_default(argv, capsys, tmp_path, monkeypatch):
    """`--out=` would write into the working folder, `--resume=` start a fresh run."""
    monkeypatch.chdir(tmp_path)
    rc, err = cli(argv, capsys)
    flag = next(a for a in argv[1:] if a.startswith("--") and not a.startswith("--optimizers="))
    assert rc == 2 and err.startswith(f"error: {flag.rstrip('=')}: empty"), err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["optimize", "--checkpoint-every", "nan", "--iterations", "1"], "--checkpoint-every"),
        (["optimize", "--dask", "local", "--workers", "100000", "--iterations", "1"],
         "--workers: 100000 local Dask worker processes"),
    ],
)  # fmt: skip
def test_odd_numbers_are_refused(argv, message, capsys, tmp_path):
    rc, err = cli([*argv, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and message in err, err
    assert not (tmp_path / "o").exists()


def test_text_is_not_read_as_a_number(tmp_path, capsys):
    text = (Path(imptune.__file__).parent / "data" / "scenarios" / "paper.toml").read_text()
    scen = tmp_path / "quoted.toml"
    scen.write_text(re.sub(r"(?m)^stiffness = .*$", 'stiffness = "1e5"', text, count=1))
    rc, err = cli(["simulate", "-s", str(scen), "--no-figures", "--out", str(tmp_path / "o")],
                  capsys)  # fmt: skip
    assert rc == 2 and "plate.stiffness: Input should be a valid number" in err, err
    spec = tmp_path / "t.toml"
    spec.write_text('[[parameters]]\npath = "plate.damping"\nmin = 1\nmax = 9\n'
                    '[[targets]]\ngains = [1, 1, 1]\nvalue = "300"\n')  # fmt: skip
    rc, err = cli(["calibrate", "--targets", str(spec)], capsys)
    assert rc == 2 and "targets[0].value: Input should be a valid number" in err, err


def test_messages_name_the_file_and_the_form(tmp_path, capsys):
    latin = tmp_path / "latin1.toml"
    latin.write_bytes('name = "Müller"\n'.encode("latin-1"))
    folder = tmp_path / "a-folder.toml"
    folder.mkdir()
    cases = [
        (["simulate", "-s", str(latin)], f"{latin}: not UTF-8 text (byte 0xfc at offset 9)"),
        (["simulate", "-s", str(folder)], f"{folder}: is a folder; expected a scenario TOML"),
        (["calibrate", "--targets", str(folder)], "is a folder; expected a target TOML file"),
        (["calibrate", "--targets", str(latin)], "not UTF-8 text"),
        (["optimize", "--dask", "my-cluster"], "--dask: expected 'local' or a scheduler address"),
        (["compare", "--dask", "tcp://host"], "HOST:PORT"),
        (["optimize", "--resume", str(tmp_path / "none")], "--resume: "),
        (["optimize", "--out", str(latin)], f"--out: {latin} is a file, not a folder"),
        (["reproduce", "--iterations", "0"], "--iterations: must be >= 1"),
        (["compare", "--optimizers", "bees,,pso"], "--optimizers: an empty name"),
    ]
    for argv, message in cases:
        rc, err = cli(argv, capsys)
        assert rc == 2 and message in err, (argv, err)
        assert err.count("\n") == 1 and "Traceback" not in err


def test_the_library_names_arguments_and_the_cli_names_flags(tmp_path):
    """No CLI flag is spelled in library code; the CLI translates argument names."""
    import ast

    flag = re.compile(r"--(resume|dask|iterations|evals|workers|gains|seeds|grid|out)\b")
    offenders = []
    for path in SRC.rglob("*.py"):
        if path.relative_to(SRC).parts[0] == "cli":  # the CLI itself
            continue
        tree = ast.parse(path.read_text())
        docstrings = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef))
            and node.body
            and isinstance(node.body[0], ast.Expr)
        }
        for node in ast.walk(tree):
            if (
                isinstance(node, ast.Constant)
                and isinstance(node.value, str)
                and id(node) not in docstrings
                and flag.search(node.value)
            ):
                offenders.append(f"{path.relative_to(SRC)}:{node.lineno}: {node.value!r}")
    assert offenders == []
    with pytest.raises(InputError) as err:
        tune("paper", TuningSettings.from_scenario(imptune.paper_scenario(), iterations=1),
             workers=0)  # fmt: skip
    assert err.value.argument == "workers" and str(err.value).startswith("workers: ")
    with pytest.raises(InputError, match=field("iterations", ">= 1", "0")):
        TuningSettings.from_scenario(imptune.paper_scenario(), iterations=0)
    with pytest.raises(InputError, match=field("out_dir", "resume", "run.json")):
        tune("paper", out_dir=tmp_path, resume=True)


def test_no_warning_is_printed_before_a_clean_error(monkeypatch, capsys):
    import imptune.cli.simulate as cli_module

    def noisy(spec):
        np.log(np.zeros(2))  # RuntimeWarning: divide by zero
        warnings.warn("something odd", UserWarning, stacklevel=1)
        raise ScenarioError(f"{spec}: bad")

    monkeypatch.setattr(cli_module, "read_scenario", noisy)
    rc, err = cli(["simulate", "-s", "x.toml"], capsys)
    assert rc == 2 and err == "error: x.toml: bad\n"


# ======================================================================= what the user sees
def _last_postfix(err: str, key: str) -> float:
    values = re.findall(rf"{key}=([-+0-9.eE]+|inf)", err)
    assert values, err
    return float(values[-1])


def test_progress_bars_end_on_the_best_value(quick_file, tmp_path, capsys):
    argv = ["compare", "-s", str(quick_file), "--optimizers", "random,bees", "--seeds", "3"]
    assert main([*argv, "--evals", "12", "--out", str(tmp_path / "c")]) == 0
    err = capsys.readouterr().err
    data = json.loads((tmp_path / "c" / "compare.json").read_text())
    best = min(min(v) for v in data["best"].values())
    assert _last_postfix(err, "best") == pytest.approx(best, rel=1e-3)
    spec = tmp_path / "t.toml"
    spec.write_text(
        'optimizer = "random"\nevals = 6\n[[parameters]]\npath = "plate.damping"\n'
        "min = 100\nmax = 900\n[[targets]]\ngains = [79.17, 32.41, 6.65]\nvalue = 300.0\n"
        '[variants]\n"controller.feedforward" = ["desired", "none"]\n'
    )
    assert main(["calibrate", "-s", str(quick_file), "--targets", str(spec),
                 "--out", str(tmp_path / "k")]) == 0  # fmt: skip
    err = capsys.readouterr().err
    losses = [r["loss"] for r in json.loads((tmp_path / "k" / "calibration.json").read_text())]
    assert _last_postfix(err, "best_loss") == pytest.approx(min(losses), rel=1e-2)


def test_sensitivity_shows_whole_names_and_marks_diverged_runs(quick, tmp_path):
    from imptune.studies.sensitivity import UNKNOWNS, gain_map, plot_kb_map, sensitivity_table

    data = {
        "factors": (0.5, 1.0),
        "unknowns": {p: [1.0, 2.0] for p in UNKNOWNS},
        "gains_sweep": {"k": [1.0, 2.0]},
    }
    table = sensitivity_table(data)
    for label in UNKNOWNS.values():
        assert label in table  # "link-1 radius (I1)" whole, not cut at 11 characters
    k, b, J, diverged = gain_map(quick, 6.65, k_range=(0, 60), b_range=(0, 40), n=5,
                                 return_diverged=True)  # fmt: skip
    assert diverged.any() and not diverged.all()
    assert np.all(J[diverged] >= quick.simulation.divergence_penalty)
    fig = plot_kb_map(k, b, J, diverged, [10, 10, 6.65])
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert f"diverged ({int(diverged.sum())} of 25 runs)" in labels


def test_optimize_help_lists_the_optimizers(capsys):
    with pytest.raises(SystemExit):
        main(["optimize", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    for name in imptune.available_optimizers():
        assert name in text
    assert "HOST:PORT" in text and "--overwrite" in text and "--checkpoint-every" in text
