"""The compiled kernels a wheel ships (imptune.prebuild): valid wherever the package is
installed, copied into the cache folder at import, never over the cache's own files."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import imptune
from imptune import numba_setup
from imptune.sim import kernel

REPO_SRC = Path(__file__).resolve().parents[1] / "src"

CHILD = """
import json, sys
import numpy as np
import imptune
from imptune.sim import kernel
r = imptune.simulate("paper")
np.save(sys.argv[1], np.concatenate([r.q.ravel(), r.qd.ravel(), r.contact_force.ravel()]))
stats = kernel._block.stats
print(json.dumps({"objective": r.objective, "module": imptune.__file__,
                  "hits": sum(stats.cache_hits.values()),
                  "misses": sum(stats.cache_misses.values())}))
"""


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    return env | extra


def test_kernels_are_cached_under_their_modules_folder():
    imptune.simulate("paper")
    assert numba_setup.CACHE_DIR is not None
    assert kernel._block.stats.cache_path == str(numba_setup.CACHE_DIR / "sim")
    assert list((numba_setup.CACHE_DIR / "sim").glob("kernel._block-*.nbi"))


def test_other_codes_kernels_keep_numbas_locators():
    def f():
        return 1

    assert numba_setup._PackageCacheLocator.from_function(f, __file__) is None


def test_a_moved_install_loads_its_prebuilt_kernels_without_compiling(tmp_path):
    """The package and its prebuilt folder copied elsewhere (another path, new time
    stamps): the first simulate compiles nothing and gives the same bits as here."""
    here = imptune.simulate("paper")  # compiles into (or loads from) this process's cache
    site = tmp_path / "site"
    shutil.copytree(numba_setup._PACKAGE, site / "imptune",
                    ignore=shutil.ignore_patterns("__pycache__", "_prebuilt"))  # fmt: skip
    shipped = site / "imptune" / "_prebuilt" / numba_setup.CACHE_DIR.name
    shutil.copytree(numba_setup.CACHE_DIR, shipped, ignore=shutil.ignore_patterns("*.tmp*"))
    empty = tmp_path / "cache"
    out = tmp_path / "series.npy"
    res = subprocess.run([sys.executable, "-c", CHILD, str(out)], capture_output=True, text=True,
                         env=_env(PYTHONPATH=str(site), IMPTUNE_CACHE_DIR=str(empty)),
                         timeout=600)  # fmt: skip
    assert res.returncode == 0, res.stderr
    child = json.loads(res.stdout.strip().splitlines()[-1])
    assert Path(child["module"]).is_relative_to(site)
    assert child["misses"] == 0 and child["hits"] == 1
    assert "compiling" not in res.stderr
    assert child["objective"] == here.objective
    series = np.concatenate([here.q.ravel(), here.qd.ravel(), here.contact_force.ravel()])
    assert np.array_equal(np.load(out), series)
    assert list((empty / shipped.name / "sim").glob("kernel._block-*.nbi"))


def test_seeding_copies_missing_files_only(tmp_path, monkeypatch):
    prebuilt = tmp_path / "prebuilt"
    (prebuilt / "key" / "sim").mkdir(parents=True)
    (prebuilt / "key" / "sim" / "kernel._block-1.py311.nbi").write_bytes(b"shipped")
    (prebuilt / "key" / "sim" / "kernel._block-1.py311.1.nbc").write_bytes(b"shipped")
    (prebuilt / "key" / "manifest.json").write_text("{}")
    cache = tmp_path / "cache" / "key"
    (cache / "sim").mkdir(parents=True)
    (cache / "sim" / "kernel._block-1.py311.nbi").write_bytes(b"own")
    monkeypatch.setattr(numba_setup, "PREBUILT_DIR", prebuilt)
    monkeypatch.delenv("IMPTUNE_PREBUILT", raising=False)
    assert numba_setup._seed_from_prebuilt(cache) == 1
    assert (cache / "sim" / "kernel._block-1.py311.nbi").read_bytes() == b"own"
    assert (cache / "sim" / "kernel._block-1.py311.1.nbc").read_bytes() == b"shipped"
    assert not (cache / "manifest.json").exists()
    assert numba_setup._seed_from_prebuilt(cache) == 0
    assert numba_setup._seed_from_prebuilt(tmp_path / "cache" / "other-key") == 0
    (cache / "sim" / "kernel._block-1.py311.1.nbc").unlink()
    monkeypatch.setenv("IMPTUNE_PREBUILT", "0")
    assert numba_setup._seed_from_prebuilt(cache) == 0


def test_prebuild_refuses_a_cache_folder_elsewhere(tmp_path):
    res = subprocess.run([sys.executable, "-m", "imptune.prebuild", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120,
                         env=_env(IMPTUNE_CACHE_DIR=str(tmp_path / "cache")))  # fmt: skip
    assert res.returncode != 0
    assert "IMPTUNE_CACHE_DIR must be" in res.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.skipif(
    numba_setup._PACKAGE.is_relative_to(REPO_SRC),
    reason="imptune imported from the source tree (an editable install)",
)
def test_the_installed_wheel_ships_the_paper_kernels_for_this_machine():
    """Run where the suite tests an installed wheel (CI: ``pip install .``)."""
    if os.environ.get("IMPTUNE_PREBUILD", "1").strip() == "0":
        pytest.skip("built with IMPTUNE_PREBUILD=0")
    shipped = numba_setup.PREBUILT_DIR / numba_setup.CACHE_DIR.name
    manifest = json.loads((numba_setup.PREBUILT_DIR / "manifest.json").read_text())
    assert manifest["sources"] == numba_setup.CACHE_DIR.name
    from numba.core.registry import cpu_target

    magic = list(map(str, cpu_target.target_context.codegen().magic_tuple()))
    assert manifest["cpu"] == magic
    assert list((shipped / "sim").glob("kernel._block-*.nbi"))
    assert list((numba_setup.CACHE_DIR / "sim").glob("kernel._block-*.nbi"))
