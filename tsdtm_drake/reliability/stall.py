"""The study's stall rule (data/reliability.json `outcomes`), one for both plants (reliability/runner.py's watch on the
full plant, reliability/reduced.py's checks on the reduced one).

Deploying, a run is stalled when over the last `stall_window` the motor torque stayed within `torque_limit_fraction`
of its limit at every check (the winch pulls as hard as it can) and the shortest cable shortened by less than the
larger of `stall_progress` and v_r `stall_window`, v_r the run's slip regularisation (`regularisation.slip_reg`, times
the run's factor on it). The second term tells the creep of a held ring from progress: the cable's slip through its
routing guides is its path's shortening, and below v_r their regularised capstan e^{-mu theta tanh(v / v_r)}
(deployment/friction.py) carries less than tanh(1) = 76 % of its Coulomb friction, so a ring the guides' Coulomb
friction would hold creeps on at a slip of order v_r (docs/reliability.md, 'Outcomes'). Both the creep and the bound
scale with v_r, so the outcome does not depend on the regularisation.
"""

from __future__ import annotations

import math
from collections import deque


class StallRule:
    """The stall rule's history and test: `update` at every check while deploying, `clear` in any other phase."""

    def __init__(self, outcomes: dict, torque_limit: float, slip_reg: float):
        self.window = float(outcomes["stall_window_s"])
        self.progress = max(float(outcomes["stall_progress_m"]), float(slip_reg) * self.window)
        self.at_limit = float(outcomes["torque_limit_fraction"]) * float(torque_limit)
        self._history: deque = deque()  # (time, shortest cable length, |motor torque|)

    def clear(self) -> None:
        self._history.clear()

    def update(self, t: float, length: float, torque: float) -> bool:
        """Record a check (time s, shortest cable length m, motor torque N m); True when the run is stalled."""
        h = self._history
        h.append((float(t), float(length), abs(float(torque))))
        while h and h[0][0] < t - self.window - 1e-9:
            h.popleft()
        full = h[-1][0] - h[0][0] >= self.window - 1e-9
        return full and all(x[2] >= self.at_limit for x in h) and h[0][1] - length < self.progress

    @property
    def torque(self) -> float:
        """The motor torque (N m, magnitude) at the last check."""
        return self._history[-1][2] if self._history else math.nan
