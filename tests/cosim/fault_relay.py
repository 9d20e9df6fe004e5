"""The AUV system with the fault relay (tests/cosim/fault_fmu) between controller and plant: imported by
test_reliability.py and test_proxyfmu.py (pytest puts this folder on ``sys.path``; the name is unique under tests/)."""
from auvcosim.orchestrator.auv.auv_system import auv_system
from auvcosim.orchestrator.auv.mission import MissionConfig
from auvcosim.orchestrator.cosim.master import Component, Connection, System


def fault_system(built_fmus, fault_fmu, fault, hang_seconds=0.01) -> System:
    """The 3-DOF system of a 10 s mission with tau_X, tau_Y, tau_N going controller -> fault relay -> plant
    (the relay last in the order), its ``fault`` starting at 5 s."""
    base = auv_system(MissionConfig(duration=10.0), built_fmus)
    names = [f"tau_{a}" for a in "XYN"]
    conns = [c for c in base.connections if not (c.start[0] == "controller" and c.end[0] == "plant")]
    conns += [Connection(("controller", n), ("fault", f"in{i}")) for i, n in enumerate(names, 1)]
    conns += [Connection(("fault", f"out{i}"), ("plant", n)) for i, n in enumerate(names, 1)]
    comp = Component("fault", str(fault_fmu), {"fault": fault, "fault_time": 5.0, "hang_seconds": hang_seconds})
    return System(base.components + (comp,), tuple(conns), base.order + ("fault",))
