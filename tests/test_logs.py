"""imptune.logs: CSV and ROS bags into one time-aligned table, and every bad input named."""

from __future__ import annotations

import numpy as np
import pytest

from imptune.infra.errors import InputError
from imptune.logs import read_log

from .messages import field

RATE = 500.0


def _signals(S=400, n=3):
    t = np.arange(S) / RATE
    q = np.column_stack([0.1 * np.sin(t * (j + 1)) + 0.2 * j for j in range(n)])
    qd = np.column_stack([0.1 * (j + 1) * np.cos(t * (j + 1)) for j in range(n)])
    f = np.column_stack([np.sin(t), np.cos(t), 40.0 + t])
    x = np.column_stack([0.5 + 0.01 * t, 0.2 * np.ones(S), 0.25 - 0.001 * t])
    return t, q, qd, f, x


def _write_csv(path, cols: dict[str, np.ndarray]):
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    return path


def _columns(t, q, qd, f, x, length="m"):
    cols = {"t_s": t}
    cols |= {f"q{j + 1}_rad": q[:, j] for j in range(q.shape[1])}
    cols |= {f"qd{j + 1}_rad_s": qd[:, j] for j in range(q.shape[1])}
    cols |= {f"f{a}_n": f[:, k] for k, a in enumerate("xyz")}
    scale = 1000.0 if length == "mm" else 1.0
    cols |= {f"{a}_{length}": x[:, k] * scale for k, a in enumerate("xyz")}
    return cols


def test_csv_reads_the_documented_columns(tmp_path):
    t, q, qd, f, x = _signals()
    log = read_log(_write_csv(tmp_path / "a.csv", _columns(t, q, qd, f, x)))
    np.testing.assert_array_equal(log.t, t)
    np.testing.assert_array_equal(log.q, q)
    np.testing.assert_array_equal(log.qd, qd)
    np.testing.assert_array_equal(log.wrench[:, :3], f)
    np.testing.assert_array_equal(log.wrench[:, 3:], 0.0)
    np.testing.assert_array_equal(log.x, x)
    assert log.x_desired is None and log.n_joints == 3
    assert any("moments taken as 0" in n for n in log.notes)


def test_csv_in_millimetres_is_converted_and_said(tmp_path):
    t, q, qd, f, x = _signals()
    log = read_log(_write_csv(tmp_path / "a.csv", _columns(t, q, qd, f, x, "mm")))
    np.testing.assert_allclose(log.x, x, rtol=1e-15)
    assert any("x_mm: converted from mm" in n for n in log.notes)


def test_csv_millimetres_without_saying_is_an_error_naming_the_column(tmp_path):
    t, q, qd, f, x = _signals()
    cols = _columns(t, q, qd, f, x)
    cols["x_m"] = x[:, 0] * 1000.0
    path = _write_csv(tmp_path / "a.csv", cols)
    with pytest.raises(InputError, match=field("x_m", "5", "millimetres")):
        read_log(path)
    # stated, it is read
    log = read_log(path, units={"x": "mm"})
    np.testing.assert_allclose(log.x[:, 0], x[:, 0], rtol=1e-15)


def test_csv_without_time_at_a_stated_rate(tmp_path):
    t, q, qd, f, x = _signals()
    cols = _columns(t, q, qd, f, x)
    del cols["t_s"]
    path = _write_csv(tmp_path / "a.csv", cols)
    with pytest.raises(InputError, match=field("t_s", "time column", "rate")):
        read_log(path)
    log = read_log(path, rate=20.0)
    np.testing.assert_allclose(log.t, np.arange(t.size) / 20.0)
    assert any("stated rate 20 Hz" in n for n in log.notes)


def test_csv_time_in_ms_and_offset_start(tmp_path):
    t, q, qd, f, x = _signals()
    cols = _columns(t, q, qd, f, x)
    del cols["t_s"]
    cols = {"t_ms": (t + 12.5) * 1000.0} | cols
    log = read_log(_write_csv(tmp_path / "a.csv", cols))
    np.testing.assert_allclose(log.t, t, atol=1e-12)
    assert any("t_ms converted" in n for n in log.notes)
    assert any("shifted to 0" in n for n in log.notes)


def test_csv_missing_columns_are_named(tmp_path):
    t, q, qd, f, x = _signals()
    for drop, named in (("fz_n", "fz_n"), ("q1_rad", "q1_rad"), ("qd2_rad_s", "qd2_rad_s"),
                        ("y_m", "y_m")):  # fmt: skip
        cols = _columns(t, q, qd, f, x)
        del cols[drop]
        with pytest.raises(InputError, match=field(named, "missing")):
            read_log(_write_csv(tmp_path / f"{drop}.csv", cols))


def test_csv_without_velocities_differentiates_and_says_so(tmp_path):
    t, q, qd, f, x = _signals(S=2000)
    cols = {k: v for k, v in _columns(t, q, qd, f, x).items() if not k.startswith("qd")}
    log = read_log(_write_csv(tmp_path / "a.csv", cols))
    np.testing.assert_allclose(log.qd[1:-1], qd[1:-1], atol=1e-5)
    assert any("central difference" in n for n in log.notes)


def test_csv_non_monotonic_time_names_the_row(tmp_path):
    t, q, qd, f, x = _signals()
    t = t.copy()
    t[100] = t[98]
    with pytest.raises(InputError, match=field("t_s", "increasing", "100")):
        read_log(_write_csv(tmp_path / "a.csv", _columns(t, q, qd, f, x)))


def test_csv_nan_runs_short_filled_long_refused(tmp_path):
    t, q, qd, f, x = _signals()
    f = f.copy()
    f[50:53, 2] = np.nan
    log = read_log(_write_csv(tmp_path / "a.csv", _columns(t, q, qd, f, x)))
    np.testing.assert_allclose(log.wrench[50:53, 2], 40.0 + t[50:53], atol=1e-6)
    assert any("fz_n: 3 NaN values" in n for n in log.notes)
    f[200:260, 0] = np.nan
    with pytest.raises(InputError, match=field("fx_n", "60", "NaN", "200-259")):
        read_log(_write_csv(tmp_path / "b.csv", _columns(t, q, qd, f, x)))


def test_csv_mapping_of_own_names_and_imptune_run_columns(tmp_path):
    t, q, qd, f, x = _signals()
    cols = _columns(t, q, qd, f, x)
    cols["time"] = cols.pop("t_s")
    cols["fx_plate_n"] = cols.pop("fx_n")
    log = read_log(_write_csv(tmp_path / "a.csv", cols), columns={"t_s": "time"})
    np.testing.assert_array_equal(log.wrench[:, 0], f[:, 0])
    with pytest.raises(InputError, match=field("columns", "t_s", "'clock'")):
        read_log(tmp_path / "a.csv", columns={"t_s": "clock"})


def test_unknown_file_type_is_refused(tmp_path):
    (tmp_path / "a.txt").write_text("t_s\n0\n")
    with pytest.raises(InputError, match=field("log", "a.txt", "unknown")):
        read_log(tmp_path / "a.txt")


# -- bags -------------------------------------------------------------------------------
def _messages(ts, t_js, t_w, q, qd, f, wrench_clock=0.0, ros1=False):
    """(topic, msgtype, receive ns, message) of a joint-state and a wrench stream."""
    T = ts.types
    pre = "msg/"
    Header = T[f"std_msgs/{pre}Header"]
    Time = T["builtin_interfaces/msg/Time"]

    def header(t, frame):
        sec = int(np.floor(t))
        kw = {"seq": 0} if ros1 else {}
        return Header(stamp=Time(sec=sec, nanosec=round((t - sec) * 1e9)), frame_id=frame,
                      **kw)  # fmt: skip

    out = []
    for k, t in enumerate(t_js):
        msg = T[f"sensor_msgs/{pre}JointState"](
            header=header(t, ""), name=["j1", "j2", "j3"], position=q[k], velocity=qd[k],
            effort=np.zeros(0))  # fmt: skip
        out.append(("/joint_states", f"sensor_msgs/{pre}JointState", t, msg))
    V = T[f"geometry_msgs/{pre}Vector3"]
    for k, t in enumerate(t_w):
        w = T[f"geometry_msgs/{pre}Wrench"](force=V(x=f[k, 0], y=f[k, 1], z=f[k, 2]),
                                            torque=V(x=0.0, y=0.0, z=0.0))  # fmt: skip
        msg = T[f"geometry_msgs/{pre}WrenchStamped"](header=header(t + wrench_clock, "tool0"),
                                                     wrench=w)  # fmt: skip
        out.append(("/ft/wrench", f"geometry_msgs/{pre}WrenchStamped", t, msg))
    out.sort(key=lambda m: m[2])
    return out


def _streams(S=600):
    t_js = 100.0 + np.arange(S) / 1000.0  # joint states at 1 kHz
    t_w = 100.0 + np.arange(S // 2) / 500.0  # wrench at 500 Hz
    q = np.column_stack([np.sin(t_js), np.cos(t_js), t_js - 100.0])
    qd = np.column_stack([np.cos(t_js), -np.sin(t_js), np.ones(S)])
    f = np.column_stack([np.zeros(t_w.size), np.zeros(t_w.size), 10.0 * (t_w - 100.0)])
    return t_js, t_w, q, qd, f


MAPPING = {
    "topics": {"joint_states": "/joint_states", "wrench": "/ft/wrench"},
    "frames": {"wrench": "tool", "tool": "tool0"},
}


def _write_ros2(path, msgs, ts, storage="sqlite3"):
    from rosbags.rosbag2 import StoragePlugin, Writer

    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        conns = {}
        for topic, msgtype, t, msg in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], round(t * 1e9), ts.serialize_cdr(msg, msgtype))


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_two_rates_onto_one_time_base(tmp_path, storage):
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t_js, t_w, q, qd, f = _streams()
    _write_ros2(tmp_path / "bag", _messages(ts, t_js, t_w, q, qd, f), ts, storage)
    log = read_log(tmp_path / "bag", MAPPING)
    assert log.wrench_frame == "tool" and log.rate == pytest.approx(1000.0)
    # the overlap: the wrench's last stamp ends it
    assert log.t[-1] == pytest.approx(t_w[-1] - 100.0, abs=1e-9)
    np.testing.assert_allclose(log.q, q[: log.samples], atol=1e-9)
    np.testing.assert_allclose(log.wrench[:, 2], 10.0 * log.t, atol=1e-6)  # linear: exact
    assert any("resampled onto one time base of 1000 Hz" in n for n in log.notes)


def test_ros2_bag_clock_offset_is_corrected_and_said(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t_js, t_w, q, qd, f = _streams()
    # the sensor's clock runs 50 ms ahead of the robot's: its stamps say t + 0.05
    _write_ros2(tmp_path / "bag", _messages(ts, t_js, t_w, q, qd, f, wrench_clock=0.05), ts)
    log = read_log(tmp_path / "bag", MAPPING)
    np.testing.assert_allclose(log.wrench[:, 2], 10.0 * log.t, atol=1e-6)
    assert any("header clock -0.05 s apart" in n for n in log.notes)


def test_ros1_bag(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    t_js, t_w, q, qd, f = _streams()
    msgs = _messages(ts, t_js, t_w, q, qd, f, ros1=True)
    with Writer(tmp_path / "a.bag") as writer:
        conns = {}
        for topic, msgtype, t, msg in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], round(t * 1e9), ts.serialize_ros1(msg, msgtype))
    log = read_log(tmp_path / "a.bag", MAPPING)
    np.testing.assert_allclose(log.qd, qd[: log.samples], atol=1e-9)
    np.testing.assert_allclose(log.wrench[:, 2], 10.0 * log.t, atol=1e-6)


def test_bag_mapping_errors_name_the_key(tmp_path):
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    t_js, t_w, q, qd, f = _streams(S=20)
    _write_ros2(tmp_path / "bag", _messages(ts, t_js, t_w, q, qd, f), ts)
    bad = {"topics": {"joint_states": "/joint_states", "wrench": "/wrench"}}
    with pytest.raises(InputError, match=field("mapping.topics.wrench", "'/wrench'")):
        read_log(tmp_path / "bag", bad)
    with pytest.raises(InputError, match=field("mapping.topics.wrench", "missing")):
        read_log(tmp_path / "bag", {"topics": {"joint_states": "/joint_states"}})
    with pytest.raises(InputError, match=field("mapping.frames.colour", "unknown")):
        read_log(tmp_path / "bag", {**MAPPING, "frames": {"colour": "red"}})
    wrong_tool = {**MAPPING, "frames": {"wrench": "tool", "tool": "flange"}}
    with pytest.raises(InputError, match=field("mapping.frames.tool", "'tool0'", "'flange'")):
        read_log(tmp_path / "bag", wrong_tool)
    with pytest.raises(InputError, match=field("mapping", "joint_states", "wrench")):
        read_log(tmp_path / "bag")


def test_bag_without_rosbags_says_how_to_install(tmp_path, monkeypatch):
    import sys

    (tmp_path / "a.bag").write_bytes(b"")
    monkeypatch.setitem(sys.modules, "rosbags", None)  # as if not installed
    monkeypatch.setitem(sys.modules, "rosbags.highlevel", None)
    with pytest.raises(InputError, match=field("log", "rosbags", "imptune[logs]")):
        read_log(tmp_path / "a.bag", MAPPING)


# -- the robot's own wrench estimate (franka's O_F_ext_hat_K) ----------------------------
FRANKA_STATE = """std_msgs/Header header
float64[7] q
float64[6] O_F_ext_hat_K
float64[6] K_F_ext_hat_K
"""


def test_csv_with_frankas_estimate_columns(tmp_path):
    """libfranka's names for the estimate: an estimate in the base frame, its error stated."""
    from imptune.logs.table import ESTIMATE_BIAS_N, ESTIMATE_NOISE_N

    t, q, qd, f, x = _signals()
    cols = {k: v for k, v in _columns(t, q, qd, f, x).items() if not k.startswith("f")}
    cols |= {f"O_F_ext_hat_K[{i}]": (f[:, i] if i < 3 else np.zeros(t.size)) for i in range(6)}
    log = read_log(_write_csv(tmp_path / "franka.csv", cols))
    assert log.wrench_source == "estimate" and log.wrench_frame == "world"
    np.testing.assert_allclose(log.wrench[:, :3], f)
    assert log.wrench_noise == ESTIMATE_NOISE_N and log.wrench_bias == ESTIMATE_BIAS_N
    assert any("franka's estimate O_F_ext_hat_K" in n for n in log.notes)
    # stated figures replace the defaults; a frame other than the estimate's is refused
    log = read_log(tmp_path / "franka.csv", wrench_noise=0.3, wrench_bias=[1.0, 1.0, 4.0])
    assert log.wrench_noise == (0.3, 0.3, 0.3) and log.wrench_bias == (1.0, 1.0, 4.0)
    with pytest.raises(
        InputError, match=field("wrench_frame", "'tool'", "O_F_ext_hat_K", "world")
    ):
        read_log(tmp_path / "franka.csv", wrench_frame="tool")
    with pytest.raises(InputError, match=field("wrench_noise", "3", ">= 0", "[-1.0, 0.0, 0.0]")):
        read_log(tmp_path / "franka.csv", wrench_noise=[-1.0, 0.0, 0.0])
    with pytest.raises(InputError, match=field("wrench_bias", "3", "[1.0, 2.0]")):
        read_log(tmp_path / "franka.csv", wrench_bias=[1.0, 2.0])
    # K_F_ext_hat_K is in the stiffness frame, taken for the tool's
    kcols = {k.replace("O_F", "K_F"): v for k, v in cols.items()}
    assert read_log(_write_csv(tmp_path / "k.csv", kcols)).wrench_frame == "tool"


def test_csv_wrench_sign_flips_and_is_said(tmp_path):
    t, q, qd, f, x = _signals()
    path = _write_csv(tmp_path / "log.csv", _columns(t, q, qd, f, x))
    log = read_log(path, wrench_sign=-1)
    np.testing.assert_allclose(log.wrench[:, :3], -f)
    assert any("sign flipped" in n for n in log.notes)
    with pytest.raises(InputError, match=field("wrench_sign", "1", "-1", "2")):
        read_log(path, wrench_sign=2)


def _franka_bag(path, S=400):
    """A ROS 1 bag: joint states and franka_msgs/FrankaState (its estimate) at 1 kHz."""
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(get_types_from_msg(FRANKA_STATE, "franka_msgs/msg/FrankaState"))
    t_js, _t_w, q, qd, _f = _streams(S)
    msgs = [m for m in _messages(ts, t_js, t_js[:2], q, qd, np.zeros((2, 3)), ros1=True)
            if m[0] == "/joint_states"]  # fmt: skip
    T = ts.types
    Header, Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
    for k, t in enumerate(t_js):
        sec = int(np.floor(t))
        h = Header(seq=k, stamp=Time(sec=sec, nanosec=round((t - sec) * 1e9)), frame_id="")
        est = np.array([1.0, 2.0, 10.0 * (t - 100.0), 0.0, 0.0, 0.0])
        msg = T["franka_msgs/msg/FrankaState"](header=h, q=np.zeros(7), O_F_ext_hat_K=est,
                                               K_F_ext_hat_K=-est)  # fmt: skip
        msgs.append(("/franka_state_controller/franka_states", "franka_msgs/msg/FrankaState",
                     t, msg))  # fmt: skip
    msgs.sort(key=lambda m: m[2])
    with Writer(path) as writer:
        conns = {}
        for topic, msgtype, t, msg in msgs:
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=ts)
            writer.write(conns[topic], round(t * 1e9), ts.serialize_ros1(msg, msgtype))
    return path


FRANKA_MAPPING = {
    "topics": {"joint_states": "/joint_states",
               "wrench": "/franka_state_controller/franka_states"},
    "wrench": {"field": "O_F_ext_hat_K"},
}  # fmt: skip


def test_bag_with_frankas_state_reads_its_estimate(tmp_path):
    """franka_ros's FrankaState: the mapping names the field; an estimate, world frame."""
    pytest.importorskip("rosbags")
    from imptune.logs.table import ESTIMATE_NOISE_N

    bag = _franka_bag(tmp_path / "franka.bag")
    log = read_log(bag, FRANKA_MAPPING)
    assert log.wrench_source == "estimate" and log.wrench_frame == "world"
    assert log.wrench_noise == ESTIMATE_NOISE_N
    np.testing.assert_allclose(log.wrench[:, 0], 1.0)
    np.testing.assert_allclose(log.wrench[:, 2], 10.0 * log.t, atol=1e-6)
    assert any("the field O_F_ext_hat_K" in n for n in log.notes)
    stated = {**FRANKA_MAPPING, "wrench": {"field": "O_F_ext_hat_K", "noise_n": [0.5, 0.5, 0.8],
                                           "bias_n": 1.5}}  # fmt: skip
    log = read_log(bag, stated)
    assert log.wrench_noise == (0.5, 0.5, 0.8) and log.wrench_bias == (1.5, 1.5, 1.5)
    k = read_log(bag, {**FRANKA_MAPPING, "wrench": {"field": "K_F_ext_hat_K"}})
    assert k.wrench_frame == "tool"
    np.testing.assert_allclose(k.wrench[:, 0], -1.0)


def test_bag_estimate_errors_name_the_key(tmp_path):
    pytest.importorskip("rosbags")
    bag = _franka_bag(tmp_path / "franka.bag", S=40)
    no_field = field(
        "mapping.wrench.field", "FrankaState", "'O_F_ext'", "header, q, O_F_ext_hat_K"
    )
    with pytest.raises(InputError, match=no_field):
        read_log(bag, {**FRANKA_MAPPING, "wrench": {"field": "O_F_ext"}})
    with pytest.raises(InputError, match=field("mapping.wrench.field", "q", "Wrench", "6")):
        read_log(bag, {**FRANKA_MAPPING, "wrench": {"field": "q"}})
    tool = field("mapping.frames.wrench", "'tool'", "O_F_ext_hat_K", "world")
    with pytest.raises(InputError, match=tool):
        read_log(bag, {**FRANKA_MAPPING, "frames": {"wrench": "tool"}})
    with pytest.raises(InputError, match=field("mapping.wrench.noise_n", "finite", "nan")):
        read_log(
            bag,
            {
                **FRANKA_MAPPING,
                "wrench": {"field": "O_F_ext_hat_K", "noise_n": [1.0, float("nan"), 1.0]},
            },
        )
    with pytest.raises(InputError, match=field("mapping.wrench.bias_n", "3", "'big'")):
        read_log(bag, {**FRANKA_MAPPING, "wrench": {"field": "O_F_ext_hat_K",
                                                    "bias_n": "big"}})  # fmt: skip
