"""What a deployment run is made of and what it returns: the built Diagram (`Deployment`) and its result.

The types `run` builds and `metrics` reads, in a module of their own so that neither imports the other's.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import Diagram
from pydrake.systems.primitives import VectorLogSink

from tsdtm_drake.deployment.config import DeploymentConfig
from tsdtm_drake.deployment.diagram import DeploymentParts
from tsdtm_drake.deployment.kinematics import UnitKinematics
from tsdtm_drake.deployment.supervisor import DeploymentSupervisor
from tsdtm_drake.model.mechanism import Mechanism


@dataclass
class Deployment:
    """A built deployment Diagram: the plant parts, the supervisor, loggers and (optionally) a visualizer."""

    parts: DeploymentParts
    diagram: Diagram
    supervisor: DeploymentSupervisor
    loggers: dict[str, VectorLogSink]
    meshcat: object = None
    visualizer: object = None
    last_root: object = None  # the context of the last run, kept so a failed run can still be inspected
    fine: Deployment | None = None  # the lock-up window's Diagram, built identically with the fine plant step (window.py)
    hold: tuple = ()  # constraint ids that hold an engaged latch on this Diagram instead of parts.latches (the coarse step's welds)

    @property
    def latch_ids(self) -> tuple:
        """Per hinge, the constraint(s) an engaged latch activates on this Diagram."""
        return self.hold or self.parts.latches

    @property
    def mech(self) -> Mechanism:
        return self.parts.mech

    @property
    def config(self) -> DeploymentConfig:
        return self.parts.config

    @property
    def rp(self):
        return self.parts.rp

    @property
    def plan(self):
        return self.parts.plan


@dataclass
class DeploymentResult:
    summary: dict
    series: dict[str, np.ndarray]
    events: dict[str, float] = field(default_factory=dict)
    kinematics: UnitKinematics | None = None
    acc_where: np.ndarray | None = None  # kinematics samples where accelerations are compared
