"""The DOF layouts: each DOF set of the AUV system described as data, from the facts in ``models/``.

A :class:`Layout` names the five FMUs of a DOF set (in the Gauss-Seidel order plant, sensors, observer,
guidance, controller), the signals each produces and the columns the in-process loop records, the
connections between the FMUs, and the signals the indices are computed from. The in-process loop
(:mod:`.closed_loop`), the FMU system (:mod:`.auv_system`), the scenario runner, the sweep, the
comparison and the interop matrix all read the layout of a mission's ``dof`` (:func:`layout_of`), so a
signal or a connection is written once for each DOF set:

    plant --(truth: pose, velocities, accelerations)--> sensors
    sensors --(positions, attitude, rates, accelerometer)--> observer,  sensors --(x_m, y_m)--> guidance
    guidance --(desired states)--> controller,  sensors --(pose, rates)--> controller
    sensors --(u_m, v_m[, w_m])--> controller   or   observer --(u_hat, v_hat[, w_hat])--> controller
    controller --(tau)--> plant

Recorded columns, in order: ``t``, the truth, the measurements, the desired states, ``wp_index``,
``finished``, tau, ``theta_hat1 ..``, the observer estimates.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvcosim.models import control6 as c6
from auvcosim.models import controllers as ctl
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.indices import INDEX_NAMES, performance_indices
from auvcosim.models.indices6 import INDEX6_NAMES, performance_indices6
from auvcosim.models import sixdof
from auvcosim.models.sixdof import INPUT_NAMES as FORCE_NAMES
from auvcosim.orchestrator.cosim.system import Connection

from .mission import STATE_NAMES

#: The roles of the five FMUs, in the Gauss-Seidel order.
ROLES = ("plant", "sensors", "observer", "guidance", "controller")
#: The sensor channels of the 3-DOF block (their bound_* / enable_* parameters): models.sensors' NOISE_CHANNELS.
CHANNELS = sn.NOISE_CHANNELS
#: The six degrees of freedom (the 6-DOF FMUs' per-DOF variable suffixes).
DOF_NAMES = sixdof.DOF_NAMES
#: The guidance's way-point status outputs, recorded after the desired states.
GUIDANCE_STATUS = ("wp_index", "finished")


@dataclass(frozen=True)
class Layout:
    """One DOF set of the AUV system (module docstring). Names are the FMU variables' names; where the
    in-process name of a signal differs (the 6-DOF desired states) :attr:`desired` pairs them."""

    dof: int
    fmus: tuple              # instance (= FMU file) names, one per role of ROLES
    truth: tuple             # plant outputs = sensor inputs
    measurements: tuple      # sensor outputs (in-process names = FMU names)
    observer_inputs: tuple   # sensor outputs the observer takes (same names)
    desired: tuple           # ((in-process name, FMU variable), ...) guidance outputs = controller inputs
    controller_measured: tuple   # sensor outputs the controller always takes (same names)
    velocities: tuple        # ((sensor output, observer output), ...): into the controller's sensor names
    tau: tuple               # controller outputs = plant inputs
    estimates: tuple         # observer outputs recorded
    index_names: tuple       # the indices' names
    index_signals: tuple     # the signals the indices are computed from
    state_names: tuple       # the plant state (initial_state entries)

    def instance(self, role: str) -> str:
        """The instance name of ``role`` (one of :data:`ROLES`) in this layout."""
        return self.fmus[ROLES.index(role)]

    def theta_names(self, n_theta: int) -> tuple:
        return tuple(f"theta_hat{i}" for i in range(1, n_theta + 1))

    def signal_names(self, n_theta: int) -> tuple:
        """The recorded columns in order (``t`` first), with ``n_theta`` estimates."""
        return (("t",) + self.truth + self.measurements + tuple(n for n, _ in self.desired) + GUIDANCE_STATUS
                + self.tau + self.theta_names(n_theta) + self.estimates)

    def signal_map(self, n_theta: int) -> dict:
        """{in-process signal name: (instance, variable)} of every recorded signal but ``t``."""
        plant, sensors, observer, guidance, controller = self.fmus
        out = {n: (plant, n) for n in self.truth}
        out.update({n: (sensors, n) for n in self.measurements})
        out.update({n: (guidance, v) for n, v in self.desired})
        out.update({n: (guidance, n) for n in GUIDANCE_STATUS})
        out.update({n: (controller, n) for n in self.tau})
        out.update({name: (controller, f"theta_hat[{i}]") for i, name in enumerate(self.theta_names(n_theta), 1)})
        out.update({n: (observer, n) for n in self.estimates})
        return out

    def record(self, n_theta: int) -> tuple:
        """(instance, variable) of every recorded signal, in column order (``t`` aside)."""
        smap = self.signal_map(n_theta)
        return tuple(smap[n] for n in self.signal_names(n_theta)[1:])

    def connections(self, use_observer: bool) -> tuple:
        """The wiring of the five FMUs (module docstring); ``use_observer``: the controller's velocity
        inputs come from the observer's estimates instead of the sensors."""
        plant, sensors, observer, guidance, controller = self.fmus
        conns = [Connection((plant, n), (sensors, n)) for n in self.truth]
        conns += [Connection((sensors, n), (observer, n)) for n in self.observer_inputs]
        conns += [Connection((sensors, n), (guidance, n)) for n in ("x_m", "y_m")]
        conns += [Connection((guidance, v), (controller, v)) for _, v in self.desired]
        conns += [Connection((sensors, n), (controller, n)) for n in self.controller_measured]
        conns += [Connection((observer, est) if use_observer else (sensors, m), (controller, m))
                  for m, est in self.velocities]
        conns += [Connection((controller, n), (plant, n)) for n in self.tau]
        return tuple(conns)

    def indices(self, sig: dict, first: int = 1) -> dict:
        """The indices over samples ``first`` .. end (true states against desired)."""
        if self.dof == 3:
            return mission_indices(sig, first)
        s = slice(first, None)
        stack = lambda names: np.column_stack([sig[n][s] for n in names])  # noqa: E731
        return performance_indices6(stack(self.state_names[:6]), stack(self.state_names[6:]),
                                    stack([n for n, _ in self.desired]), stack(self.tau))


def mission_indices(sig: dict, first: int = 1, measured: bool = False) -> dict:
    """The paper's J indices over samples ``first`` .. end: true states against desired (default), or
    the *measured* states u_m, v_m, r_m, psi_m against desired (what a rig without ground truth computes)."""
    s = slice(first, None)
    m = "_m" if measured else ""
    tau = np.column_stack([sig["tau_X"][s], sig["tau_Y"][s], sig["tau_N"][s]])
    return performance_indices(sig["u" + m][s], sig["v" + m][s], sig["r" + m][s], sig["psi" + m][s],
                               sig["u_d"][s], sig["v_d"][s], sig["r_d"][s], sig["psi_d"][s], tau)


_TAU3 = tuple(f"tau_{FORCE_NAMES[i]}" for i in (0, 1, 5))

#: The planar system: plant, sensors, observer, guidance, controller (the paper's 3 DOF).
PLANAR = Layout(
    dof=3, fmus=ROLES, truth=sn.TRUTH_NAMES, measurements=sn.MEASUREMENT_NAMES,
    observer_inputs=("x_m", "y_m", "psi_m", "r_m", "ax_m", "ay_m", "az_m"),
    desired=tuple((n, n) for n in ctl.DESIRED_NAMES), controller_measured=("psi_m", "r_m"),
    velocities=(("u_m", "u_hat"), ("v_m", "v_hat")), tau=_TAU3, estimates=("u_hat", "v_hat", "x_hat", "y_hat"),
    index_names=INDEX_NAMES, index_signals=("u", "v", "r", "psi", "u_d", "v_d", "r_d", "psi_d") + _TAU3,
    state_names=STATE_NAMES[3])

#: The FMU variables of the 18 desired values (guidance6 outputs = controller6 inputs), DESIRED6_NAMES order.
DESIRED6_VARIABLES = c6.DESIRED6_VARIABLES

#: The 6-DOF system: plant6, sensors6, observer6, guidance6, controller6.
SPATIAL = Layout(
    dof=6, fmus=tuple(f"{r}6" for r in ROLES), truth=s6.TRUTH6_NAMES, measurements=s6.MEASUREMENT6_NAMES,
    observer_inputs=("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m", "ax_m", "ay_m", "az_m"),
    desired=tuple(zip(c6.DESIRED6_NAMES, DESIRED6_VARIABLES)),
    controller_measured=("x_m", "y_m", "z_m", "phi_m", "theta_m", "psi_m", "p_m", "q_m", "r_m"),
    velocities=(("u_m", "u_hat"), ("v_m", "v_hat"), ("w_m", "w_hat")), tau=tuple(f"tau_{n}" for n in FORCE_NAMES),
    estimates=("u_hat", "v_hat", "w_hat", "x_hat", "y_hat", "z_hat"), index_names=INDEX6_NAMES,
    index_signals=STATE_NAMES[6] + c6.DESIRED6_NAMES + tuple(f"tau_{n}" for n in FORCE_NAMES),
    state_names=STATE_NAMES[6])

#: The layout of each DOF set.
LAYOUTS = {3: PLANAR, 6: SPATIAL}
#: The DOF sets, as the scenario files and the command line name them.
DOF_CHOICES = tuple(LAYOUTS)


def layout_of(cfg) -> Layout:
    """The layout of a mission configuration (its ``dof``)."""
    return LAYOUTS[cfg.dof]


#: The 3-DOF recorded columns and their FMU variables (the paper's 8-parameter theta).
SIGNALS = PLANAR.signal_names(len(ctl.STATE_NAMES))
SIGNAL_MAP = PLANAR.signal_map(len(ctl.STATE_NAMES))
#: The signals the 3-DOF J indices are computed from (true states; the measured variant adds the *_m ones).
INDEX_SIGNALS = PLANAR.index_signals
