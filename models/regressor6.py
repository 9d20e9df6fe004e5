"""Linear-in-parameters regressor of the 6-DOF model of Appendix A, derived from identity (27).

    M nu_r' + C(nu) nu_r + D(nu) nu_r = Y(nu_r', nu_r, nu) theta                     (27)

(as for 3 DOF, the printed Appendix-B regressor swaps nu_r and nu; it is derived here from the
identity itself). g(eta) is known and not part of theta, as the paper assumes.

theta holds every independent entry of M and D that a parameter set has: the non-zero entries of
the upper triangle of the symmetric M (diagonal first, then row by row), then the non-zero entries
of D_l and of D_q (``D(nu) = D_l + D_q diag(|nu|)``, :class:`.sixdof.SixDOFParameters`), row by
row. Which entries are present is the set's *structure* (:class:`RegressorStructure`), fixed once;
an entry that happens to be zero in the set is not adapted.

Derivation. M enters (27) linearly, and so does C(nu) of (57): with a = M_top nu, b = M_bot nu
(top/bottom three rows), ``C(nu) nu_r = [omega_r x a, v_r x a + omega_r x b] = P(nu_r) M nu`` with
``P(nu_r) = [[S(omega_r), 0], [S(v_r), S(omega_r)]]``. For the basis matrix E_k of the k-th M entry
(E_k = e_i e_j^T + e_j e_i^T, or e_i e_i^T on the diagonal) the column is therefore
``E_k nu_r' + P(nu_r) E_k nu``. A D_l entry (i, j) gives the column ``e_i nu_r,j``, a D_q entry
``e_i |nu_j| nu_r,j``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .sixdof import SixDOFParameters

_COMPONENTS = ("u", "v", "w", "p", "q", "r")


@dataclass(frozen=True)
class RegressorStructure:
    """Which entries of M (upper triangle), D_l and D_q are parameters; built by :meth:`of`."""

    m_entries: tuple      # ((i, j), ...) with i <= j
    dl_entries: tuple     # ((i, j), ...)
    dq_entries: tuple     # ((i, j), ...)
    _idx: dict = field(init=False, repr=False, compare=False)
    _float_entries: tuple = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        m = np.array(self.m_entries, dtype=int).reshape(-1, 2)
        off = m[:, 0] != m[:, 1]
        dl = np.array(self.dl_entries, dtype=int).reshape(-1, 2)
        dq = np.array(self.dq_entries, dtype=int).reshape(-1, 2)
        nm, nl = len(m), len(dl)
        object.__setattr__(self, "_float_entries", (  # (column, i, j) per kind, Python ints (regressor6_times)
            tuple((k, int(i), int(j)) for k, (i, j) in enumerate(self.m_entries)),
            tuple((nm + k, int(i), int(j)) for k, (i, j) in enumerate(self.dl_entries)),
            tuple((nm + nl + k, int(i), int(j)) for k, (i, j) in enumerate(self.dq_entries))))
        object.__setattr__(self, "_idx", dict(
            m_i=m[:, 0], m_j=m[:, 1], m_cols=np.arange(nm), off_i=m[off, 0], off_j=m[off, 1],
            off_cols=np.arange(nm)[off], dl_i=dl[:, 0], dl_j=dl[:, 1], dl_cols=nm + np.arange(nl),
            dq_i=dq[:, 0], dq_j=dq[:, 1], dq_cols=nm + nl + np.arange(len(dq))))

    @classmethod
    def of(cls, p: SixDOFParameters) -> "RegressorStructure":
        """The structure of set ``p``: its non-zero entries, in the documented order."""
        M = p.M
        diag = tuple((i, i) for i in range(6) if M[i, i] != 0.0)
        upper = tuple((i, j) for i in range(6) for j in range(i + 1, 6) if M[i, j] != 0.0)
        dl = tuple((i, j) for i in range(6) for j in range(6) if p.D_l[i, j] != 0.0)
        dq = tuple((i, j) for i in range(6) for j in range(6) if p.D_q[i, j] != 0.0)
        return cls(diag + upper, dl, dq)

    @property
    def size(self) -> int:
        """Number of parameters."""
        return len(self.m_entries) + len(self.dl_entries) + len(self.dq_entries)

    @property
    def names(self) -> tuple:
        """Readable names: ``M[u,q]``, ``D_l[v,r]``, ``D_q[u,u]``."""
        f = _COMPONENTS
        return (tuple(f"M[{f[i]},{f[j]}]" for i, j in self.m_entries)
                + tuple(f"D_l[{f[i]},{f[j]}]" for i, j in self.dl_entries)
                + tuple(f"D_q[{f[i]},{f[j]}]" for i, j in self.dq_entries))

    @property
    def units(self) -> tuple:
        """SI units of each parameter (M: kg, kg m, kg m^2; D_l: kg/s ...; D_q: kg/m ...)."""
        def unit(i, j, base):
            lin = (i < 3) + (j < 3)
            return {("M", 2): "kg", ("M", 1): "kg*m", ("M", 0): "kg*m2", ("Dl", 2): "kg/s", ("Dl", 1): "kg*m/s",
                    ("Dl", 0): "kg*m2/s", ("Dq", 2): "kg/m", ("Dq", 1): "kg", ("Dq", 0): "kg*m2"}[(base, lin)]
        return (tuple(unit(i, j, "M") for i, j in self.m_entries)
                + tuple(unit(i, j, "Dl") for i, j in self.dl_entries)
                + tuple(unit(i, j, "Dq") for i, j in self.dq_entries))

    def theta(self, p: SixDOFParameters) -> np.ndarray:
        """theta of set ``p`` in this structure, shape (size,) (read-only). Entries of ``p`` outside
        the structure must be zero (else (27) would not hold): checked."""
        full = np.concatenate([
            np.array([p.M[i, j] for i, j in self.m_entries]),
            np.array([p.D_l[i, j] for i, j in self.dl_entries]),
            np.array([p.D_q[i, j] for i, j in self.dq_entries])])
        other = RegressorStructure.of(p)
        missing = [n for n, e in (("M", set(other.m_entries) - set(self.m_entries)),
                                  ("D_l", set(other.dl_entries) - set(self.dl_entries)),
                                  ("D_q", set(other.dq_entries) - set(self.dq_entries))) if e]
        if missing:
            raise ValueError(f"parameter set {p.name!r} has non-zero entries of {missing} outside this "
                             "regressor structure")
        full.setflags(write=False)
        return full

    def index(self, kind: str, i: int, j: int) -> int:
        """Position in theta of entry (i, j) of ``kind`` in ('M', 'D_l', 'D_q'); M entries as (min, max)."""
        if kind == "M":
            return self.m_entries.index((min(i, j), max(i, j)))
        if kind == "D_l":
            return len(self.m_entries) + self.dl_entries.index((i, j))
        if kind == "D_q":
            return len(self.m_entries) + len(self.dl_entries) + self.dq_entries.index((i, j))
        raise ValueError(f"kind = {kind!r} is not one of ('M', 'D_l', 'D_q')")


def regressor6(structure: RegressorStructure, nu_r_dot, nu_r, nu) -> np.ndarray:
    """Y(nu_r', nu_r, nu), shape (6, structure.size), with Y theta = M nu_r' + C(nu) nu_r + D(nu) nu_r.

    nu_r_dot : shape (6,) reference acceleration;  nu_r : shape (6,) reference velocity;
    nu : shape (6,) velocity at which C and D are evaluated (m/s, rad/s, body axes).
    """
    a = np.asarray(nu_r_dot, dtype=float)
    r = np.asarray(nu_r, dtype=float)
    n = np.asarray(nu, dtype=float)
    ix = structure._idx
    Y = np.zeros((6, structure.size))
    # M columns: E_k a + P(r) E_k n
    Ea = np.zeros((6, len(ix["m_cols"])))
    En = np.zeros_like(Ea)
    Ea[ix["m_i"], ix["m_cols"]] = a[ix["m_j"]]
    En[ix["m_i"], ix["m_cols"]] = n[ix["m_j"]]
    Ea[ix["off_j"], ix["off_cols"]] = a[ix["off_i"]]
    En[ix["off_j"], ix["off_cols"]] = n[ix["off_i"]]
    v1, v2, v3, w1, w2, w3 = (float(x) for x in r)
    P = np.array([[0.0, -w3, w2, 0.0, 0.0, 0.0],
                  [w3, 0.0, -w1, 0.0, 0.0, 0.0],
                  [-w2, w1, 0.0, 0.0, 0.0, 0.0],
                  [0.0, -v3, v2, 0.0, -w3, w2],
                  [v3, 0.0, -v1, w3, 0.0, -w1],
                  [-v2, v1, 0.0, -w2, w1, 0.0]])
    Y[:, ix["m_cols"]] = Ea + P @ En
    Y[ix["dl_i"], ix["dl_cols"]] = r[ix["dl_j"]]
    Y[ix["dq_i"], ix["dq_cols"]] = np.abs(n[ix["dq_j"]]) * r[ix["dq_j"]]
    return Y


def _cross(a0, a1, a2, b0, b1, b2) -> tuple:
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def regressor6_times(structure: RegressorStructure, theta, nu_r_dot, nu_r, nu) -> list:
    """Y(nu_r', nu_r, nu) theta on Python floats without forming Y (6 floats; equals
    ``regressor6(...) @ theta`` to rounding, tested): ``M^ nu_r' + P(nu_r) M^ nu + D_l^ nu_r +
    D_q^ (|nu| nu_r)`` with M^, D_l^, D_q^ the matrices of ``theta`` (only the structure's entries).

    theta, nu_r_dot, nu_r, nu : sequences of Python floats (size, 6, 6, 6)."""
    m_entries, dl_entries, dq_entries = structure._float_entries
    a, r, n = nu_r_dot, nu_r, nu
    ma = [0.0] * 6
    mn = [0.0] * 6
    for k, i, j in m_entries:
        t = theta[k]
        ma[i] += t * a[j]
        mn[i] += t * n[j]
        if i != j:
            ma[j] += t * a[i]
            mn[j] += t * n[i]
    v0, v1, v2, w0, w1, w2 = r
    c0, c1, c2 = _cross(w0, w1, w2, mn[0], mn[1], mn[2])     # P(r) [x; y] = [w x x; v x x + w x y]
    d0, d1, d2 = _cross(v0, v1, v2, mn[0], mn[1], mn[2])
    e0, e1, e2 = _cross(w0, w1, w2, mn[3], mn[4], mn[5])
    out = [ma[0] + c0, ma[1] + c1, ma[2] + c2, ma[3] + (d0 + e0), ma[4] + (d1 + e1), ma[5] + (d2 + e2)]
    for k, i, j in dl_entries:
        out[i] += theta[k] * r[j]
    for k, i, j in dq_entries:
        out[i] += theta[k] * (abs(n[j]) * r[j])
    return out


def regressor6_transpose_times(structure: RegressorStructure, z, nu_r_dot, nu_r, nu) -> list:
    """Y(nu_r', nu_r, nu)^T z on Python floats without forming Y (``structure.size`` floats; equals
    ``regressor6(...).T @ z`` to rounding, tested). Column k of Y for an M entry (i, j) is
    ``e_i a_j + e_j a_i + P[:, i] n_j + P[:, j] n_i`` (one of each on the diagonal), so its product
    with z needs ``P(nu_r)^T z = [-(w x z1) - (v x z2); -(w x z2)]`` once."""
    m_entries, dl_entries, dq_entries = structure._float_entries
    a, r, n = nu_r_dot, nu_r, nu
    v0, v1, v2, w0, w1, w2 = r
    c0, c1, c2 = _cross(w0, w1, w2, z[0], z[1], z[2])
    d0, d1, d2 = _cross(v0, v1, v2, z[3], z[4], z[5])
    e0, e1, e2 = _cross(w0, w1, w2, z[3], z[4], z[5])
    pz = (-c0 - d0, -c1 - d1, -c2 - d2, -e0, -e1, -e2)
    out = [0.0] * structure.size
    for k, i, j in m_entries:
        if i == j:
            out[k] = z[i] * a[i] + pz[i] * n[i]
        else:
            out[k] = (z[i] * a[j] + z[j] * a[i]) + (pz[i] * n[j] + pz[j] * n[i])
    for k, i, j in dl_entries:
        out[k] = z[i] * r[j]
    for k, i, j in dq_entries:
        out[k] = z[i] * (abs(n[j]) * r[j])
    return out


def planar_theta_indices(structure: RegressorStructure) -> tuple:
    """Positions in theta of the 3-DOF parameters theta1..theta8 of :data:`.params.THETA_NAMES`
    (m - X_udot, m - Y_vdot, Iz - N_rdot, -X_u|u|, -Y_v, -N_r, -Y_r, -N_v), for a set with the
    structure of :func:`.sixdof.sixdof_from_nps`."""
    return (structure.index("M", 0, 0), structure.index("M", 1, 1), structure.index("M", 5, 5),
            structure.index("D_q", 0, 0), structure.index("D_l", 1, 1), structure.index("D_l", 5, 5),
            structure.index("D_l", 1, 5), structure.index("D_l", 5, 1))
