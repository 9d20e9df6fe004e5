"""The controller FMUs' shared pieces (:mod:`auvcosim.fmus.blocks`): DCAL's gains and the robust
modification's declarations, the law options of the parameters, and the held-inputs communication-point logic."""
import numpy as np

from auvcosim.fmus.interface import Causality, LazyArray, Var, Variability, VarType, array_vars, real_params
from auvcosim.models import controllers as ctl

__all__ = ["dcal_gain_vars", "modification_vars", "law_options", "HeldInputsController"]

_P, _FIXED = Causality.parameter, Variability.fixed

def dcal_gain_vars(n: int, labels) -> tuple:
    """``dcal_paper_gains`` and DCAL's own diagonals K_p, K_d, K_f of an ``n``-DOF controller FMU."""
    return (
        Var("dcal_paper_gains", _P, _FIXED, VarType.Boolean, True,
            description="DCAL: true -> K_p = Lambda K_D, K_d = K_D (33)-(34); false -> the K_p, K_d below"),
        *array_vars("K_p", [500.0] * n, _P, _FIXED, labels=labels, min=0.0, max=1e12,
                    description="DCAL position gain diagonal (used when dcal_paper_gains is false)"),
        *array_vars("K_d", [5000.0] * n, _P, _FIXED, labels=labels, min=1e-9, max=1e12,
                    description="DCAL velocity gain diagonal (used when dcal_paper_gains is false)"),
        *array_vars("K_f", [0.0] * n, _P, _FIXED, labels=labels, min=0.0, max=1e12,
                    description="DCAL nonlinear gain diagonal K_f, (35): 0"),
    )


def modification_vars(description: str, theta_bar, **theta_labels) -> tuple:
    """The robust modification of a controller FMU's update law: its code (``description`` says them), gain,
    and prior ``theta_bar`` (start values; ``theta_labels``: the labels/units of its elements)."""
    return (
        Var("modification", _P, _FIXED, VarType.Integer, 0, min=0, max=len(ctl.MODIFICATION_CODES) - 1,
            description=description),
        *real_params([("mod_gain", 0.0, "", "gain of the sigma- or e1-modification", 0.0, 1e9)]),
        Var("theta_bar_is_theta0", _P, _FIXED, VarType.Boolean, True,
            description="the modification pulls towards theta0 (true) or towards theta_bar (false)"),
        *array_vars("theta_bar", theta_bar, _P, _FIXED, description="prior estimate of the modification",
                    **theta_labels),
    )


# -- controllers: the held inputs and the estimate kept for the next point ------------------------------------

def law_options(slave, n: int | None = None) -> dict:
    """The keyword arguments of a controller configuration (3- or 6-DOF) that come alike from a controller
    FMU's parameters: the law and modification of their codes, ``adaptive``, the diagonals Lambda, K_D, K_f,
    DCAL's own K_p, K_d (unless ``dcal_paper_gains``), ``mod_gain`` and the modification's prior (theta0 or
    theta_bar, the first ``n`` entries; None without a modification). Gamma is the caller's."""
    mod = ctl.modification_of_code(slave.modification)
    tbar = None
    if mod is not ctl.Modification.NONE:
        tbar = tuple((slave.theta0 if slave.theta_bar_is_theta0 else slave.theta_bar)[:n])
    kw = dict(law=ctl.law_of_code(slave.law), adaptive=bool(slave.adaptive), Lambda=tuple(slave.Lambda),
              K_D=tuple(slave.K_D), K_f=tuple(slave.K_f), modification=mod, mod_gain=slave.mod_gain, theta_bar=tbar)
    if not slave.dcal_paper_gains:
        kw.update(K_p=tuple(slave.K_p), K_d=tuple(slave.K_d))
    return kw


class HeldInputsController:
    """The communication-point logic of a controller FMU (mixed in before ``InterfaceSlave``).

    At every communication point the block samples its inputs (``held``, declared state, kept as the tuple
    read) and outputs tau computed with the estimate of this point; the same law call, with the size of the
    last doStep, also yields the estimate for the next point, which is kept (``_next``, a plain cache, valid
    while ``theta_hat`` -- read-only, a change means a new array -- and ``held`` are the very objects it was
    computed from), so that step() does not repeat the call when the next step has the same size.

    A subclass defines ``_setup()`` (sets ``_cfg``), ``_call(theta, inputs, h) -> (theta_next, tau, s)``,
    ``_theta_in()`` (the estimate the law takes, from ``theta_hat``) and ``_sample(theta)``, which calls
    :meth:`_keep` after setting its outputs.
    """

    held = LazyArray(lambda inputs: np.array(inputs, dtype=float))   # kept as the tuple read, between reads
    _cfg = None      # the law's configuration (_setup), None until set up
    _next = None     # (h, theta_hat, held's tuple, theta^ at the next point) of the last _sample
    _h_last = 0.5    # the size of the last doStep (a guess before the first)

    def _keep(self, inputs, theta_hat, h, theta_next):
        """Keep the sampled inputs and the next estimate (called by ``_sample``)."""
        self._held_src, self._held_arr = inputs, None
        self._next = (h, theta_hat, inputs, theta_next)

    def step(self, current_time, step_size):
        if self._cfg is None:   # restored from an FMU state into a fresh instance
            self._setup()
        cached = self._next
        if (cached is not None and cached[0] == step_size and cached[1] is self.theta_hat
                and cached[2] is self._held_src):
            theta = cached[3]
        else:
            theta, _, _ = self._call(self._theta_in(), self.held, step_size)
        self._h_last = step_size
        self._sample(theta)
        return True

    def _set_fmu_state(self, state):
        super()._set_fmu_state(state)
        # The parameters come back with the state and may differ from those this instance was initialised
        # with: drop the configuration derived from them, step() rebuilds it.
        vars(self).pop("_cfg", None)
        vars(self).pop("_next", None)
