"""The multi-rate lock-up window: a fine plant step around each latch engagement and release, a coarse one for the
bulk of the motion (deployment.json `window`, docs/deployment.md 'The lock-up window').

Two Diagrams are built identically but for the plant step (run.build_deployment); the run switches from one to the
other with Context.SetTimeStateAndParametersFrom (the plant's state, the latches' active status and parameters, the
rope's and the supervisor's state all move across) and merges their logs afterwards. The fine step comes from the plant:
it divides the coarse step and resolves the fastest lock-up mode, the latch on the plant's inertia along the hinge
(latch.latch_frequency) or the cables on the structure's mass along them (the explicit cable's stability bound,
diagram.explicit_step_limit, is omega h = 2 of that mode), at omega h <= window.omega_h.

The window opens, deploying, once the straightest chord's fold is below window.open_fold (and stays open to lock-up),
and in the re-tension before the release once a cable is taut again; it closes window.settle after lock-up (or after the release) once the cables are
slack (paying out the slack, or HOLD) or the latches released (STOW), on a step of the coarse grid. Outside it a
compliant latch that has rung down is held by a weld at its static fold under the hinge spring (diagram.held_fold), which is its fold while the
cable is slack: the coarse step does not resolve the latch's 170 rad/s, and SAP's near-rigid cap would soften it.
"""

from __future__ import annotations

import math

import numpy as np

from tsdtm_drake.deployment.closure import closure_frequency
from tsdtm_drake.deployment.diagram import DeploymentParts, cable_response, explicit_step_limit
from tsdtm_drake.deployment.latch import closure_jacobian, latch_frequency, resolving_step
from tsdtm_drake.deployment.supervisor import Phase, SupervisorState


def lockup_omega(parts: DeploymentParts) -> dict[str, float]:
    """Angular frequencies (rad/s) of the lock-up modes from the plant: the compliant latch's (none for the weld), the
    cables' on the structure's mass along them at its smallest (near lock-up) and, with compliant loop closures
    (closure.model) where window.resolve_closures, their stiffest mode (closure.closure_frequency; none for SAP's ball
    constraints)."""
    cfg = parts.config
    response = parts.rope.response if parts.rope.response is not None else cable_response(parts.mech, cfg)
    out = {"cable": 2.0 / explicit_step_limit(response, cfg.cable.axial_stiffness, cfg.cable.routing_length, parts.mech.n_units)}
    if parts.latch_springs:
        out["latch"] = float(latch_frequency(cfg.latch.rotational_stiffness, parts.rp, list(parts.hinges)).max())
    if parts.closures and cfg.window.resolve_closures:
        out["closure"] = closure_frequency(parts.rp, cfg.closure)
    return out


def fine_step(coarse: float, omega: float, omega_h: float) -> float:
    """The largest divisor coarse / n (n a whole number) at which omega h <= omega_h."""
    n = max(1, math.ceil(coarse / resolving_step(omega, omega_h) * (1 - 1e-12)))
    return coarse / n


def on_grid(t: float, step: float) -> bool:
    """t is a step of the grid k * step (to rounding)."""
    k = round(t / step)
    return abs(t - k * step) <= 1e-9 * max(step, abs(t))


class WindowRule:
    """When the run switches between the coarse (0) and the fine (1) Diagram, from the supervisor's decision."""

    def __init__(self, open_fold: float, settle: float, coarse: float):
        self.open_fold, self.settle, self.coarse = open_fold, settle, coarse

    def wants_fine(self, st: SupervisorState, t: float, taut: bool) -> bool:
        """`taut`: a cable carries tension (the re-tension has taken up the slack and loads the latched ring)."""
        if st.phase == Phase.DEPLOY:
            return bool(st.folds) and float(np.min(np.abs(st.folds))) < self.open_fold
        if st.phase == Phase.RETENSION:
            return taut
        anchor = st.event("release") if math.isfinite(st.event("release")) else st.event("lockup")
        # a latch is held by its weld at the springs' static fold only once the cables are slack (paying out the slack,
        # from the first step with no tension; HOLD) or released (STOW)
        return t < anchor + self.settle or st.phase == Phase.STOP or (st.phase == Phase.SLACK and taut)

    def switch(self, current: int, st: SupervisorState, t: float, taut: bool) -> bool:
        """Whether the run on Diagram `current` should hand over to the other one after the step that ended at t."""
        fine = self.wants_fine(st, t, taut)
        if current == 0:
            return fine
        if st.phase == Phase.DEPLOY:  # open until lock-up: a closure's projection at the opening may move the fold back over open_fold
            return False
        return not fine and on_grid(t, self.coarse)


def project_closures(rp, ctx, iterations: int = 3, rcond: float = 1e-9) -> float:
    """Put the plant's state in `ctx` back on its closures as the run enters the window: Gauss-Newton steps of the
    positions on the pins' mismatch (least-norm in the velocities, mapped to qdot), then the velocities onto the closure
    Jacobian's null space (rcond relative to its largest singular value). The coarse step's SAP regularisation lets the pins
    part by ~1e-5 m near the dead centre, and the fine step's near-rigid constraints (stiffness ~ 1 / h^2) would pull
    them together within one step, a force no mechanism applies. Off the dead centre only (the window opens at a fold
    of open_fold): there the closures lose a rank. Returns the mismatch left (m)."""
    plant = rp.plant
    for _ in range(iterations):
        wa, wb = rp.closure_points_from_poses(plant.get_body_poses_output_port().Eval(ctx))
        if not len(wa):
            return 0.0
        dv = np.linalg.lstsq(closure_jacobian(rp, ctx), (wb - wa).ravel(), rcond=rcond)[0]
        plant.SetPositions(ctx, plant.GetPositions(ctx) + plant.MapVelocityToQDot(ctx, dv))
    J = closure_jacobian(rp, ctx)
    v = plant.GetVelocities(ctx)
    plant.SetVelocities(ctx, v - np.linalg.lstsq(J, J @ v, rcond=rcond)[0])
    return rp.closure_residual(ctx)


def merge_logs(parts: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """One log from the logs of the Diagrams a run switched between, in the order (coarse, fine): (times, data rows) in
    time order; where both hold a sample at a switching time (the same state), the fine Diagram's."""
    times = np.concatenate([t for t, _ in parts])
    data = np.concatenate([d for _, d in parts])
    order = np.argsort(times, kind="stable")
    times, data = times[order], data[order]
    keep = np.ones(len(times), dtype=bool)
    keep[:-1] = np.diff(times) > 1e-9 * np.maximum(1.0, np.abs(times[1:]))
    return times[keep], data[keep]
