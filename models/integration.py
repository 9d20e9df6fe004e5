"""Integration of a pure right-hand side over one communication step with the input held (ZOH).

The model never integrates itself: :func:`integrate_step` takes any ``f(t, x, u, p) -> x'``.
Two methods: a fixed-step classical RK4 with a configurable internal step (the default; cheap,
deterministic, bit-reproducible) and scipy's adaptive ``solve_ivp`` honouring rtol/atol.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import ParameterError, check_range, parse_enum

RHS = Callable[[float, np.ndarray, np.ndarray, object], np.ndarray]


class IntegrationMethod(enum.Enum):
    """How the plant is integrated between communication points."""

    RK4 = "rk4"        # fixed-step classical Runge-Kutta, internal step <= max_step
    RK45 = "rk45"      # scipy adaptive Dormand-Prince 5(4)
    DOP853 = "dop853"  # scipy adaptive Dormand-Prince 8(5,3)

    @classmethod
    def parse(cls, value) -> "IntegrationMethod":
        return parse_enum(cls, value, "integration method")


#: Integer codes (index) of the methods: the plant FMU's ``integration_method``.
METHOD_CODES = (IntegrationMethod.RK4, IntegrationMethod.RK45, IntegrationMethod.DOP853)


@dataclass(frozen=True)
class IntegratorConfig:
    """Integration settings. ``max_step`` [s] is the RK4 internal step (the step is split into
    ceil(h / max_step) equal sub-steps); ``rtol``/``atol`` apply to the adaptive methods."""

    method: IntegrationMethod = IntegrationMethod.RK4
    max_step: float = 0.05
    rtol: float = 1e-9
    atol: float = 1e-12

    def __post_init__(self):
        object.__setattr__(self, "method", IntegrationMethod.parse(self.method))
        problems: list[str] = []
        check_range("max_step", self.max_step, problems, lo=0.0, lo_open=True, unit="s")
        check_range("rtol", self.rtol, problems, lo=0.0, lo_open=True, hi=1.0)
        check_range("atol", self.atol, problems, lo=0.0, lo_open=True)
        if problems:
            raise ParameterError(problems, "integrator configuration")


def rk4_step(f: RHS, t0: float, x0: np.ndarray, h: float, u, p, n_sub: int) -> np.ndarray:
    """Classical RK4 over [t0, t0 + h] in ``n_sub`` equal sub-steps with input ``u`` held."""
    dt = h / n_sub
    x = np.array(x0, dtype=float)
    t = t0
    half = 0.5 * dt
    sixth = dt / 6.0
    for _ in range(n_sub):
        k1 = f(t, x, u, p)
        k2 = f(t + half, x + half * k1, u, p)
        k3 = f(t + half, x + half * k2, u, p)
        k4 = f(t + dt, x + dt * k3, u, p)
        x = x + sixth * (k1 + 2.0 * (k2 + k3) + k4)
        t = t0 + dt * (_ + 1)
    return x


def substeps(h: float, max_step: float) -> int:
    """Number of equal RK4 sub-steps so that each is <= max_step (at least one)."""
    return max(1, int(math.ceil(h / max_step - 1e-9)))


def integrate_step(f: RHS, t0: float, x0, h: float, u, p, cfg: IntegratorConfig = IntegratorConfig()) -> np.ndarray:
    """State at t0 + h of x' = f(t, x, u, p) from x(t0) = x0 with ``u`` held constant.

    x0 : shape (n,);  h > 0 (s), any size;  returns a new ndarray shape (n,)
    """
    if not (h > 0.0 and math.isfinite(h)):
        raise ParameterError(f"step size h = {h!r} s is outside the allowed range (0, inf) s")
    if cfg.method is IntegrationMethod.RK4:
        fast = getattr(f, "_rk4_fast", None)  # a model's bit-identical private RK4 (e.g. plant.vehicle_rhs)
        if fast is not None:
            return fast(t0, x0, h, u, p, substeps(h, cfg.max_step))
        return rk4_step(f, t0, x0, h, u, p, substeps(h, cfg.max_step))
    from scipy.integrate import solve_ivp

    sol = solve_ivp(lambda t, x: f(t, x, u, p), (t0, t0 + h), np.asarray(x0, dtype=float),
                    method=cfg.method.name, rtol=cfg.rtol, atol=cfg.atol, max_step=cfg.max_step)
    if not sol.success:
        raise RuntimeError(f"solve_ivp failed on [{t0}, {t0 + h}] s: {sol.message}")
    return sol.y[:, -1].copy()
