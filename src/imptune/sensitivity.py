"""Sensitivity of the objective to the paper's unknowns and to the gains.

One-at-a-time sweeps multiply each quantity by factors around its nominal
value (all else fixed); the 2-D map scans (k, b) at fixed i.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imptune import jsonio
from imptune.scenario.loader import get_value, with_values
from imptune.scenario.schema import Scenario
from imptune.sim.rollout import evaluate

#: The unknowns swept by default (scenario paths), with the factors applied.
UNKNOWNS = {
    "plate.stiffness": "plate stiffness",
    "plate.damping": "plate damping",
    "task.segments[*].duration": "segment duration",
    "robot.links[0].radius": "link-1 radius (I1)",
    "simulation.dt": "time step",
}
FACTORS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 4.0)


def _set(scenario: Scenario, path: str, factor: float) -> Scenario:
    if "[*]" in path:
        head, tail = path.split("[*]", 1)
        n = len(get_value(scenario, head))
        paths = [f"{head}[{k}]{tail}" for k in range(n)]
    else:
        paths = [path]
    return with_values(scenario, {p: get_value(scenario, p) * factor for p in paths})


def sweep_unknowns(
    scenario: Scenario, gains, unknowns=UNKNOWNS, factors=FACTORS
) -> dict[str, list[float]]:
    """Objective at ``gains`` for each unknown scaled by each factor."""
    out = {}
    jobs = [(path, f) for path in unknowns for f in factors]

    def run(job):
        path, f = job
        try:
            sc = _set(scenario, path, f)
        except ValueError:
            return float("nan")
        return float(evaluate(sc, [gains], workers=1)[0])

    values = [run(job) for job in jobs]  # each run takes milliseconds
    for k, path in enumerate(unknowns):
        out[path] = values[k * len(factors) : (k + 1) * len(factors)]
    return out


def sweep_gains(scenario: Scenario, gains, factors=FACTORS) -> dict[str, list[float]]:
    g = np.asarray(gains, dtype=float)
    rows = []
    for j in range(3):
        for f in factors:
            x = g.copy()
            x[j] *= f
            rows.append(x)
    obj = evaluate(scenario, np.array(rows))
    n = len(factors)
    return {name: obj[j * n : (j + 1) * n].tolist() for j, name in enumerate("kbi")}


def gain_map(
    scenario: Scenario, i_gain: float, k_range=(0.0, 250.0), b_range=(0.0, 50.0), n: int = 41
):
    """Objective over a (k, b) grid at fixed ``i``; returns (k, b, J) with J (n_b, n_k)."""
    k = np.linspace(*k_range, n)
    b = np.linspace(*b_range, n)
    K, B = np.meshgrid(k, b)
    X = np.column_stack([K.ravel(), B.ravel(), np.full(K.size, i_gain)])
    return k, b, evaluate(scenario, X).reshape(K.shape)


def sensitivity_study(scenario: Scenario, gains, out_dir: str | Path, n_map: int = 41) -> dict:
    """Run the sweeps and the map; write ``sensitivity.json`` and PNG plots."""
    import matplotlib.pyplot as plt

    from imptune.plotting import STYLE

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    base = float(evaluate(scenario, [gains])[0])
    unknowns = sweep_unknowns(scenario, gains)
    gsweep = sweep_gains(scenario, gains)
    k, b, J = gain_map(scenario, float(gains[2]), n=n_map)
    data = {
        "gains": list(map(float, gains)),
        "objective": base,
        "factors": FACTORS,
        "unknowns": unknowns,
        "gains_sweep": gsweep,
        "map": {"k": k.tolist(), "b": b.tolist(), "J": J.tolist(), "i": float(gains[2])},
    }
    (out / "sensitivity.json").write_text(jsonio.dumps(data))
    with plt.rc_context(STYLE):
        fig, axes = plt.subplots(1, 2, figsize=(9.0, 3.4), sharey=True)
        for path, vals in unknowns.items():
            axes[0].plot(FACTORS, vals, "o-", ms=3, label=UNKNOWNS.get(path, path))
        for name, vals in gsweep.items():
            axes[1].plot(FACTORS, vals, "o-", ms=3, label=name)
        for ax, title in zip(axes, ("unknowns of the paper", "gains"), strict=True):
            ax.set_xscale("log")
            ax.set_xticks(FACTORS, [f"{f:g}" for f in FACTORS])
            ax.minorticks_off()
            ax.set_xlabel("factor on the nominal value")
            ax.set_title(f"objective vs {title}")
            ax.axhline(base, color="0.5", lw=0.8, ls="--")
            ax.legend(fontsize=7)
        axes[0].set_ylabel("objective")
        axes[0].set_yscale("log")
        fig.tight_layout()
        fig.savefig(out / "sensitivity_sweeps.png", dpi=150)
        plt.close(fig)
        fig, ax = plt.subplots(figsize=(5.4, 4.2))
        finite = np.where(J < 1e8, J, np.nan)
        cs = ax.contourf(k, b, np.log10(finite), levels=30, cmap="viridis")
        fig.colorbar(cs, label="log10 objective")
        ax.plot(gains[0], gains[1], "r*", ms=10, label=f"gains ({gains[0]:g}, {gains[1]:g})")
        ax.set_xlabel("k [N/m]")
        ax.set_ylabel("b [N s/m]")
        ax.set_title(f"objective over (k, b) at i = {gains[2]:g}")
        ax.legend(loc="upper right", frameon=True)
        fig.tight_layout()
        fig.savefig(out / "sensitivity_kb_map.png", dpi=150)
        plt.close(fig)
    return data
