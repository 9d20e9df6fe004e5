"""A run of the AUV system for MATLAB users (MSS names) and ROS 2 tools (MCAP).

**MATLAB** (:func:`mat_extra`, added to :func:`..cosim.formats.write_mat`'s variables): beside ``time`` and one
variable per signal, the names of Fossen's Marine Systems Simulator: ``t`` (n x 1), ``eta`` (n x 3:
x, y [m], psi [rad], NED), ``nu`` (n x 3: u, v [m/s], r [rad/s], body), ``tau`` (n x 3: X, Y [N], N [N m]),
``eta_d``/``nu_d`` (psi_d; u_d, v_d, r_d), ``theta_hat`` (n x 8) when recorded; ``indices`` (a struct
J_uv, J_r, J_psi, J_tau) and ``scenario`` (a struct: name, description, algorithm and the mission's
configuration, field by field).

**ROS 2** (:func:`write_mcap`): the run as ROS 2 messages (CDR) in an MCAP file, message time = simulation
time (``log_time`` = ``publish_time`` = t in ns, ``header.stamp`` = t). Frames follow REP 103/105: the
world frame ``map`` is ENU, the body frame ``base_link`` is FLU. From the project's NED world and FRD body:

    p_ENU = (y, x, -z),   R_ENU<-FLU = T R_NED<-FRD(phi, theta, psi) F,
    T = [[0, 1, 0], [1, 0, 0], [0, 0, -1]],   F = diag(1, -1, -1),
    body vectors v_FLU = F v_FRD: (u, -v, -w), (p, -q, -r), forces (X, -Y, -Z), moments (K, -M, -N)

(so a heading psi from north, clockwise, is the ENU yaw pi/2 - psi about z-up). Topics:

=========================  ==========================  ===============================================
``/auv/odometry``          nav_msgs/Odometry           true pose and body velocity (plant)
``/auv/measured/odometry`` nav_msgs/Odometry           the measurements (sensors *_m)
``/auv/desired/odometry``  nav_msgs/Odometry           the desired heading and velocities (guidance);
                                                       no desired position: pose covariance[0] = -1
``/auv/observer/odometry`` nav_msgs/Odometry           the observer's x^, y^, u^, v^ (when recorded)
``/auv/tau``               geometry_msgs/WrenchStamped the commanded forces and moment (controller)
``/auv/theta_hat``         std_msgs/Float64MultiArray  the parameter estimates theta^ (controller)
=========================  ==========================  ===============================================

Odometry twists are in the child frame ``base_link`` (ROS's convention for nav_msgs/Odometry). A planar
(3-DOF) run has z = phi = theta = w = p = q = 0.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np


# -- MATLAB -------------------------------------------------------------------------------------------

_MSS = {"eta": ("x", "y", "psi"), "nu": ("u", "v", "r"), "tau": ("tau_X", "tau_Y", "tau_N"),
        "eta_d": ("psi_d",), "nu_d": ("u_d", "v_d", "r_d"),
        "theta_hat": tuple(f"theta_hat{i}" for i in range(1, 9))}


def mat_extra(sig: dict, indices: dict, scenario) -> dict:
    """The MSS-named matrices of the mission signals ``sig`` (short names, ``"t"`` first: as
    ``signals_and_indices`` gives them), the ``indices`` and the ``scenario`` struct."""
    out = {"t": np.asarray(sig["t"], dtype=float).reshape(-1, 1)}
    for name, columns in _MSS.items():
        if all(c in sig for c in columns):
            out[name] = np.column_stack([np.asarray(sig[c], dtype=float) for c in columns])
    out["indices"] = dict(indices)
    out["scenario"] = {"name": scenario.name, "description": scenario.description,
                       "algorithm": scenario.algorithm.value, "mission": scenario.mission}
    return out


# -- ROS 2 --------------------------------------------------------------------------------------------

_T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])   # NED -> ENU
_F = np.diag([1.0, -1.0, -1.0])                                       # FLU -> FRD (and back)


def rotation_ned_frd(phi: float, theta: float, psi: float) -> np.ndarray:
    """R (body FRD -> world NED) = Rz(psi) Ry(theta) Rx(phi) (zyx Euler angles, Fossen's J1)."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return np.array([[cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * cf * st],
                     [sp * ct, cp * cf + sf * st * sp, -cp * sf + st * sp * cf],
                     [-st, ct * sf, ct * cf]])


def quaternion(R: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w), w >= 0, of the rotation matrix ``R`` (Shepperd's method)."""
    m = R
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)
    x, y, z, w = q
    n = math.sqrt(x * x + y * y + z * z + w * w)
    sign = -1.0 if w < 0 else 1.0
    return (sign * x / n, sign * y / n, sign * z / n, sign * w / n)


def pose_enu_flu(x, y, z, phi, theta, psi) -> tuple[tuple, tuple]:
    """Position (ENU) and orientation quaternion (x, y, z, w) of body FLU in ENU, from a NED/FRD pose."""
    return (float(y), float(x), -float(z)), quaternion(_T @ rotation_ned_frd(phi, theta, psi) @ _F)


def flu(a, b, c) -> tuple[float, float, float]:
    """A body vector FRD -> FLU: (a, -b, -c)."""
    return (float(a), -float(b), -float(c))


_HEADER = "std_msgs/Header header\n"
_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Wrench": "geometry_msgs/Vector3 force\ngeometry_msgs/Vector3 torque\n",
    "std_msgs/MultiArrayDimension": "string label\nuint32 size\nuint32 stride\n",
    "std_msgs/MultiArrayLayout": "std_msgs/MultiArrayDimension[] dim\nuint32 data_offset\n",
    "nav_msgs/Odometry": _HEADER + "string child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
                         "geometry_msgs/TwistWithCovariance twist\n",
    "geometry_msgs/WrenchStamped": _HEADER + "geometry_msgs/Wrench wrench\n",
    "std_msgs/Float64MultiArray": "std_msgs/MultiArrayLayout layout\nfloat64[] data\n",
}
_SEPARATOR = "=" * 80 + "\n"


def msgdef(datatype: str) -> str:
    """The ROS 2 message definition of ``datatype`` with its dependencies, as MCAP's ros2msg schema holds it."""
    seen, order = set(), []

    def visit(t):
        for line in _DEFS[t].splitlines():
            dep = line.split()[0].split("[")[0]
            if "/" in dep and dep not in seen:
                seen.add(dep)
                order.append(dep)
                visit(dep)

    visit(datatype)
    return _DEFS[datatype] + "".join(f"{_SEPARATOR}MSG: {d}\n{_DEFS[d]}" for d in order)


ODOMETRY_TOPICS = {  # topic -> (x, y, psi, u, v, r) short signal names; None: not part of that state
    "/auv/odometry": ("x", "y", "psi", "u", "v", "r"),
    "/auv/measured/odometry": ("x_m", "y_m", "psi_m", "u_m", "v_m", "r_m"),
    "/auv/desired/odometry": (None, None, "psi_d", "u_d", "v_d", "r_d"),
    "/auv/observer/odometry": ("x_hat", "y_hat", None, "u_hat", "v_hat", None),
}
WORLD_FRAME, BODY_FRAME = "map", "base_link"


def _stamp(t: float) -> tuple[dict, int]:
    ns = int(round(t * 1e9))
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}, ns


def _odometry(stamp, x, y, psi, u, v, r, unknown_position: bool) -> dict:
    position, q = pose_enu_flu(x, y, 0.0, 0.0, 0.0, psi)
    cov = [0.0] * 36
    if unknown_position:
        cov[0] = -1.0
    return {"header": {"stamp": stamp, "frame_id": WORLD_FRAME}, "child_frame_id": BODY_FRAME,
            "pose": {"pose": {"position": dict(zip("xyz", position)), "orientation": dict(zip("xyzw", q))},
                     "covariance": cov},
            "twist": {"twist": {"linear": dict(zip("xyz", flu(u, v, 0.0))), "angular": dict(zip("xyz", flu(0.0, 0.0, r)))},
                      "covariance": [0.0] * 36}}


def write_mcap(sig: dict, path) -> Path:
    """Write the mission signals ``sig`` (short names, ``"t"`` first) to ``path`` as ROS 2 messages in MCAP
    (see the module docstring). Topics whose signals were not recorded are left out."""
    from mcap_ros2.writer import Writer

    path = Path(path)
    t = np.asarray(sig["t"], dtype=float)
    with path.open("wb") as fh:
        writer = Writer(fh)
        schemas = {}

        def schema(datatype):       # registered as ROS 2 names them ('nav_msgs/msg/Odometry'), as rosbag2 does
            if datatype not in schemas:
                package, name = datatype.split("/")
                schemas[datatype] = writer.register_msgdef(f"{package}/msg/{name}", msgdef(datatype))
            return schemas[datatype]

        odometry = {topic: names for topic, names in ODOMETRY_TOPICS.items()
                    if all(n in sig for n in names if n is not None)}
        tau = all(n in sig for n in ("tau_X", "tau_Y", "tau_N"))
        thetas = [n for n in (f"theta_hat{i}" for i in range(1, 65)) if n in sig]
        value = lambda name, k: 0.0 if name is None else float(sig[name][k])  # noqa: E731
        for k, tk in enumerate(t):
            stamp, ns = _stamp(float(tk))
            for topic, names in odometry.items():
                msg = _odometry(stamp, *(value(n, k) for n in names), unknown_position=names[0] is None)
                writer.write_message(topic, schema("nav_msgs/Odometry"), msg, log_time=ns, publish_time=ns, sequence=k)
            if tau:
                msg = {"header": {"stamp": stamp, "frame_id": BODY_FRAME},
                       "wrench": {"force": dict(zip("xyz", flu(value("tau_X", k), value("tau_Y", k), 0.0))),
                                  "torque": dict(zip("xyz", flu(0.0, 0.0, value("tau_N", k))))}}
                writer.write_message("/auv/tau", schema("geometry_msgs/WrenchStamped"), msg, log_time=ns,
                                     publish_time=ns, sequence=k)
            if thetas:
                msg = {"layout": {"dim": [{"label": "theta_hat", "size": len(thetas), "stride": len(thetas)}],
                                  "data_offset": 0},
                       "data": [value(n, k) for n in thetas]}
                writer.write_message("/auv/theta_hat", schema("std_msgs/Float64MultiArray"), msg, log_time=ns,
                                     publish_time=ns, sequence=k)
        writer.finish()
    return path
