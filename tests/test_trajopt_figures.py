"""The minimum-time profile figure draws the limits the motion rides: the bound on the winch's speed command beside
the reel speed (and the winch's own limit), the minimum tension, and the post-speed cap when one is set."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsdtm_drake.config import load_deployment
from tsdtm_drake.optimize.trajectory.collocation import Limits, reel_speed_limit


def _series(n: int = 50) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 30.0, n)
    ramp = np.minimum(t / 3.0, 1.0)
    return {"time": t, "s": 0.1 * t, "sd": 0.1 * ramp, "tension": 10.0 + t, "reel_speed": 0.19 * ramp, "command_speed": 0.191 * ramp,
            "motor_torque": 0.5 + 0.0 * t, "post_speed": 0.4 * ramp}


def _horizontal_levels(ax) -> list[float]:
    return [float(ln.get_ydata()[0]) for ln in ax.get_lines() if np.ptp(np.asarray(ln.get_ydata(), float)) == 0.0]


@pytest.mark.parametrize("post_cap", [None, 0.45])
def test_profile_figure_draws_its_limits(post_cap, tmp_path, monkeypatch):
    from tsdtm_drake.outputs import trajopt as figs

    drawn = {}

    def keep(fig, path):
        drawn["axes"] = fig.axes
        path.write_bytes(b"png")
        return path

    monkeypatch.setattr(figs, "save_figure", keep)
    bound = reel_speed_limit(load_deployment())
    lim = Limits(1.0, 2000.0, bound, 90.0, 0.05, post_cap, math.inf, True)
    figs.profile_figure(_series(), tmp_path / "p.png", "test", lim)
    _, reel, tension, post = drawn["axes"]
    w = load_deployment()["winch"]
    assert bound == pytest.approx(_horizontal_levels(reel)[0]) and bound < w["reel_radius_m"] * w["speed_limit_rad_s"]
    assert w["reel_radius_m"] * w["speed_limit_rad_s"] == pytest.approx(_horizontal_levels(reel)[1])
    assert _horizontal_levels(tension) == [pytest.approx(1.0)]
    assert _horizontal_levels(post) == ([] if post_cap is None else [pytest.approx(post_cap)])
    # without the profile's limits (the report section's call) the data's bound on the speed command is still drawn
    figs.profile_figure(_series(), tmp_path / "q.png", "test")
    assert _horizontal_levels(drawn["axes"][1])[0] == pytest.approx(bound)
