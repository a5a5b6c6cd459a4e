"""Sensor noise and delay ([sensor]): the reading, the closed loop it drives, the worlds.

The oracle for the delayed loop is written from the physics alone: the 1-DOF
wall push of ``test_one_dof`` is a point mass ``m_eff`` on a line; with the
controller acting on the end point ``D`` steps late, semi-implicit Euler is
the linear recurrence

    v[s+1] = v[s] + dt / m (F - K y[s-D] - B v[s-D] - max(k y[s] + c v[s], 0)),
    y[s+1] = y[s] + dt v[s+1],

(the wall never pulls), whose linear part's spectral radius says whether the
loop is stable; none of it is taken from the kernel's code.
"""

from __future__ import annotations

import numpy as np
import pytest

import imptune
from imptune.scenario import ScenarioError, with_values
from imptune.scenario.uncertainty import world_scenarios
from imptune.sim import kernel as Kn
from imptune.sim.plan import gains_to_axes, prepare
from imptune.sim.reference import reference_rollout

from .messages import field
from .test_one_dof import FORCE, M_EFF, wall_push

K_WALL, C_WALL, K_CTRL, DT, DELAY = 1.0e4, 40.0, 300.0, 1e-3, 10


def delayed_push(B, delay_steps, **changes):
    return wall_push(
        **{
            "controller.gains": [K_CTRL, B, 0.0],
            "simulation.integrator": "semi-implicit-euler",
            "simulation.dt": DT,
            "task.segments[0].duration": 1.0,
            "sensor.pose_delay": delay_steps * DT,
            **changes,
        }
    )


def recurrence(B, D, steps):
    """Depth y[s] of the linear 1-DOF loop above, from rest at the surface."""
    y, v = np.zeros(steps + 1), np.zeros(steps + 1)
    for s in range(steps):
        j = max(s - D, 0)
        plate = max(K_WALL * y[s] + C_WALL * v[s], 0.0) if y[s] > 0 else 0.0  # never pulls
        f = FORCE - K_CTRL * y[j] - B * v[j] - plate
        v[s + 1] = v[s] + DT / M_EFF * f
        y[s + 1] = y[s] + DT * v[s + 1]
    return y[:steps]


def spectral_radius(B, D):
    """Of the recurrence's homogeneous part, state (y[s..s-D], v[s..s-D])."""
    N = D + 1
    A = np.zeros((2 * N, 2 * N))
    v_row = np.zeros(2 * N)
    v_row[N] = 1.0 - DT * C_WALL / M_EFF
    v_row[0] = -DT * K_WALL / M_EFF
    v_row[D] += -DT * K_CTRL / M_EFF
    v_row[N + D] += -DT * B / M_EFF
    A[N] = v_row
    A[0] = np.eye(2 * N)[0] + DT * v_row
    for j in range(1, N):
        A[j, j - 1] = A[N + j, N + j - 1] = 1.0
    return float(np.max(np.abs(np.linalg.eigvals(A))))


def critical_damping_gain(D):
    """The controller damping at which the delayed loop loses stability (bisection)."""
    lo, hi = 50.0, 400.0
    assert spectral_radius(lo, D) < 1 < spectral_radius(hi, D)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if spectral_radius(mid, D) < 1 else (lo, mid)
    return lo


@pytest.mark.parametrize("factor", [0.85, 1.15])
def test_a_delayed_loop_follows_the_linear_recurrence_and_its_stability(factor):
    B = factor * critical_damping_gain(DELAY)
    r = imptune.simulate(delayed_push(B, DELAY))
    y_lin = recurrence(B, DELAY, r.steps)
    # the point-mass picture holds while the tip is at the wall
    off = np.flatnonzero(y_lin[1:] <= 0.0)
    k = int(off[0]) + 1 if off.size else r.steps
    y_ss = FORCE / (K_CTRL + K_WALL)
    assert k > 100
    np.testing.assert_allclose(r.x[:k, 0], y_lin[:k], rtol=0, atol=2e-3 * y_ss)
    swing = np.abs(r.x[:, 0] - y_ss)
    early, late = swing[100:300].max(), swing[-200:].max()
    if factor < 1:  # stable: it settles on the statics
        assert late < 0.02 * early
        assert r.normal_force[-1] == pytest.approx(K_WALL * y_ss, rel=2e-3)
    else:  # unstable: the oscillation grows until the tip bounces off the wall
        assert late > 2 * early
        assert r.metrics["contact_losses"] >= 1


def test_the_same_damping_without_delay_is_stable():
    B = 1.15 * critical_damping_gain(DELAY)
    assert spectral_radius(B, 0) < 1
    r = imptune.simulate(delayed_push(B, 0))
    np.testing.assert_allclose(r.x[:, 0], recurrence(B, 0, r.steps), rtol=0, atol=1e-6)
    assert r.metrics["contact_losses"] == 0


def test_a_reading_is_the_true_value_delay_steps_old_plus_the_seeded_noise():
    sigma, D, seed = 2e-4, 3, 11
    sc = delayed_push(100.0, D, **{"sensor.position_noise": sigma, "sensor.seed": seed})
    r = imptune.simulate(sc)
    S = prepare(sc).n_steps
    noise = np.random.default_rng(seed).standard_normal((S, 9))[:, :3] * sigma
    late = r.x[np.maximum(np.arange(r.steps) - D, 0)]
    np.testing.assert_allclose(r.x_measured - late, noise[: r.steps], rtol=0, atol=1e-15)
    assert np.std(r.x_measured - late) == pytest.approx(sigma, rel=0.1)
    # the controller tracked its reading: the reference is reading + error
    again = imptune.simulate(sc)
    np.testing.assert_array_equal(again.x, r.x)  # one seed, one run


def test_the_force_reading_is_the_contact_force_delayed_plus_noise():
    """The path that force-feedback laws read, recorded on a plan that measures force."""
    sigma, D = 0.5, 4
    sc = delayed_push(50.0, 0, **{"sensor.force_noise": sigma, "sensor.force_delay": D * DT})
    prepared = prepare(sc)
    plan = prepared.plan._replace(sensor=prepared.plan.sensor._replace(reads_force=True))
    rec = Kn.empty_recording(1, prepared.n_steps)
    _, status, steps = Kn.rollout(plan, gains_to_axes(sc.controller.gains)[0], True, rec)
    assert status == Kn.OK
    late = rec.f_contact[np.maximum(np.arange(steps) - D, 0)]
    noise = plan.sensor.noise[:steps, 6:9]
    np.testing.assert_allclose(rec.f_measured[:steps] - late, noise, rtol=0, atol=1e-12)
    # measuring the force changes nothing else for a law that does not read it
    plain = imptune.simulate(sc)
    np.testing.assert_array_equal(rec.x[:steps], plain.x)


def test_kernel_matches_the_reference_with_noise_and_delay():
    paper = imptune.paper_scenario()
    sc = with_values(
        paper,
        {
            **{f"task.segments[{k}].duration": 0.05 for k in range(7)},
            "sensor.position_noise": 1e-4,
            "sensor.velocity_noise": 1e-3,
            "sensor.pose_delay": 0.003,
        },
    )
    gains = [238.84, 171.3, 207.5, 49.62, 36.1, 44.8, 10.66, 5.9, 14.2]  # all different
    res = imptune.simulate(sc, gains)
    steps = 150
    ref = reference_rollout(prepare(sc), gains_to_axes(gains)[0], n_steps=steps)
    np.testing.assert_allclose(res.x_measured[:steps], ref["x_measured"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.q[:steps], ref["q"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(res.tau[:steps], ref["tau"], rtol=0, atol=1e-7)
    # and the noise is felt: the torques differ from the ideal sensor's
    ideal = imptune.simulate(with_values(sc, {"sensor.position_noise": 0.0}), gains)
    assert np.max(np.abs(ideal.tau[:steps] - res.tau[:steps])) > 1e-3


def test_worlds_draw_sensor_noise_and_delay_each_with_its_own_record():
    sc = with_values(
        delayed_push(50.0, 0),
        {
            "uncertainty": {
                "samples": 4,
                "sensor": {
                    "position_noise": {"uniform": [1e-5, 1e-4]},
                    "pose_delay": {"uniform": [0.0, 0.0049]},
                },
            }
        },
    )
    worlds = world_scenarios(sc)
    delays = [w.sensor.pose_delay for w in worlds]
    assert all(0.0 <= d <= 0.005 and abs(d / DT - round(d / DT)) < 1e-9 for d in delays)
    assert all(1e-5 <= w.sensor.position_noise <= 1e-4 for w in worlds)
    assert len({w.sensor.seed for w in worlds}) == 4
    assert [w.sensor.seed for w in world_scenarios(sc)] == [w.sensor.seed for w in worlds]
    objs = imptune.evaluate_worlds(worlds, [[K_CTRL, 50.0, 0.0]], plan_from=sc)
    again = imptune.evaluate_worlds(worlds, [[K_CTRL, 50.0, 0.0]], plan_from=sc)
    np.testing.assert_array_equal(objs, again)


@pytest.mark.parametrize(
    "changes, match",
    [
        (
            {"sensor.pose_delay": 0.0015},
            field("sensor.pose_delay", "0.0015 s", "simulation.dt = 0.001 s", "0.002 s"),
        ),
        ({"sensor.force_delay": -0.001}, field("sensor.force_delay", ">= 0")),
        ({"sensor.position_noise": -1.0}, field("sensor.position_noise", ">= 0")),
        ({"sensor.noise": 1.0}, field("sensor.noise", "unknown")),
    ],
)
def test_bad_sensor_fields_are_named(changes, match):
    with pytest.raises(ScenarioError, match=match):
        delayed_push(50.0, 0, **changes)


def test_the_certificate_says_it_leaves_the_sensor_out():
    sc = with_values(imptune.paper_scenario(), {"sensor.pose_delay": 0.002})
    assert any(
        "ideal sensor" in n
        for n in imptune.stability(
            sc, per_segment=1, stiffness_limit=False, check_steps=False, backend="kernel"
        ).notes
    )


def test_the_mujoco_comparison_refuses_a_sensor_it_cannot_model():
    pytest.importorskip("mujoco")
    from imptune.bridges.mujoco_run import compare
    from imptune.infra.errors import InputError

    with pytest.raises(InputError, match=field("sensor", "MuJoCo", "noise", "delay")):
        compare(with_values(imptune.paper_scenario(), {"sensor.pose_delay": 0.002}))


def test_every_law_but_impedance_samples_the_force_sensor():
    """docs/sensors.md: the laws with force feedback (and variable impedance, which shares
    their kernel and ignores the reading) sample the force sensor; the impedance law not."""
    from imptune import controllers
    from imptune.sim.plan import sensor_data

    base = delayed_push(50.0, 0)
    segments = len(base.task.segments)
    for law in controllers.NAMES:
        entry = controllers.law(law)
        lo, hi = entry.default_bounds(segments)
        sc = with_values(base, {"controller.law": law,
                                "controller.gains": entry.default_gains(segments),
                                "tuning.p_min": lo, "tuning.p_max": hi})  # fmt: skip
        assert sensor_data(sc, 10).reads_force is (law != "impedance"), law
        noisy = with_values(sc, {"sensor.force_noise": 0.5, "sensor.position_noise": 1e-4})
        data = sensor_data(noisy, 10)
        assert data.noisy and data.noise.shape == (10, 9)
        # one standard deviation per column: end point, velocity, force (x, y, z each)
        expected = np.random.default_rng(0).standard_normal((10, 9)) * np.repeat(
            [1e-4, 0.0, 0.5], 3
        )
        np.testing.assert_array_equal(data.noise, expected)
