"""Random operating points of the 3-DOF controllers (imported by test_controllers.py and test_pd.py; pytest puts
this folder on ``sys.path``, the name is unique under tests/)."""


def random_point(rng) -> tuple[tuple, tuple]:
    """(desired, measured) for ``controller_step``, drawn from ``rng``: desired (psi_d, r_d, rdot_d, u_d, udot_d,
    v_d, vdot_d) [rad, rad/s, rad/s^2, m/s, m/s^2, m/s, m/s^2], measured (psi, u, v, r) [rad, m/s, m/s, rad/s]."""
    desired = (rng.uniform(-3, 3), rng.normal(0, 0.05), rng.normal(0, 0.01), rng.uniform(0.5, 2),
               rng.normal(0, 0.05), rng.normal(0, 0.2), rng.normal(0, 0.05))
    measured = (rng.uniform(-3, 3), rng.uniform(0.5, 2), rng.normal(0, 0.3), rng.normal(0, 0.05))
    return desired, measured
