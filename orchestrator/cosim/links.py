"""Link effects on connections: transport delay, jitter and drops, in communication steps, seeded.

A link carries one *sample* per communication step k: the values its connections' sources hold when
the consumer is about to step (Gauss-Seidel: the latest outputs, some already at t_k+1; Jacobi: the
outputs at t_k). With a :class:`~.system.LinkEffect` the sample sent at step k

* is lost with probability ``drop_rate``;
* else arrives at step ``k + delay_steps + J_k``, where ``J_k`` is 0, or with probability
  ``jitter_probability`` uniform in 1 .. ``jitter_max_steps``;

and at every step the consumer's inputs hold the newest sample (by the step it was sent) that has
arrived: a sample overtaken by a newer one is never used, and while none has arrived yet (the first
``delay_steps`` steps, or after drops) the inputs hold the last value they had -- at the start the value
set at initialisation. Initialisation itself is not delayed.

The whole schedule of a run is drawn before its first step (:func:`link_schedule`; the random numbers
are drawn in one fixed order whatever the effect, so runs that differ in one effect share the others'
draws), and the step loop applies it (:class:`LinkChannel`): the connections from one instance to one
instance with one effect form one channel (one packet, dropped or delayed as a whole). With no effect
on any connection the step loop is generated exactly as without links (:mod:`.steploop`).
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .system import LinkEffect


class LinkSchedule(NamedTuple):
    """The fate of the sample sent at each step k = 0 .. n-1 of a run."""

    dropped: np.ndarray   # bool: the sample is lost
    extra: np.ndarray     # int: jitter steps beyond the transport delay (0 for most)
    arrival: np.ndarray   # int: the step at which it arrives (meaningless where dropped)
    held: np.ndarray      # int: the send step of the sample the consumer holds at step k (-1: the initial value)


def link_schedule(effect: LinkEffect, n: int) -> LinkSchedule:
    """The schedule of ``n`` steps of ``effect`` (deterministic in ``effect.seed``)."""
    rng = np.random.default_rng(effect.seed)
    u_drop, u_jitter = rng.random(n), rng.random(n)
    size = rng.integers(1, max(effect.jitter_max_steps, 1) + 1, n)
    dropped = u_drop < effect.drop_rate
    extra = np.where(u_jitter < effect.jitter_probability, size, 0) if effect.jitter_max_steps else np.zeros(n, int)
    steps = np.arange(n)
    arrival = steps + effect.delay_steps + extra
    held = np.full(n, -1)
    ok = ~dropped & (arrival < n)
    np.maximum.at(held, arrival[ok], steps[ok])
    return LinkSchedule(dropped, extra, arrival, np.maximum.accumulate(held) if n else held)


class LinkChannel:
    """One link in the step loop: the inputs at positions ``pos`` of one set call's stage.

    ``apply(k, stage)`` (once per step, after the stage is gathered): the stage's values are sample k,
    kept in a ring of the last ``delay_steps + jitter_max_steps + 1`` samples; the stage then gets the
    sample the schedule says has arrived last (or keeps holding the one before)."""

    def __init__(self, label: str, variables: list, effect: LinkEffect, pos, initial, n: int):
        self.label, self.variables, self.effect = label, list(variables), effect
        self.schedule = link_schedule(effect, n)
        self.pos = np.asarray(pos, dtype=np.intp)
        size = effect.delay_steps + effect.jitter_max_steps + 1
        self.ring = np.zeros((size, len(self.pos)), dtype=np.asarray(initial).dtype)
        self.hold = np.array(initial, copy=True)
        held = self.schedule.held
        new = np.flatnonzero(held != np.concatenate(([-1], held[:-1])))
        fresh = np.full(n, -1)
        fresh[new] = held[new] % size            # the ring row of the sample that arrives at step k
        self.fresh = fresh.tolist()               # read one int per step: a list is faster than numpy
        self.size = size

    def apply(self, k: int, stage) -> None:
        pos = self.pos
        self.ring[k % self.size] = stage[pos]
        row = self.fresh[k]
        if row >= 0:
            self.hold[:] = self.ring[row]
        stage[pos] = self.hold

    def report(self, steps: int) -> dict:
        """What the link did over the first ``steps`` steps (the steps a run made): samples sent,
        dropped, delayed (arrived at a later step than they were sent), late (jittered beyond the
        transport delay), overtaken (arrived after a newer one: never used), in flight at the end; steps
        at which the inputs held an older sample than the transport delay alone gives (stale), and the
        age of the held sample [steps] (mean, max; before the first arrival counted from step -1)."""
        s = self.schedule
        m = max(0, min(steps, len(s.held)))
        dropped, extra, arrival, held = s.dropped[:m], s.extra[:m], s.arrival[:m], s.held[:m]
        arrived = ~dropped & (arrival < m)
        used = np.zeros(m, bool)
        used[held[held >= 0]] = True
        age = np.arange(m) - held
        d = self.effect.delay_steps
        return {"link": self.label, "variables": self.variables,
                "delay_steps": d, "jitter_probability": self.effect.jitter_probability,
                "jitter_max_steps": self.effect.jitter_max_steps, "drop_rate": self.effect.drop_rate,
                "seed": self.effect.seed, "samples": m,
                "dropped": int(dropped.sum()),
                "delayed": int((~dropped & (arrival > np.arange(m))).sum()),
                "late": int((~dropped & (extra > 0)).sum()),
                "overtaken": int((arrived & ~used).sum()),
                "in_flight": int((~dropped & (arrival >= m)).sum()),
                "stale_steps": int((age > d).sum()),
                "age_mean_steps": float(age.mean()) if m else 0.0,
                "age_max_steps": int(age.max()) if m else 0}
