"""The lockstep kernel: a rollout's result does not depend on its block, lane or thread."""

from __future__ import annotations

import numpy as np
import pytest

import imptune
from imptune import with_values
from imptune.sim import kernel as Kn

from .messages import field


@pytest.fixture(scope="module")
def short():
    paper = imptune.paper_scenario()
    return with_values(paper, {f"task.segments[{k}].duration": 0.3 for k in range(7)})


def gains(n, seed=0):
    g = np.random.default_rng(seed).uniform([0.0, 0.0, 0.0], [400.0, 60.0, 20.0], (n, 3))
    g[5] = [1e5, 0.0, 0.0]  # diverges
    return g


def test_blocks_lanes_and_threads_do_not_change_a_result(short):
    g = gains(37)  # 3 blocks, the last one partly idle
    one, st1 = imptune.evaluate(short, g, workers=1, return_status=True)
    two, st2 = imptune.evaluate(short, g, workers=2, return_status=True)
    assert np.array_equal(one, two) and np.array_equal(st1, st2)
    assert st1[5] != Kn.OK and np.sum(st1 == Kn.OK) > 10  # diverging lanes among live ones
    order = np.random.default_rng(1).permutation(len(g))  # other lanes, other neighbours
    assert np.array_equal(imptune.evaluate(short, g[order], workers=2), one[order])
    for k in (0, 5, 36):  # a lane of its own block, recorded
        assert imptune.simulate(short, g[k]).objective == one[k]


def _evaluate_in_child(short, g, out):
    out.put(imptune.evaluate(short, g, workers=2))


def test_a_forked_process_gets_threads_of_its_own(short):
    """The evaluation threads are kept for later batches; a child forked after them
    inherits the pool but not its threads, and must not wait on them forever."""
    import multiprocessing

    g = gains(40)
    parent = imptune.evaluate(short, g, workers=2)  # the pool now exists, with its threads
    ctx = multiprocessing.get_context("fork")
    out = ctx.Queue()
    child = ctx.Process(target=_evaluate_in_child, args=(short, g, out))
    child.start()
    try:
        got = out.get(timeout=120)
    finally:
        child.join(timeout=30)
        if child.is_alive():
            child.kill()
    assert np.array_equal(got, parent)


def test_a_diverging_neighbour_leaves_the_others_alone(short):
    g = gains(16)
    calm = np.delete(g, 5, axis=0)
    assert np.array_equal(
        imptune.evaluate(short, g)[np.arange(16) != 5], imptune.evaluate(short, calm)
    )


def test_block_rejects_more_rows_than_lanes(short):
    from imptune.sim.plan import prepare

    with pytest.raises(ValueError, match=field("gains", "16", "17")):
        Kn.run_block(prepare(short).plan, np.ones((Kn.LANES + 1, 9)))


def test_a_strided_plan_gets_its_own_machine_code(short):
    """The direct call after the first is keyed on array layouts, not only on the literals.

    A plan with a Fortran-ordered task table is another Numba signature; handing
    it the machine code compiled for C-ordered arrays would read it wrongly.
    """
    from imptune.sim.plan import gains_to_axes, prepare

    plan = prepare(short).plan
    strided = plan._replace(task=plan.task._replace(x_d=np.asfortranarray(plan.task.x_d)))
    assert not strided.task.x_d.flags.c_contiguous
    g = gains_to_axes(gains(16)[:8])
    first, _, _ = Kn.run_block(plan, g)
    other, _, _ = Kn.run_block(strided, g)
    again, _, _ = Kn.run_block(plan, g)
    np.testing.assert_allclose(other, first, rtol=1e-12)
    assert np.array_equal(again, first)
    key = Kn.kernel_key(plan)
    layouts = {k[1] for k in Kn._SPECIALISED if k[0] == key}
    assert len(layouts) >= 2
