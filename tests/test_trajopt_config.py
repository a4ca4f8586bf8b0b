"""trajopt.json as a frozen typed value: the same numbers as the file, a bad entry named by its key, and no module of
the trajectory pipeline reading the file by string keys."""

from __future__ import annotations

import ast
import copy
import dataclasses
from pathlib import Path

import pytest

from tsdtm_drake.config import load_trajopt
from tsdtm_drake.errors import InputError
from tsdtm_drake.optimize.trajectory.config import TrajoptConfig, trajopt_config

PIPELINE = Path(__file__).resolve().parent.parent / "tsdtm_drake" / "optimize" / "trajectory"


def test_the_view_holds_the_files_numbers():
    raw, cfg = load_trajopt(), trajopt_config()
    lim, col = raw["limits"], raw["collocation"]
    assert cfg.limits.min_tension == lim["min_tension_N"] and cfg.limits.max_tension == lim["max_tension_N"]
    assert cfg.limits.lockup_speed == lim["lockup_speed_rad_s"] and cfg.limits.continuous_start is lim["continuous_start"]
    assert cfg.limits.reel_speed_margin == lim["reel_speed_margin"] and cfg.limits.motor_torque_margin == lim["motor_torque_margin"]
    assert (cfg.collocation.knots, cfg.collocation.min_step, cfg.collocation.max_step) == (col["knots"], col["min_step_s"], col["max_step_s"])
    assert cfg.collocation.solver == col["solver"] and cfg.toppra.gridpoints == raw["toppra"]["gridpoints"]
    assert cfg.full_coordinate.knots == raw["full_coordinate"]["knots"]
    assert cfg.full_coordinate.major_iterations == raw["full_coordinate"]["major_iterations"]
    assert cfg.replay.after_lock == raw["replay"]["after_lock_s"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.collocation.knots = 3  # type: ignore[misc]


@pytest.mark.parametrize("section,key,value", [("collocation", "knots", 2), ("collocation", "solver", "cplex"),
                                               ("limits", "reel_speed_margin", 1.5), ("limits", "min_tension_N", 0.0),
                                               ("limits", "continuous_start", "yes"), ("toppra", "gridpoints", 10.5),
                                               ("full_coordinate", "baumgarte_rate_1_s", float("nan")), ("replay", "after_lock_s", None)])
def test_a_bad_entry_is_named_by_its_key(section, key, value):
    raw = copy.deepcopy(load_trajopt())
    raw[section][key] = value
    with pytest.raises(InputError) as e:
        TrajoptConfig.from_dict(raw)
    assert e.value.parameter == f"trajopt.json:{section}.{key}"
    del raw[section][key]
    with pytest.raises(InputError, match="missing"):
        TrajoptConfig.from_dict(raw)


def test_only_the_config_module_reads_the_file():
    readers = []
    for path in PIPELINE.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Name) and node.id == "load_trajopt" and path.name != "config.py":
                readers.append(path.name)
    assert readers == []
