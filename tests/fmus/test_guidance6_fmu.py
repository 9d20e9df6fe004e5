"""The 3-D guidance FMU (fmus/guidance6) through FMI: its horizontal outputs are the 3-DOF guidance FMU's, bit
for bit, on the same track; the depth reference settles at the way-point depth."""

WPS = ((0.0, 0.0, 0.0), (100.0, 0.0, 8.0), (150.0, 100.0, 12.0), (50.0, 150.0, 3.0))


def _track(k):
    t = 0.5 * k
    return dict(x_m=1.2 * t, y_m=0.6 * t + 2.0 * (k % 3))


def test_horizontal_outputs_are_the_3dof_guidance_fmus(fmu_dirs, fmi_instance):
    p3 = {"n_waypoints": len(WPS)}
    p6 = {"n_waypoints": len(WPS)}
    for i, (x, y, z) in enumerate(WPS, start=1):
        p3.update({f"wp_x[{i}]": x, f"wp_y[{i}]": y})
        p6.update({f"wp_x[{i}]": x, f"wp_y[{i}]": y, f"wp_z[{i}]": z})
    g3 = fmi_instance(fmu_dirs["guidance"], "g3", **p3, **_track(0))
    g6 = fmi_instance(fmu_dirs["guidance6"], "g6", **p6, **_track(0))
    pairs = (("psi_d", "pos_d_yaw"), ("r_d", "rate_d_yaw"), ("rdot_d", "acc_d_yaw"), ("u_d", "rate_d_surge"),
             ("udot_d", "acc_d_surge"), ("v_d", "rate_d_sway"), ("wp_index", "wp_index"), ("finished", "finished"),
             ("psi_c", "psi_c"))
    depths = []
    for k in range(240):
        for g in (g3, g6):
            g.set(**_track(k))
            g.step()
        assert g3.get(*(a for a, _ in pairs)) == g6.get(*(b for _, b in pairs)), k
        depths.append(g6.get("pos_d_heave")[0])
        assert g6.get("pos_d_roll", "rate_d_roll", "acc_d_roll") == [0.0, 0.0, 0.0]
    assert 7.0 < max(depths) <= 8.0 and g6.get("wp_index")[0] == 1          # heading for way-point 1 at 8 m
