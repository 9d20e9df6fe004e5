"""The way-point mission run in-process, no FMI: guidance -> controller -> plant at 2 Hz, for both DOF sets.

This is the baseline the co-simulation must reproduce. Timing of one communication step
k (t_k = k h, integer counter, no drift), k = 0 .. N with N = duration / h:

1. plant   : true state x(t_k) and the acceleration nu'(t_k^-) (evaluated with the input held
             over the previous step, tau_{k-1}; tau_{-1} = 0) -- the plant has no direct feedthrough;
2. sensors : sample the truth at t_k (sample-and-hold, bounded noise; the generators kept across
             samples, as the sensor FMUs keep theirs);
3. observer: outputs its estimate at t_k (built from samples up to t_k-1), then takes the
             measurement at t_k for the next step; the controller uses the estimated velocities if
             ``use_observer``;
4. guidance: takes the measured x, y at t_k, gives the desired states at t_k;
5. controller: takes desired and measured/estimated states at t_k, gives tau_k and theta^_{k+1};
6. record everything at t_k; then the plant integrates [t_k, t_{k+1}] with tau_k held (ZOH).

A Gauss-Seidel master stepping plant -> sensors -> observer -> guidance -> controller keeps exactly
this timing (each discrete block computes its output from inputs sampled at the end of the master
step). Indices are taken over samples k = 1 .. N (800 samples for 400 s at 2 Hz), i.e. excluding
the initial condition at t = 0.

One driver (:func:`run_closed_loop`) runs both DOF sets: the observer (:class:`.observers.ObserverSetup`),
the step loop, the recording and the result are shared; what differs -- the plant, sensor, guidance and controller kernels of
``models/`` and the columns they fill (:mod:`.layout`) -- is a small per-DOF class (:class:`_Planar`,
:class:`_Spatial`).
"""
from __future__ import annotations

import time

import numpy as np

from auvcosim.models import control6 as c6
from auvcosim.models import controllers as ctl
from auvcosim.models import guidance as gd
from auvcosim.models import guidance6 as g6
from auvcosim.models import observers as ob
from auvcosim.models import sensors as sn
from auvcosim.models import sensors6 as s6
from auvcosim.models.integration import integrate_step
from auvcosim.models.npsauv6 import plant6_functions
from auvcosim.models.plant import nu_dot, vehicle_rhs

from .layout import layout_of
from .mission import PAPER_CASES, MissionConfig, MissionResult


class _Planar:
    """The 3-DOF kernels: plant (x, y, psi, u, v, r), sensors (nine channels), guidance, controller."""

    def __init__(self, cfg: MissionConfig, ctrl):
        self.cfg, self.ctrl, self.p = cfg, ctrl, cfg.vehicle()
        self.gp = cfg.guidance()
        self.sens = sn.sensor_initial_state(cfg.sensors)
        self.rng = sn.rng_from_words(sn.state_rng_words(self.sens))   # the sensors' generator, kept
        self.guid = None   # initialised from the first measured position (the guidance only sees measurements)
        self.r_a, self.g = cfg.sensors.r_a, cfg.sensors.g

    def start(self, x):
        """nu'(t_0^-) and the observer's start (v_hat0, x_hat0): the true initial velocity and position."""
        return nu_dot(x[3:], np.zeros(3), self.p), (x[3], x[4], 0.0), (x[0], x[1], 0.0)

    def sense(self, x, acc, t):
        """The measurement at t and the observer's inputs (pos, q, omega, accelerometer)."""
        self.sens, m = sn.sensor_step_with(self.sens, sn.truth_vector(x, acc), t, self.cfg.sensors, self.rng)
        return m, (m[0], m[1], 0.0), (0.0, 0.0, m[2]), (0.0, 0.0, m[5]), m[6:9]

    def control(self, x, m, obs, theta, h):
        """Guidance and controller at t_k: (theta_next, tau, the desired columns with wp_index, finished)."""
        u_c, v_c = (obs[0], obs[1]) if self.cfg.use_observer else (m[3], m[4])
        if self.guid is None:
            self.guid = gd.initial_guidance_state(self.gp, x[2], x[3], x[4], m[0], m[1])
        self.guid, des = gd.guidance_step(self.guid, m[0], m[1], h, self.gp)
        theta_next, tau, _ = ctl.controller_step(theta, des[:7], (m[2], u_c, v_c, m[5]), h, self.ctrl)
        return theta_next, tau, des[:9]

    @staticmethod
    def estimates(obs):
        return obs[0], obs[1], obs[3], obs[4]

    def advance(self, t, x, h, tau):
        x = integrate_step(vehicle_rhs, t, x, h, tau, self.p, self.cfg.integrator)
        return x, nu_dot(x[3:], tau, self.p)


class _Spatial:
    """The 6-DOF kernels: plant (eta, nu; Appendix A or Healey & Lienard), sensors (15 channels, two
    generators), 3-D guidance, the controller through T(eta)."""

    def __init__(self, cfg, ctrl):
        self.cfg, self.ctrl = cfg, ctrl
        self.rhs, self.acc_fn, self.pp = plant6_functions(cfg.plant, cfg.parameter_set)
        self.gp = cfg.guidance()
        self.sens = s6.sensor6_initial_state(cfg.sensors)
        self.rngs = (sn.seeded_rng(cfg.sensors.seed), s6.second_rng(cfg.sensors.seed))   # kept, as the FMU's
        self.guid = None
        self.r_a, self.g = cfg.sensors.planar.r_a, cfg.sensors.planar.g

    def start(self, x):
        return self.acc_fn(x[:6], x[6:], np.zeros(6), self.pp), (x[6], x[7], x[8]), (x[0], x[1], x[2])

    def sense(self, x, acc, t):
        # m: x, y, psi, u, v, r, ax, ay, az, z, phi, theta, w, p, q
        self.sens, m = s6.sensor6_step_with(self.sens, s6.truth6_vector(x, acc), t, self.cfg.sensors, *self.rngs)
        return m, (m[0], m[1], m[9]), (m[10], m[11], m[2]), (m[13], m[14], m[5]), m[6:9]

    def control(self, x, m, obs, theta, h):
        cfg = self.cfg
        vel = (obs[0], obs[1], obs[2]) if cfg.use_observer else (m[3], m[4], m[12])
        if self.guid is None:
            self.guid = g6.initial_guidance6_state(self.gp, x[5], x[6], x[7], m[0], m[1], x[2], x[4])
        self.guid, hout, des = g6.guidance6_step(self.guid, m[0], m[1], h, self.gp)
        eta_m = (m[0], m[1], m[9], m[10], m[11], m[2])
        nu_m = (vel[0], vel[1], vel[2], m[13], m[14], m[5])
        theta_next, tau, _ = c6.controller6_step(theta, des, eta_m, nu_m, h, self.ctrl, cfg.vehicle_params,
                                                 cfg.structure)
        return theta_next, tau, (*des, hout.wp_index, hout.finished)

    @staticmethod
    def estimates(obs):
        return obs[0], obs[1], obs[2], obs[3], obs[4], obs[5]

    def advance(self, t, x, h, tau):
        x = integrate_step(self.rhs, t, x, h, tau, self.pp, self.cfg.integrator)
        return x, self.acc_fn(x[:6], x[6:], tau, self.pp)


_KERNELS = {3: _Planar, 6: _Spatial}


def run_closed_loop(cfg=MissionConfig()) -> MissionResult:
    """Run one mission in-process (a :class:`MissionConfig` or a :class:`Mission6Config`) and return all
    recorded signals (:meth:`.layout.Layout.signal_names`) and the indices."""
    t_wall = time.perf_counter()
    lay = layout_of(cfg)
    h, n = cfg.step, cfg.n_steps
    x = np.array(cfg.initial_state, dtype=float)
    theta = cfg.initial_theta()
    kernel = _KERNELS[cfg.dof](cfg, cfg.theta_bar_default(theta))
    acc, v_hat0, x_hat0 = kernel.start(x)
    # The observer starts at the true initial velocity and position: with K10 = 0.001 I an initial
    # velocity error decays with a 1000 s time constant (poles -0.001, -0.999 1/s).
    observer = ob.ObserverSetup(cfg.observer.method, cfg.observer_gains, cfg.kalman, kernel.r_a, kernel.g)
    obs = observer.initial_state(v_hat0, x_hat0)
    names = lay.signal_names(theta.size)
    nx, nacc, nm, nd = x.size, acc.size, len(lay.measurements), len(lay.desired) + 2
    i_meas = 1 + nx + nacc
    i_des = i_meas + nm
    i_tau = i_des + nd
    i_th = i_tau + len(lay.tau)
    i_obs = i_th + theta.size
    rec = np.empty((n + 1, len(names)))
    for k in range(n + 1):
        t = k * h
        m, pos, q, omega, a_m = kernel.sense(x, acc, t)
        # observer: the estimate at t_k (from samples up to t_k-1), then the step with the sample at t_k
        obs_next = observer.step(obs, pos, q, omega, a_m, h)
        theta_next, tau, des = kernel.control(x, m, obs, theta, h)
        row = rec[k]
        row[0] = t
        row[1:1 + nx] = x
        row[1 + nx:i_meas] = acc
        row[i_meas:i_des] = m
        row[i_des:i_tau] = des
        row[i_tau:i_th] = tau
        row[i_th:i_obs] = theta
        row[i_obs:] = kernel.estimates(obs)
        theta, obs = theta_next, obs_next
        if k < n:
            x, acc = kernel.advance(t, x, h, tau)
    sig = {name: rec[:, i].copy() for i, name in enumerate(names)}
    return MissionResult(cfg, sig, lay.indices(sig), time.perf_counter() - t_wall)


def run_four_cases(base=MissionConfig()) -> dict:
    """The paper's four controller cases on one mission; returns {case: MissionResult}."""
    return {case: run_closed_loop(base.with_case(case)) for case in PAPER_CASES}
