"""The winch's speed loop (deployment/rope.py): its droop under load, with and without the tension feed-forward."""

from __future__ import annotations

import pytest
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.systems.analysis import Simulator

from tsdtm_drake.deployment.rope import CableParams, CableRoute, RopeActuator, WinchParams

TENSION = 200.0  # N, held constant by the cable below
EA, FREE, SPAN = 1.0, 1e5, 1.0  # N, m, m: a cable so soft and long that reeling 5 mm changes its tension by 5e-8


def _rope(feedforward: float, time_step: float) -> RopeActuator:
    """One cable between two points of the world body (fixed span), its routing length set so that it carries TENSION:
    T = EA (e0 + p) / (FREE - p) with e0 = TENSION FREE / EA = 2e7 m: reeling p changes it by p (1 / e0 + 1 / FREE) of itself."""
    route = CableRoute(((0, (0.0, 0.0, 0.0)), (0, (SPAN, 0.0, 0.0))), FREE + TENSION * FREE / EA - SPAN)
    winch = WinchParams(reel_radius=0.05, inertia=0.05, torque_limit=100.0, speed_limit=4.0, speed_gain=500.0,
                        tension_feedforward=feedforward)
    return RopeActuator([route], CableParams(EA, 0.0), winch, [FREE], time_step)


def _fix(rope: RopeActuator, ctx, command: float) -> None:
    rope.GetInputPort("body_poses").FixValue(ctx, [RigidTransform()])
    rope.GetInputPort("body_spatial_velocities").FixValue(ctx, [SpatialVelocity.Zero()])
    rope.GetInputPort("speed_command").FixValue(ctx, [command])


@pytest.mark.parametrize("feedforward", [0.0, 0.5, 1.0])
def test_speed_loop_droop_under_a_constant_tension(feedforward):
    """The discrete (10 ms, implicit) speed loop reeling at a constant command under a constant cable tension settles at
    cmd - (1 - f) T r^2 / K: no droop with the whole feed-forward (f = 1), the proportional loop's 1 mm/s (10 % of the
    command) without it. The loop's time constant (J / r^2) / (K / r^2) is 0.1 ms, so 50 steps settle it to round-off;
    what remains is the tension's own change over the run (5 mm: 5e-8 of it), so the bound is 1e-6 of the droop."""
    h, cmd = 0.01, 0.01
    rope = _rope(feedforward, h)
    sim = Simulator(rope)
    ctx = sim.get_mutable_context()
    _fix(rope, ctx, cmd)
    total = float(rope.GetOutputPort("tension").Eval(ctx)[0])
    assert total == pytest.approx(TENSION, rel=1e-9)
    sim.AdvanceTo(50 * h)
    w = rope.rope_state(ctx).drum_speed
    r, K = rope.winch.reel_radius, rope.winch.speed_gain
    droop = TENSION * r**2 / K  # 1e-3 m/s
    assert cmd - w == pytest.approx((1.0 - feedforward) * droop, abs=1e-6 * droop)
    # the motor carries the cables' torque and holds the drum steady: tau = r T at the steady state
    tau = float(rope.GetOutputPort("motor_torque").Eval(ctx)[0])
    assert tau == pytest.approx(r * float(rope.GetOutputPort("tension").Eval(ctx)[0]), rel=1e-6)


def test_continuous_speed_loop_has_no_droop_with_the_feed_forward():
    """The continuous rope (time_step 0): at the commanded speed under load the drum's acceleration is zero with the whole
    feed-forward, and -T r^2 / J (the load uncompensated, K (cmd - w) = 0) without it."""
    for feedforward, expect in ((1.0, 0.0), (0.0, -TENSION * 0.05**2 / 0.05)):
        rope = _rope(feedforward, 0.0)
        ctx = rope.CreateDefaultContext()
        _fix(rope, ctx, 0.01)
        x = ctx.get_mutable_continuous_state_vector()
        x.SetAtIndex(1, 0.01)
        d = rope.EvalTimeDerivatives(ctx).CopyToVector()
        assert d[1] == pytest.approx(expect, abs=1e-9 * TENSION * 0.05**2 / 0.05)
