"""imptune.identification.identify on logs made by our own kernel: exact without noise,
honest with it."""

from __future__ import annotations

import json

import numpy as np
import pytest

import imptune
from imptune.cli import main
from imptune.identification.identify import identify, kinematics
from imptune.logs import LogTable, read_log
from imptune.scenario import load_scenario
from imptune.scenario.build import build_robot

from .messages import field

#: the plate the logs are made on: not the paper's, so the fit has to move
TRUE = {
    "plate.stiffness": 3.0e4,
    "plate.damping": 200.0,
    "plate.friction": 0.3,
    "plate.true_offset": 1.0e-3,
}


@pytest.fixture(scope="module")
def run():
    return imptune.simulate(imptune.with_values(imptune.paper_scenario(), TRUE))


def _write_log(path, r, force=None):
    """The documented CSV columns of a kernel run (full precision)."""
    force = r.contact_force if force is None else force
    cols = {"t_s": r.t}
    n = r.q.shape[1]
    cols |= {f"q{j + 1}_rad": r.q[:, j] for j in range(n)}
    cols |= {f"qd{j + 1}_rad_s": r.qd[:, j] for j in range(n)}
    cols |= {f"f{a}_n": force[:, k] for k, a in enumerate("xyz")}
    cols |= {f"{a}_m": r.x[:, k] for k, a in enumerate("xyz")}
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    return path


def _table(r, force, **kwargs):
    wrench = np.zeros((r.t.size, 6))
    wrench[:, :3] = force
    return LogTable(t=r.t, q=r.q, qd=r.qd, wrench=wrench, **kwargs)


def test_vectorised_kinematics_is_the_models(run):
    robot = build_robot(run.scenario.robot)
    p, v = kinematics(robot, run.q, run.qd)
    np.testing.assert_allclose(p, run.x, rtol=0, atol=1e-12)
    for s in (0, 2500, 9000):
        np.testing.assert_allclose(v[s], robot.jacobian(run.q[s]) @ run.qd[s], atol=1e-12)


def test_kernel_log_identified_to_1e6_without_noise(run, tmp_path):
    log = read_log(_write_log(tmp_path / "log.csv", run))
    res = identify(log, imptune.paper_scenario())  # starts from the paper's plate
    for name in ("plate.stiffness", "plate.damping", "plate.friction"):
        assert res.estimate(name).value == pytest.approx(TRUE[name], rel=1e-6), name
    assert res.estimate("plate.offset").value == pytest.approx(1e-3, rel=1e-6)
    for name in ("plate.tilt_x_deg", "plate.tilt_y_deg"):
        assert abs(res.estimate(name).value) < 1e-6
    for axis in "xyz":
        assert abs(res.estimate(f"sensor.bias_f{axis}").value) < 1e-6
    assert res.rank == len(res.estimates) and not res.not_identifiable and not res.no_effect
    plate = res.scenario.plate
    assert plate.stiffness == pytest.approx(3e4, rel=1e-6)
    assert plate.true_offset == pytest.approx(1e-3, rel=1e-6)
    # the first contact is at the start (point 1 is on the plate); the log's own force says so
    assert res.contacts[0]["onset_s"] == 0.0


def test_noisy_log_within_the_reported_uncertainty(run):
    rng = np.random.default_rng(7)
    noisy = run.contact_force + rng.normal(0.0, 0.5, run.contact_force.shape)
    res = identify(_table(run, noisy), imptune.paper_scenario())
    assert res.residual_rms == pytest.approx([0.5, 0.5, 0.5], rel=0.05)
    truth = {**TRUE, "plate.offset": 1e-3, "plate.tilt_x_deg": 0.0, "plate.tilt_y_deg": 0.0}
    for name, value in truth.items():
        if name == "plate.true_offset":
            continue
        e = res.estimate(name)
        assert e.sd > 0
        # 3.5 sd: a wrong covariance (or a biased fit) fails; an honest one passes
        assert abs(e.value - value) < 3.5 * e.sd, (name, e.value, e.sd)
    k = res.estimate("plate.stiffness")
    assert k.sd / k.value < 0.05  # and informative: a few per cent at most


def _filtered(rng, shape, tau=5e-3, dt=1e-3):
    """1 N noise through a first-order filter of time constant ``tau``: AR(1), still 1 N sd."""
    from scipy.signal import lfilter

    phi = np.exp(-dt / tau)
    w = rng.normal(0.0, 1.0, shape)
    c = np.sqrt(1.0 - phi**2)
    # out[k] = phi out[k-1] + c w[k], from out[0] = w[0] (the stationary spread)
    return lfilter([c], [1.0, -phi], w, axis=0, zi=((1.0 - c) * w[0])[None, :])[0]


def test_calibration_of_the_intervals(run):
    """About 95 % of the true values inside the 95 % intervals, white noise or filtered.

    A sensor's own low-pass (5 ms) correlates neighbouring samples: intervals from
    s^2 (J^T J)^-1 are then about three times too narrow; the reported ones, from the
    residuals' AR model, are not.
    """
    rng = np.random.default_rng(11)
    names = ("plate.stiffness", "plate.damping", "plate.friction", "plate.offset")
    truth = np.array([TRUE["plate.stiffness"], TRUE["plate.damping"], TRUE["plate.friction"],
                      1e-3])  # fmt: skip
    trials = 20
    inside = {"white": [], "filtered": [], "filtered, white-noise sd": []}
    for kind in ("white", "filtered"):
        for _ in range(trials):
            shape = run.contact_force.shape
            e = rng.normal(0.0, 1.0, shape) if kind == "white" else _filtered(rng, shape)
            res = identify(_table(run, run.contact_force + e), imptune.paper_scenario())
            order = [x.name for x in res.estimates]
            value = np.array([res.estimate(n).value for n in names])
            sd = np.array([res.estimate(n).sd for n in names])
            inside[kind] += list(np.abs(value - truth) <= 1.96 * sd)
            if kind == "filtered":
                white = np.sqrt([res.white_covariance[order.index(n), order.index(n)]
                                 for n in names])  # fmt: skip
                inside["filtered, white-noise sd"] += list(np.abs(value - truth) <= 1.96 * white)
    share = {k: float(np.mean(v)) for k, v in inside.items()}
    # 80 intervals each (correlated within a trial): the binomial sd alone is 2.4 %
    assert 0.85 <= share["white"] <= 1.0, share
    assert 0.85 <= share["filtered"] <= 1.0, share
    assert share["filtered, white-noise sd"] < 0.7, share  # what the white formula would say
    assert 0.88 <= (share["white"] + share["filtered"]) / 2 <= 0.995, share


def test_filtered_noise_widens_the_intervals_and_says_so(run):
    rng = np.random.default_rng(4)
    res = identify(_table(run, run.contact_force + _filtered(rng, run.contact_force.shape)),
                   imptune.paper_scenario())  # fmt: skip
    k = [e.name for e in res.estimates].index("plate.stiffness")
    ratio = np.sqrt(res.covariance[k, k] / res.white_covariance[k, k])
    # AR(1) of phi = exp(-1/5): the long-run variance is (1 + phi) / (1 - phi) = 10 times
    assert 2.0 < ratio < 4.5, ratio
    assert any("the residuals' correlation in time widen the sd" in n for n in res.notes)
    # white residuals: the two agree and nothing is said
    white = identify(_table(run, run.contact_force + rng.normal(0, 1, run.contact_force.shape)),
                     imptune.paper_scenario())  # fmt: skip
    np.testing.assert_allclose(np.diag(white.covariance)[:9],
                               np.diag(white.white_covariance)[:9], rtol=0.05)  # fmt: skip
    assert not any("widen the sd" in n for n in white.notes)


def test_robots_own_estimate_carries_its_error(run):
    """franka's O_F_ext_hat_K: its bias in contact moves the fit; its stated error covers it."""
    rng = np.random.default_rng(8)
    force = run.contact_force + rng.normal(0.0, 0.5, run.contact_force.shape)
    # the estimate's model error: 1.5 N more along z while pressing, none in free air
    force[:, 2] += 1.5 * (np.linalg.norm(run.contact_force, axis=1) > 0)
    sensor = identify(_table(run, force), imptune.paper_scenario())
    est = identify(_table(run, force, wrench_source="estimate"), imptune.paper_scenario())
    k_s, k_e = sensor.estimate("plate.stiffness"), est.estimate("plate.stiffness")
    assert k_e.value == k_s.value  # the same fit, other uncertainties
    off_s, off_e = sensor.estimate("plate.offset"), est.estimate("plate.offset")
    assert abs(off_s.value - 1e-3) > 3.5 * off_s.sd  # a sensor's intervals miss the truth
    assert abs(off_e.value - 1e-3) < 1.96 * off_e.sd  # the estimate's cover it
    assert off_e.sd > 5 * off_s.sd
    assert any("the robot's own estimate: its stated error is carried" in n for n in est.notes)


def test_a_wrench_pushing_into_the_surface_is_refused(run):
    from imptune.infra.errors import InputError

    with pytest.raises(InputError, match=field("wrench", "into the surface")):
        identify(_table(run, -run.contact_force), imptune.paper_scenario())


def test_mujoco_panda_log_within_a_few_per_cent():
    """The Panda on a plane of 1e4 N/m in MuJoCo (its contact, its integration): 3.5 s."""
    pytest.importorskip("mujoco")
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "identify" / "make_mujoco_log.py"
    spec = importlib.util.spec_from_file_location("make_mujoco_log", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    cases = [c for c in mod.study_cases() if c[:2] == ("panda", "plane")]
    row = mod.study((1e4,), cases)[0]
    assert row["plate.stiffness"]["value"] == pytest.approx(1e4, rel=0.03)
    assert row["plate.damping"]["value"] == pytest.approx(50.0, rel=0.05)
    assert abs(row["surface_error_m"]["mean"]) < 50e-6  # where the arm touched, within 50 um
    assert max(row["residual_rms_n"]) == pytest.approx(0.5, rel=0.05)


def test_hunt_crossley_log_identified(tmp_path):
    truth = {"plate.model": "hunt-crossley", "plate.stiffness": 2e6, "plate.damping": 0.5,
             "plate.exponent": 1.4, "plate.friction": 0.2}  # fmt: skip
    r = imptune.simulate(imptune.with_values(imptune.paper_scenario(), truth))
    res = identify(_table(r, r.contact_force), imptune.paper_scenario(), model="hunt-crossley")
    for name in ("plate.stiffness", "plate.damping", "plate.exponent", "plate.friction"):
        assert res.estimate(name).value == pytest.approx(truth[name], rel=1e-6), name
    assert res.estimate("plate.damping").unit == "s/m"
    assert res.scenario.plate.model == "hunt-crossley"


def test_wrench_in_the_tool_frame_gives_the_same_fit(run):
    robot = build_robot(run.scenario.robot)
    world = identify(_table(run, run.contact_force), imptune.paper_scenario())
    tool = np.array([robot.tip_pose(q)[:3, :3].T @ f for q, f in zip(run.q, run.contact_force)])
    log = _table(run, tool)
    log.wrench_frame = "tool"
    res = identify(log, imptune.paper_scenario())
    for e, w in zip(res.estimates, world.estimates):
        assert e.value == pytest.approx(w.value, rel=1e-6, abs=1e-9), e.name


def test_sensor_delay_is_found(run):
    # the sensor reports 3 ms late: the force at t is what the plate did at t - 3 ms
    late = np.vstack([np.repeat(run.contact_force[:1], 3, axis=0), run.contact_force[:-3]])
    res = identify(_table(run, late), imptune.paper_scenario(), delay=True)
    assert res.estimate("sensor.force_delay").value == pytest.approx(3e-3, rel=1e-3)
    assert res.estimate("plate.stiffness").value == pytest.approx(3e4, rel=1e-3)


def test_constant_depth_names_what_it_cannot_tell_apart():
    """Pressed still at one depth: k and the plane's height are seen only as k * depth."""
    scenario = imptune.paper_scenario()
    robot = build_robot(scenario.robot)
    q0 = np.array(imptune.inverse_kinematics(robot, [0.8, 0.8, 0.2495]))
    S = 2000
    q = np.tile(q0, (S, 1))
    wrench = np.zeros((S, 6))
    wrench[:, 2] = 1e5 * 0.5e-3  # 50 N at 0.5 mm
    log = LogTable(t=np.arange(S) * 1e-3, q=q, qd=np.zeros_like(q), wrench=wrench)
    res = identify(log, scenario)
    together = [set(g) for g in res.not_identifiable]
    assert any({"plate.stiffness", "plate.offset"} <= g for g in together), together
    assert {"plate.damping", "plate.friction"} <= set(res.no_effect)
    for name in ("plate.stiffness", "plate.offset", "plate.damping", "plate.friction"):
        assert res.estimate(name).value is None and res.estimate(name).sd is None
    # not a number in the output either: the scenario keeps its own stiffness
    assert res.scenario.plate.stiffness == scenario.plate.stiffness
    assert any("kept the scenario's value" in n for n in res.notes)


def test_no_contact_identifies_no_surface(run):
    free = run.t > 6.1  # legs 4-8: in the air
    t = run.t[free] - run.t[free][0]
    wrench = np.zeros((t.size, 6))
    wrench[:, 2] = 0.2  # a sensor bias, nothing else
    log = LogTable(t=t, q=run.q[free], qd=run.qd[free], wrench=wrench)
    res = identify(log, imptune.paper_scenario())
    plate = [e for e in res.estimates if e.name.startswith("plate.")]
    assert plate and all(e.value is None for e in plate)
    assert set(res.no_effect) >= {e.name for e in plate} - {n for g in res.not_identifiable
                                                            for n in g}  # fmt: skip
    assert res.estimate("sensor.bias_fz").value == pytest.approx(0.2, rel=1e-9)
    assert any("no contact" in n for n in res.notes)


def test_identified_scenario_carries_the_uncertainty(run, tmp_path):
    rng = np.random.default_rng(3)
    noisy = run.contact_force + rng.normal(0.0, 0.5, run.contact_force.shape)
    res = identify(_table(run, noisy), imptune.paper_scenario())
    res.save(tmp_path, figures=False)
    back = load_scenario(tmp_path / "identified.toml")
    assert back.plate.stiffness == pytest.approx(res.estimate("plate.stiffness").value)
    laws = dict(back.uncertainty.parameters)
    k = res.estimate("plate.stiffness")
    lo, hi = laws["plate.stiffness"].uniform
    assert (hi - lo) / np.sqrt(12.0) == pytest.approx(k.sd, rel=1e-9)  # the sd of the law
    assert laws["plate.offset"].normal == pytest.approx([0.0, res.estimate("plate.offset").sd])
    saved = json.loads((tmp_path / "identify.json").read_text())
    assert saved["estimates"][3]["name"] == "plate.stiffness"
    assert "not identifiable" not in (tmp_path / "identify.md").read_text()


def test_cli_identify_then_replay(run, tmp_path, capsys):
    log = _write_log(tmp_path / "log.csv", run)
    assert main(["identify", "--log", str(log), "--out", str(tmp_path / "id")]) == 0
    out = capsys.readouterr().out
    assert "plate.stiffness" in out and "identified in" in out
    fitted = tmp_path / "id" / "identified.toml"
    assert fitted.is_file() and (tmp_path / "id" / "identify_force.png").is_file()
    code = main(["replay", "--log", str(log), "--scenario", str(fitted), "--out",
                 str(tmp_path / "rp")])  # fmt: skip
    assert code == 0
    summary = json.loads((tmp_path / "rp" / "replay.json").read_text())
    # the identified scenario reproduces the log it came from
    assert summary["rms_normal_force_error_n"] < 1e-3
    assert summary["rms_path_error_m"] < 1e-6
    assert (tmp_path / "rp" / "replay_path.png").is_file()
    # the paper's plate does not: replay shows the difference
    assert main(["replay", "--log", str(log), "--out", str(tmp_path / "rp2")]) == 0
    paper = json.loads((tmp_path / "rp2" / "replay.json").read_text())
    assert paper["rms_normal_force_error_n"] > 1.0


def test_cli_names_the_bad_flag(tmp_path, capsys):
    assert main(["identify", "--log", str(tmp_path / "none.csv"), "--out", str(tmp_path)]) == 2
    assert "error: --log:" in capsys.readouterr().err


def test_shipped_mujoco_example_within_a_few_per_cent_of_its_truth():
    """A log MuJoCo made (its own contact and integration), identified on our model."""
    import tomllib
    from pathlib import Path

    here = Path(__file__).resolve().parents[1] / "examples" / "identify"
    truth = tomllib.loads((here / "paper-mujoco-truth.toml").read_text())["plate"]
    res = identify(read_log(here / "paper-mujoco.csv"), imptune.paper_scenario())
    assert res.estimate("plate.stiffness").value == pytest.approx(truth["stiffness"], rel=0.02)
    assert res.estimate("plate.damping").value == pytest.approx(truth["damping"], rel=0.02)
    assert res.estimate("plate.offset").value == pytest.approx(truth["true_offset"], rel=0.02)
    assert abs(res.estimate("plate.friction").value) < 0.01
    assert res.residual_rms == pytest.approx([0.5, 0.5, 0.5], rel=0.05)  # the noise it was given


def test_cli_identify_from_a_ros2_bag(run, tmp_path):
    """joint states at 1 kHz and the wrench at 500 Hz in a bag, read through the mapping."""
    pytest.importorskip("rosbags")
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    V = T["geometry_msgs/msg/Vector3"]

    def header(t):
        ns = round((50.0 + t) * 1e9)
        return Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id="world")

    msgs = []
    for k, t in enumerate(run.t):
        js = T["sensor_msgs/msg/JointState"](header=header(t), name=["a", "b", "c"],
                                             position=run.q[k], velocity=run.qd[k],
                                             effort=np.zeros(0))  # fmt: skip
        msgs.append((t, "/joint_states", "sensor_msgs/msg/JointState", js))
        if k % 2 == 0:
            f = run.contact_force[k]
            w = T["geometry_msgs/msg/Wrench"](force=V(x=f[0], y=f[1], z=f[2]),
                                              torque=V(x=0.0, y=0.0, z=0.0))  # fmt: skip
            ws = T["geometry_msgs/msg/WrenchStamped"](header=header(t), wrench=w)
            msgs.append((t, "/wrench", "geometry_msgs/msg/WrenchStamped", ws))
    with Writer(tmp_path / "bag", version=9) as writer:
        conns = {}
        for t, topic, msgtype, msg in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], round((50.0 + t) * 1e9), ts.serialize_cdr(msg, msgtype))
    mapping = tmp_path / "map.toml"
    mapping.write_text('[topics]\njoint_states = "/joint_states"\nwrench = "/wrench"\n'
                       '[frames]\nwrench = "world"\n')  # fmt: skip
    out = tmp_path / "id"
    args = ["identify", "--log", str(tmp_path / "bag"), "--mapping", str(mapping), "--out"]
    assert main([*args, str(out)]) == 0
    got = {e["name"]: e["value"] for e in json.loads((out / "identify.json").read_text())[
        "estimates"]}  # fmt: skip
    # the 500 Hz wrench is interpolated between its samples: close, not exact
    assert got["plate.stiffness"] == pytest.approx(3e4, rel=1e-2)
    assert got["plate.offset"] == pytest.approx(1e-3, rel=1e-2)


def test_the_wrong_contact_law_is_said():
    """A Hunt-Crossley plate fitted as Kelvin-Voigt: the residuals in contact give it away."""
    truth = {"plate.model": "hunt-crossley", "plate.stiffness": 2e6, "plate.damping": 0.5,
             "plate.exponent": 1.4}  # fmt: skip
    r = imptune.simulate(imptune.with_values(imptune.paper_scenario(), truth))
    noisy = r.contact_force + np.random.default_rng(0).normal(0.0, 0.2, r.contact_force.shape)
    wrong = identify(_table(r, noisy), imptune.paper_scenario(), model="kelvin-voigt")
    assert any("the contact law does not fit this log" in n for n in wrong.notes)
    right = identify(_table(r, noisy), imptune.paper_scenario(), model="hunt-crossley")
    assert not any("does not fit" in n for n in right.notes)


def test_payload_from_the_logged_torques(tmp_path):
    """The arm's side: a 2 kg payload the scenario does not know, from tau1_nm ... columns."""
    r = imptune.simulate(
        imptune.with_values(imptune.paper_scenario(), {**TRUE, "robot.payload_mass": 2.0})
    )
    path = _write_log(tmp_path / "log.csv", r)
    cols = np.loadtxt(path, delimiter=",", skiprows=1)
    header = path.read_text().splitlines()[0]
    tau = ",".join(f"tau{j + 1}_nm" for j in range(3))
    np.savetxt(path, np.column_stack([cols, r.tau]), delimiter=",", header=f"{header},{tau}",
               comments="", fmt="%.17g")  # fmt: skip
    res = identify(read_log(path), imptune.paper_scenario())
    assert res.estimate("robot.payload_mass").value == pytest.approx(2.0, rel=1e-6)
    for j in (1, 2, 3):  # the simulated arm has no joint friction
        assert abs(res.estimate(f"joint{j}.damping").value) < 1e-6
        assert abs(res.estimate(f"joint{j}.coulomb").value) < 1e-6
    assert res.scenario.robot.payload_mass == pytest.approx(2.0, rel=1e-6)
    # and with torque noise, within the reported uncertainty
    noisy = r.tau + np.random.default_rng(5).normal(0.0, 0.2, r.tau.shape)
    wrench = np.zeros((r.t.size, 6))
    wrench[:, :3] = r.contact_force
    log = LogTable(t=r.t, q=r.q, qd=r.qd, wrench=wrench, tau=noisy)
    m = identify(log, imptune.paper_scenario()).estimate("robot.payload_mass")
    assert abs(m.value - 2.0) < 3.5 * m.sd and m.sd < 0.01


def test_replay_overlays_the_logged_torques(run, tmp_path):
    """imptune's own run CSV (with tau1_nm ...) replayed on its scenario: no error anywhere."""
    from imptune.identification.replay import replay

    log = read_log(run.to_csv(tmp_path / "run.csv"))
    assert log.tau is not None
    result = replay(log, run.scenario)
    assert max(result.rms_torque_nm) < 1e-5  # the CSV's 9 digits
    assert result.rms_force_n < 1e-5
    written = result.save(tmp_path / "replay")
    assert (tmp_path / "replay" / "replay_torque.png") in written
    # another plate: the torques show it too (the arm pushes against a different contact)
    other = replay(log, imptune.paper_scenario())
    assert max(other.rms_torque_nm) > 1.0


def test_sphere_log_identified():
    """The dome example's sphere: radius (offset), centre, law and friction from its log."""
    from pathlib import Path

    base = load_scenario(Path(__file__).resolve().parents[1] / "examples" / "polishing-dome.toml")
    truth = {"plate.stiffness": 2e4, "plate.damping": 300.0, "plate.friction": 0.25,
             "plate.true_offset": 1e-3}  # fmt: skip
    r = imptune.simulate(imptune.with_values(base, truth))
    res = identify(_table(r, r.contact_force), base)
    for name in ("plate.stiffness", "plate.damping", "plate.friction"):
        assert res.estimate(name).value == pytest.approx(truth[name], rel=1e-6), name
    assert res.estimate("plate.offset").value == pytest.approx(1e-3, rel=1e-6)
    for axis in "xyz":
        assert abs(res.estimate(f"plate.center_{axis}").value) < 1e-9
    assert res.scenario.plate.true_offset == pytest.approx(1e-3, rel=1e-6)
    noisy = r.contact_force + np.random.default_rng(2).normal(0.0, 0.5, r.contact_force.shape)
    res = identify(_table(r, noisy), base)
    for name in ("plate.stiffness", "plate.damping", "plate.friction"):
        e = res.estimate(name)
        assert abs(e.value - truth[name]) < 3.5 * e.sd, name


def test_cli_identify_an_estimate_with_its_stated_error(run, tmp_path, capsys):
    log = _write_log(tmp_path / "log.csv", run)
    out = tmp_path / "id"
    args = ["identify", "--log", str(log), "--out", str(out), "--no-figures"]
    assert main([*args, "--wrench-source", "estimate", "--wrench-noise", "0.5",
                 "--wrench-bias", "1,1,3"]) == 0  # fmt: skip
    notes = json.loads((out / "identify.json").read_text())["notes"]
    assert any("a noise floor of 0.5/0.5/0.5 N and a bias in contact of 1/1/3 N" in n
               for n in notes), notes  # fmt: skip
    capsys.readouterr()
    assert main([*args, "--wrench-noise", "a,b"]) == 2
    assert "error: --wrench-noise: expected 'x,y,z' or one number" in capsys.readouterr().err
    assert main([*args, "--wrench-bias", "1,2"]) == 2
    assert "--wrench-bias" in capsys.readouterr().err
