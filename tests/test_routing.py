"""The cables' routing to the winch (deployment/routing.py, data/reliability.json `routing`) and its capstan friction on
the full plant (deployment/friction.py) and the reduced plant (reliability/reduced.py): the guides each cable passes, the
capstan factor e^{-mu theta} of a route, and the pulley-snag fault acting through it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from tsdtm_drake.config import load_reliability
from tsdtm_drake.deployment.routing import ring_guides, ring_routing
from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import draw_sample, input_names, n_guides

RULE = load_reliability()["routing"]


def _frames(mech: Mechanism) -> list[np.ndarray]:
    return [mech.unit_frame(i, mech.spec.chord)[0] for i in range(mech.n_units)]


@pytest.fixture(scope="module")
def ring3() -> Mechanism:
    return Mechanism(RingSpec(units=3))


@pytest.mark.parametrize("units", [1, 3, 12, 13])
def test_each_cable_passes_the_posts_between_its_unit_and_the_winch_the_shorter_way(units):
    """Unit i's cable passes min(i, N - 1 - i) post guides (the data's tie way when equal), each turning it by the
    polygon's exterior angle 2 pi / N, and leaves its unit along the chord towards the first of them; every guide
    listed carries a cable, and the sample draws one guide_mu per guide."""
    mech = Mechanism(RingSpec(units=units))
    guides, routes = ring_routing(_frames(mech), RULE)
    assert guides == ring_guides(units, RULE) and len(guides) == n_guides(units)
    assert len(routes) == units
    for i, r in enumerate(routes):
        down, up = i, units - 1 - i
        assert len(r.guides) - 1 == min(down, up)
        assert r.way == (RULE["tie"] if down == up else "down" if down < up else "up")
        assert guides[r.guides[0]].kind == "exit" and guides[r.guides[0]].index == i
        posts = [guides[g].index for g in r.guides[1:]]
        assert posts == (list(range(i, 0, -1)) if r.way == "down" else list(range(i + 1, units)))
        for t in r.turns[1:]:
            assert abs(t - 2 * math.pi / units) < 1e-12
        R, _ = mech.unit_frame(i, mech.spec.chord)
        sense = -1.0 if r.way == "down" else 1.0
        assert np.allclose(r.exit_direction, sense * R[:, 0], atol=1e-15)
    assert {g for r in routes for g in r.guides} == set(range(len(guides)))
    names = input_names(2 * units, units)
    assert [n for n in names if n.startswith("guide_mu[")] == [f"guide_mu[{g}]" for g in range(len(guides))]


def test_the_routing_leaves_the_other_inputs_as_drawn_and_snags_a_guide():
    """guide_mu is drawn after every other ring, hinge and cable input, so they are as without it; pulley-snag's target
    is a guide."""
    data = load_reliability()
    plain = {**data, "inputs": {k: v for k, v in data["inputs"].items() if k != "guide_mu"}}
    for index in range(3):
        a, b = draw_sample(4, index, 24, 12, data=data), draw_sample(4, index, 24, 12, data=plain)
        assert {k: v for k, v in a.inputs.items() if not k.startswith("guide_mu")} == b.inputs
    from tsdtm_drake.reliability.inputs import Fault

    targets = {draw_sample(4, i, 24, 12, faults=(Fault.parse("pulley-snag:20"),)).fault("pulley-snag")[1] for i in range(60)}
    assert targets <= set(range(n_guides(12))) and max(targets) >= 12  # post guides are drawn too


def test_the_routing_capstan_factor_of_each_cable_is_e_to_the_mu_theta_of_its_route(ring3):
    """On the full plant's friction system, at a state where every cable slips fast (|v| >> v_r, tanh = +-1 to the
    bit), cable k leaves the structure with its winch tension times e^{-+mu theta_k}, theta_k = pi/2 (the exit turn
    from the TSDTM's vertical E-O-F run into the chord) + n_k 2 pi / N over its n_k post guides, with the sign of its
    slip: reeling in (the structural path shortening) the structure side has less tension, paying out more. A snagged
    guide multiplies its mu by K on every cable passing it."""
    from tsdtm_drake.reliability.plant import build_sample

    rng = np.random.default_rng(2)
    base = draw_sample(1, 0, 6, 3, scatter=False)
    mu = 0.03  # the nominal guide_mu (its median)
    assert all(base.inputs[f"guide_mu[{g}]"] == mu for g in range(n_guides(3)))
    for snag in (None, 3):  # guide 3: the post guide at post 1, passed by unit 1's cable only
        s = base if snag is None else replace(base, faults=(("pulley-snag", 20.0, snag),))
        dep = build_sample(ring3, s)
        root = dep.diagram.CreateDefaultContext()
        dep.parts.set_stowed(root)
        plant = dep.parts.plant
        pctx = plant.GetMyMutableContextFromRoot(root)
        fric = dep.parts.system.GetSubsystemByName("friction")
        fctx = fric.GetMyContextFromRoot(root)
        for _ in range(3):
            plant.SetVelocities(pctx, rng.normal(scale=5.0, size=plant.num_velocities()))
            poses, vels = fric.GetInputPort("body_poses").Eval(fctx), fric.GetInputPort("body_spatial_velocities").Eval(fctx)
            f = fric.routing_factors(poses, vels)
            for k, route in enumerate(fric.routes):
                pts = [poses[b].multiply(np.asarray(q)) for b, q in route.points]
                pv = [vels[b].translational() + np.cross(vels[b].rotational(), poses[b].rotation().multiply(np.asarray(q))) for b, q in route.points]
                dl = sum(float((b - a) @ (vb - va)) / np.linalg.norm(b - a) for a, b, va, vb in zip(pts[:-1], pts[1:], pv[:-1], pv[1:], strict=True))
                assert abs(dl) > 50 * fric.params.slip_reg
                posts = fric.params.routing[k].guides[1:]
                theta = [math.pi / 2] + [2 * math.pi / 3] * len(posts)
                mus = [mu] + [mu * (20.0 if g == snag else 1.0) for g in posts]
                want = math.exp(math.copysign(1.0, dl) * sum(m * t for m, t in zip(mus, theta, strict=True)))
                # the exit turn is the posed geometry's: the E-O-F run normal to the chord to the closure's ~1e-12
                assert abs(f[k] - want) < 1e-10 * want, (k, f[k], want)


def test_pulley_snag_acts_on_the_full_plant_of_one_unit():
    """A snag at the unit's exit guide (the one guide of a one-unit ring) raises the winch tension the springs need near
    lock-up by e^{mu (K - 1) pi/2} (the quasi-static balance: the structure needs the same tension, the winch pulls it
    through the capstan; 2.445 at mu 0.03, K 20) and locks later (the extra stretch (T_K - T) U / EA is reeled in first).
    Before the routing carried friction the snag did nothing (the pulley at O has no wrap): 61.98 s, 31.317 N either
    way. The peak is the approach's quasi-static tension plus its dynamics, which the capstan scales alike (the cable's
    slip does not reverse on the approach): 3 %, the share of the peak that is the approach's dynamic part."""
    from tsdtm_drake.reliability.runner import simulate_sample

    mech = Mechanism(RingSpec(units=1))
    s = draw_sample(1, 0, 2, 1, scatter=False)
    snag = replace(s, faults=(("pulley-snag", 20.0, 0),))
    a, _ = simulate_sample(mech, s)
    b, _ = simulate_sample(mech, snag)
    assert a["outcome"] == b["outcome"] == "locked"
    ratio = math.exp(0.03 * 19.0 * math.pi / 2)
    assert abs(b["peak_tension_N"] / a["peak_tension_N"] - ratio) < 0.03 * ratio, (a["peak_tension_N"], b["peak_tension_N"])
    assert b["time_s"] >= a["time_s"] + 0.01 - 1e-9, (a["time_s"], b["time_s"])


def _full_run(mech: Mechanism, sample) -> dict:
    """The full plant's run of a sample: its lock-up, latch times per hinge (unit-major), per-cable peak tension."""
    from tsdtm_drake.deployment.run import simulate
    from tsdtm_drake.reliability.plant import build_sample

    dep = build_sample(mech, sample)
    sim = simulate(dep, False, progress=False)
    _, T = sim.log("tension")
    return {"lockup": dict(sim.final.events)["lockup"], "latch_times": np.array(sim.final.latch_times),
            "units": np.array([h.unit for h in dep.parts.hinges]), "peak": T.max(axis=1), "config": dep.config, "plan": dep.plan}


@pytest.mark.slow
def test_a_snagged_exit_guide_makes_its_unit_close_last_on_both_plants(ring3):
    """The 3-unit ring (25 m, zero scatter, 2 x ~70 CPU s): without a snag every latch engages at one step on both
    plants. With pulley-snag:20 at unit 0's exit guide (mu x 20 over its pi/2 turn: its cable leaves the structure with
    0.39 of its winch tension against the others' 0.95 and 0.90) unit 0 closes last: its two latches engage after every
    other unit's, on the full plant (before the routing carried friction the snag changed nothing: all six at 228.77 s)
    and on the reduced plant (its cables' lags), and both name unit 0 as the last latch.

    Bounds, from the plants' steps and the reduced plant's one approximation. Lock-up time: the engagement is quantised
    to the step h on either plant and the reduced plant snaps straight over the next (2 h); and the reduced plant's
    cables carry their own units' need over the whole stroke (T_k = tau / f_k), where the full plant's collars share it
    while the units are coupled (one tension, N tau / sum f): its drum pulls sum 1/f_k against N^2 / sum f_k times tau,
    and the speed loop droops (r^2 / K) per newton of that (K the loop's gain), over the stroke: at most
    (r^2 / K) (sum 1/f - N^2 / sum f) tau_lock t_lock of cable, over the reel speed v at lock-up (tau_lock the
    structure's tension at lock, the stroke's largest). The snagged cable's peak tension: the quasi-static balance
    tau / f_0 on both (1 %, as on one unit: tests/test_reliability_reduced.py), plus the full plant's lock-up step, where
    the drum reels into chords that stop (k v h, k = EA / U at the deployed length)."""
    from tsdtm_drake.reliability.reduced import simulate_reduced

    h = 0.01
    base = draw_sample(1, 0, 6, 3, scatter=False)
    snag = replace(base, faults=(("pulley-snag", 20.0, 0),))
    full0, full1 = _full_run(ring3, base), _full_run(ring3, snag)
    red0, red1 = simulate_reduced(ring3, base), simulate_reduced(ring3, snag)
    for run in (full0["latch_times"], red0.latch_times):
        assert np.ptp(run) == 0.0  # one step
    units = full1["units"]
    for times in (full1["latch_times"], red1.latch_times):
        assert times[units == 0].min() > times[units != 0].max(), times
    assert full1["lockup"] > full0["lockup"] and red1.events["lockup"] > red0.events["lockup"]
    from tsdtm_drake.reliability.reduced import reduced_row

    row, _ = reduced_row(ring3, snag, False, load_reliability(), "reduced", False)
    assert row["unit"] == 0 == int(units[int(np.nanargmax(full1["latch_times"]))])  # runner.simulate_sample's last latch

    cfg, plan = full1["config"], full1["plan"]
    w = cfg.winch
    mu = 0.03
    f = np.array([math.exp(-20 * mu * math.pi / 2), math.exp(-mu * (math.pi / 2 + 2 * math.pi / 3)), math.exp(-mu * math.pi / 2)])
    tau_lock = float(full0["peak"][2]) * f[2]  # the nominal run's unit 2 (exit guide only): its structure side at lock-up
    v = min(cfg.sequence.speed, float(plan.profile[1][0]))
    droop = w.reel_radius**2 / w.speed_gain * (np.sum(1 / f) - 9 / np.sum(f)) * tau_lock * full1["lockup"]
    for red, full in ((red0, full0), (red1, full1)):
        assert abs(red.events["lockup"] - full["lockup"]) <= 2 * h + droop / v + 1e-9, (red.events["lockup"], full["lockup"], droop / v)
    k = cfg.cable.axial_stiffness / (plan.deployed_length + cfg.cable.routing_length)
    for red, full in ((red0, full0), (red1, full1)):
        peak = float(full["peak"].max())
        assert -0.01 * peak <= peak - red.peak_tension <= 0.01 * peak + k * v * h, (red.peak_tension, full["peak"])
    assert abs(full1["peak"][0] - tau_lock / f[0]) <= 0.01 * full1["peak"][0] + k * v * h
