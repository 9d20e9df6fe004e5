"""The result formats beside results.csv: ``run --format mat`` (MATLAB), ``run --html`` (plotly, offline) and
``run --mcap FILE`` (ROS 2 messages in MCAP). Each file is read back with the tool's own reader and compared
with results.csv, which fmpy's CSV reader reads too; the NED/FRD -> ENU/FLU conversion is checked as maths."""
from __future__ import annotations

import base64
import csv
import json
import math
import re

import numpy as np
import pytest

from auvcosim.orchestrator.auv.exports import flu, pose_enu_flu, quaternion, rotation_ned_frd
from auvcosim.orchestrator.cli import main
from auvcosim.orchestrator.cosim.errors import ConfigurationError
from auvcosim.orchestrator.cosim.formats import matlab_name, require

SCENARIO = """name = "formats"
[controller]
law = "dcal"
[noise]
enabled = true
seed = 4
[run]
duration = 30.0
"""


@pytest.fixture(scope="module")
def run_dir(built_fmus, tmp_path_factory):
    """One run through the CLI writing every format."""
    work = tmp_path_factory.mktemp("formats")
    (work / "formats.toml").write_text(SCENARIO)
    out, bag = work / "out", work / "run.mcap"
    fmu_dir = next(iter(built_fmus.values())).parent
    rc = main(["run", str(work / "formats.toml"), "--out", str(out), "--format", "mat", "--html",
               "--mcap", str(bag), "--fmu-dir", str(fmu_dir)])
    assert rc == 0
    return out, bag


def read_results_csv(path) -> tuple[list, np.ndarray]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array([[float(x) for x in r] for r in rows[1:]])


@pytest.fixture(scope="module")
def table(run_dir):
    names, values = read_results_csv(run_dir[0] / "results.csv")
    assert names[0] == "time" and len(values) == 61
    return {n: values[:, i] for i, n in enumerate(names)}


def test_fmpy_reads_results_csv(run_dir, table):
    from fmpy.util import read_csv

    rows = read_csv(str(run_dir[0] / "results.csv"))
    assert list(rows.dtype.names) == list(table)
    for name, column in table.items():
        assert np.array_equal(rows[name], column), name


def test_mat_holds_every_signal_time_indices_and_scenario(run_dir, table):
    from scipy.io import loadmat

    mat = loadmat(run_dir[0] / "results.mat", squeeze_me=True, struct_as_record=False)
    assert np.array_equal(mat["time"], table["time"])
    names = mat["signal_names"]
    for signal, column in table.items():
        if signal == "time":
            continue
        var = matlab_name(signal)
        assert getattr(names, var) == signal
        assert np.array_equal(mat[var], column), signal          # float64 both: exact
    assert matlab_name("controller.theta_hat[3]") == "controller_theta_hat_3"
    # Fossen's MSS names: eta = [x y psi], nu = [u v r], tau = [X Y N]
    assert np.array_equal(mat["eta"], np.column_stack([table["plant.x"], table["plant.y"], table["plant.psi"]]))
    assert np.array_equal(mat["nu"], np.column_stack([table["plant.u"], table["plant.v"], table["plant.r"]]))
    assert np.array_equal(mat["tau"][:, 2], table["controller.tau_N"])
    assert np.array_equal(mat["t"], table["time"])
    indices = json.loads((run_dir[0] / "indices.json").read_text())["indices"]
    assert {k: float(getattr(mat["indices"], k)) for k in indices} == indices
    sc = mat["scenario"]
    assert sc.name == "formats" and sc.algorithm == "gauss-seidel"
    assert sc.mission.controller.law == "dcal" and bool(sc.mission.sensors.noise_enabled)
    assert sc.mission.duration == 30.0 and sc.mission.waypoints.shape == (6, 2)


def _plotly_traces(html: str) -> list:
    start = html.index("Plotly.newPlot(")
    rest = html[start + len("Plotly.newPlot("):]
    rest = rest[rest.index(",") + 1:].lstrip()                       # past the div id
    traces, _ = json.JSONDecoder().raw_decode(rest)
    return traces


def _array(value) -> np.ndarray:
    if isinstance(value, dict):                                      # plotly >= 6: base64 typed arrays
        return np.frombuffer(base64.b64decode(value["bdata"]), dtype=np.dtype(value["dtype"]))
    return np.asarray(value, dtype=float)


def test_html_is_offline_and_its_traces_are_the_signals(run_dir, table):
    html = (run_dir[0] / "results.html").read_text()
    assert not re.search(r"<script[^>]+src=\"https?://", html), "plotly.js must be embedded (offline)"
    traces = _plotly_traces(html)
    assert [t["name"] for t in traces] == [n for n in table if n != "time"]
    for tr in traces:
        assert np.array_equal(_array(tr["x"]), table["time"])
        assert np.array_equal(_array(tr["y"]), table[tr["name"]]), tr["name"]


def test_mcap_decodes_to_the_run_in_ros_frames(run_dir, table):
    from types import SimpleNamespace

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    by_topic: dict = {}
    with open(run_dir[1], "rb") as fh:
        for schema, channel, message, ros_msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages():
            by_topic.setdefault(channel.topic, []).append(SimpleNamespace(schema=schema, ros_msg=ros_msg,
                                                                          log_time_ns=message.log_time))
    assert set(by_topic) == {"/auv/odometry", "/auv/measured/odometry", "/auv/desired/odometry",
                             "/auv/observer/odometry", "/auv/tau", "/auv/theta_hat"}
    t = table["time"]
    for topic, msgs in by_topic.items():
        assert len(msgs) == len(t), topic
        assert [m.log_time_ns for m in msgs] == [int(round(x * 1e9)) for x in t]          # simulation time
        if topic != "/auv/theta_hat":                                           # stamped messages
            stamps = [m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec for m in msgs]
            assert stamps == [m.log_time_ns for m in msgs], topic
    odo = by_topic["/auv/odometry"]
    assert odo[0].schema.name == "nav_msgs/msg/Odometry"
    pos = np.array([[m.ros_msg.pose.pose.position.x, m.ros_msg.pose.pose.position.y, m.ros_msg.pose.pose.position.z]
                    for m in odo])
    assert np.array_equal(pos[:, 0], table["plant.y"]) and np.array_equal(pos[:, 1], table["plant.x"])   # ENU
    assert not pos[:, 2].any()
    q = np.array([[getattr(m.ros_msg.pose.pose.orientation, c) for c in "xyzw"] for m in odo])
    yaw_enu = 2.0 * np.arctan2(q[:, 2], q[:, 3])
    err = np.angle(np.exp(1j * (yaw_enu - (np.pi / 2 - table["plant.psi"]))))
    assert np.max(np.abs(err)) < 1e-12 and not q[:, :2].any()
    lin = np.array([[m.ros_msg.twist.twist.linear.x, m.ros_msg.twist.twist.linear.y] for m in odo])
    assert np.array_equal(lin[:, 0], table["plant.u"]) and np.array_equal(lin[:, 1], -table["plant.v"])     # FLU
    assert np.array_equal([m.ros_msg.twist.twist.angular.z for m in odo], -table["plant.r"])
    meas = by_topic["/auv/measured/odometry"]
    assert np.array_equal([m.ros_msg.pose.pose.position.x for m in meas], table["sensors.y_m"])
    assert np.array_equal([m.ros_msg.twist.twist.linear.y for m in meas], -table["sensors.v_m"])
    des = by_topic["/auv/desired/odometry"]
    assert all(m.ros_msg.pose.covariance[0] == -1.0 for m in des)           # no desired position
    qd = np.array([[m.ros_msg.pose.pose.orientation.z, m.ros_msg.pose.pose.orientation.w] for m in des])
    err = np.angle(np.exp(1j * (2.0 * np.arctan2(qd[:, 0], qd[:, 1]) - (np.pi / 2 - table["guidance.psi_d"]))))
    assert np.max(np.abs(err)) < 1e-12
    assert np.array_equal([m.ros_msg.twist.twist.linear.x for m in des], table["guidance.u_d"])
    tau = by_topic["/auv/tau"]
    assert tau[0].schema.name == "geometry_msgs/msg/WrenchStamped" and tau[0].ros_msg.header.frame_id == "base_link"
    assert np.array_equal([m.ros_msg.wrench.force.x for m in tau], table["controller.tau_X"])
    assert np.array_equal([m.ros_msg.wrench.force.y for m in tau], -table["controller.tau_Y"])
    assert np.array_equal([m.ros_msg.wrench.torque.z for m in tau], -table["controller.tau_N"])
    theta = np.array([m.ros_msg.data for m in by_topic["/auv/theta_hat"]])
    assert np.array_equal(theta, np.column_stack([table[f"controller.theta_hat[{i}]"] for i in range(1, 9)]))
    obs = by_topic["/auv/observer/odometry"]
    assert np.array_equal([m.ros_msg.pose.pose.position.y for m in obs], table["observer.x_hat"])


_T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
_F = np.diag([1.0, -1.0, -1.0])


def _matrix(q) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_ned_frd_to_enu_flu():
    """A vector v in the body maps to the same physical vector: R_ENU<-FLU (F v_FRD) = T (R_NED<-FRD v_FRD);
    the quaternion is unit, its matrix is that rotation; heading north is ENU yaw pi/2."""
    rng = np.random.default_rng(7)
    for _ in range(200):
        phi, theta, psi = rng.uniform(-math.pi, math.pi), rng.uniform(-1.5, 1.5), rng.uniform(-math.pi, math.pi)
        _, q = pose_enu_flu(1.0, 2.0, 3.0, phi, theta, psi)
        assert math.isclose(sum(c * c for c in q), 1.0, rel_tol=1e-14)
        R = rotation_ned_frd(phi, theta, psi)
        v = rng.normal(size=3)
        assert np.allclose(_matrix(q) @ np.array(flu(*v)), _T @ (R @ v), atol=1e-13)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-14)
    assert pose_enu_flu(10.0, 20.0, 5.0, 0, 0, 0) == ((20.0, 10.0, -5.0), pytest.approx((0, 0, math.sqrt(0.5), math.sqrt(0.5))))
    assert quaternion(np.eye(3)) == (0.0, 0.0, 0.0, 1.0)


def test_an_optional_package_missing_is_bad_input_naming_the_install(monkeypatch):
    from auvcosim.orchestrator.cosim import formats

    monkeypatch.setitem(formats.EXTRAS, "no_such_plotting_package", "pip install 'auv-cosim[html]'")
    with pytest.raises(ConfigurationError, match=r"--html needs .*pip install 'auv-cosim\[html\]'"):
        require("no_such_plotting_package", "--html")


def test_formats_need_an_output_folder(tmp_path, capsys):
    scen = tmp_path / "s.toml"
    scen.write_text(SCENARIO)
    assert main(["run", str(scen), "--format", "mat"]) == 2
    assert "--out" in capsys.readouterr().err


def test_sweep_table_as_mat_beside_its_csv(built_fmus, tmp_path):
    from scipy.io import loadmat

    spec = tmp_path / "seeds.toml"
    spec.write_text('name = "seeds"\nn_seeds = 2\n[noise]\nenabled = true\n[run]\nduration = 5.0\n')
    out = tmp_path / "table.csv"
    fmu_dir = next(iter(built_fmus.values())).parent
    assert main(["sweep", str(spec), "--out", str(out), "--format", "mat", "--serial", "--no-progress",
                 "--fmu-dir", str(fmu_dir)]) == 0
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    mat = loadmat(tmp_path / "table.mat", squeeze_me=True, struct_as_record=False)
    for column in rows[0]:
        var = matlab_name(column)
        assert getattr(mat["column_names"], var) == column
        cells = [r[column] for r in rows]
        if column in ("status", "error"):
            assert ["" if np.size(x) == 0 else str(x) for x in np.atleast_1d(mat[var])] == cells   # '' is 0x0
        else:
            assert np.array_equal(np.atleast_1d(mat[var]), [float(c) for c in cells]), column


def test_compare_as_mat_and_html(built_fmus, tmp_path):
    from scipy.io import loadmat

    fmu_dir = next(iter(built_fmus.values())).parent
    out = tmp_path / "cmp"
    assert main(["compare", "--controller", "pd", "--controller", "dcal_adaptive", "--duration", "10",
                 "--workers", "1", "--out", str(out), "--format", "mat", "--html", "--fmu-dir", str(fmu_dir)]) == 0
    with open(out / "compare.csv", newline="") as fh:
        table = list(csv.reader(fh))
    mat = loadmat(out / "compare.mat", squeeze_me=True, struct_as_record=False)
    header = table[0]
    for row in table[1:]:
        index = row[0].split()[0]
        for label, cell in zip(header[1:], row[1:]):
            assert float(getattr(getattr(mat["indices"], index), label)) == float(cell), (index, label)
    assert list(mat["controllers"]) == ["pd", "dcal_adaptive"]
    pd = mat["signals"].pd
    assert pd.t.shape == (21,) and pd.x.shape == (21,)
    traces = _plotly_traces((out / "compare.html").read_text())
    by_name = {t["name"]: t for t in traces}
    assert np.array_equal(_array(by_name["pd: plant.x"]["y"]), pd.x)
    assert np.array_equal(_array(by_name["dcal_adaptive: plant.x"]["x"]), mat["signals"].dcal_adaptive.t)
