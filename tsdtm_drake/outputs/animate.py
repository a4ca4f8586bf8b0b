"""Kinematic deployment sweep recorded with Drake's MeshcatVisualizer into one self-contained HTML file: the planar families'
Mechanism (closure solve) and the double-ring truss (closed form)."""

from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatParams, MeshcatVisualizer, MeshcatVisualizerParams, Rgba

from tsdtm_drake.errors import InputError
from tsdtm_drake.model.families.double_ring import DoubleRing
from tsdtm_drake.model.mechanism import Mechanism
from tsdtm_drake.multibody.plant import load_plant
from tsdtm_drake.outputs.io import write_text

_meshcat: Meshcat | None = None
VISUAL_RADIUS_FRACTION = 1 / 250  # recordings draw tubes at least this fraction of the span thick (25 m ring: 0.1 m), else 20 mm
                                   # tubes on a 25 m ring are a hair on screen; masses and stiffness keep the true radius


def visual_radius(mech: Mechanism) -> float:
    """The radius a recording draws a tube with: the true one or VISUAL_RADIUS_FRACTION of the span, whichever is larger."""
    span = mech.spec.aperture if mech.n_units >= 3 else mech.spec.chord
    return max(max(b.radius for b in mech.bodies.values()), VISUAL_RADIUS_FRACTION * span)



def _shared_meshcat() -> Meshcat:
    """One headless Meshcat server per process: starting a server (thread + port) is the costly part."""
    global _meshcat
    if _meshcat is None:
        # localhost only: nobody needs to connect, the result is read back through StaticHtml(). Drake announces the
        # server ("INFO:drake:Meshcat listening for connections at ...") on stderr: nobody is meant to connect, so
        # that line is held back (Drake's log level raised for the construction only; warnings still show).
        drake_log = logging.getLogger("drake")
        level = drake_log.level
        drake_log.setLevel(max(logging.WARNING, level))
        try:
            _meshcat = Meshcat(MeshcatParams(host="localhost"))
        finally:
            drake_log.setLevel(level)
    return _meshcat


def tube_ends(mech: Mechanism, s: float) -> np.ndarray:
    """World positions of both ends of every drawn tube at deployment fraction s (post 0 fixed, as the plant welds
    it), as the SDF draws them: a link from its origin along its x axis, a post along its z axis about its centre
    of mass, a collar along its z axis about its origin."""
    out = []
    for name, pose in mech.poses(s, anchor="base").items():
        b = mech.bodies[name]
        if b.kind == "link":
            out += [pose.p, pose.p + pose.R[:, 0] * b.length]
        else:
            mid = pose.p + pose.R[:, 2] * (b.com[2] if b.kind == "post" else 0.0)
            out += [mid - pose.R[:, 2] * b.length / 2, mid + pose.R[:, 2] * b.length / 2]
    return np.array(out)


_VIEW = np.array([0.55, -0.65, 0.52])  # camera direction from the target: oblique, from above
_HALF_FOV = math.radians(75.0) / 2  # Meshcat's default vertical field of view
_ASPECT = 4 / 3  # the narrowest frame assumed (the snapshots' 1200 x 900; browser windows are wider)


def _view_axes() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(forward, right, up) unit vectors of the camera looking along -_VIEW with world z up."""
    fwd = -_VIEW / np.linalg.norm(_VIEW)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    return fwd, right, np.cross(right, fwd)


def camera_pose(points: np.ndarray, margin: float = 1.1) -> tuple[np.ndarray, np.ndarray]:
    """(eye, target) looking along -_VIEW at these world positions: the nearest eye at which every point lies inside
    the view's frustum (vertical field _HALF_FOV, horizontal _ASPECT times wider) with the picture centred in both
    directions, then `margin` times as far. (Aiming at the bounding box's centre does not centre a perspective
    picture: the near end of a tall stowed unit was cut off; a bounding sphere frames a flat ring loosely.)"""
    pts = np.asarray(points, dtype=float)
    fwd, right, up = _view_axes()
    depth = pts @ fwd
    axes = ((up, math.tan(_HALF_FOV)), (right, _ASPECT * math.tan(_HALF_FOV)))
    tight = math.inf
    for axis, tan in axes:
        # a point is inside when |x - x_eye| <= tan (depth - depth_eye): tight against the extreme point on each side
        x = pts @ axis
        tight = min(tight, -(float(np.max(x - tan * depth)) + float(np.max(-x - tan * depth))) / (2 * tan))
    eye_depth = tight - (margin - 1) * max(float(np.mean(depth)) - tight, 1.0)
    lateral = []
    for axis, _ in axes:  # centre the picture at that depth: the lateral eye offset where both sides reach equally far
        x, lo, hi = pts @ axis, float(np.min(pts @ axis)), float(np.max(pts @ axis))
        for _ in range(60):  # bisection: the right side's reach falls and the left's grows with the offset
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if np.max((x - mid) / (depth - eye_depth)) > np.max((mid - x) / (depth - eye_depth)) else (lo, mid)
        lateral.append(0.5 * (lo + hi))
    eye = lateral[0] * up + lateral[1] * right + eye_depth * fwd
    return eye, eye + (float(np.mean(depth)) - eye_depth) * fwd


def _set_camera(meshcat: Meshcat, mech: Mechanism | None, points: np.ndarray | None = None, margin: float = 1.1) -> None:
    """Frame `points` (world positions the recording will show; default: the tube ends at stowed, half-way and
    deployed) with camera_pose."""
    pts = points if points is not None else np.vstack([tube_ends(mech, s) for s in (0.0, 0.5, 1.0)])
    meshcat.SetCameraPose(*camera_pose(pts, margin))
    meshcat.SetProperty("/Background/<object>", "top_color", [0.93, 0.95, 0.98])
    meshcat.SetProperty("/Background/<object>", "bottom_color", [0.62, 0.68, 0.76])


def frame_camera(meshcat: Meshcat, mech: Mechanism, points: np.ndarray, margin: float = 1.25) -> None:
    """Point the camera at the centre of these world positions (e.g. a plant's body origins), far enough to see them all
    (the default margin leaves room for the tubes beyond their origins)."""
    _set_camera(meshcat, mech, np.asarray(points), margin)


def prepare_meshcat(mech: Mechanism | None, points: np.ndarray | None = None, margin: float = 1.1) -> Meshcat:
    """The shared headless Meshcat, cleared, without grid and axes, camera framing this ring (or `points`, world positions)."""
    meshcat = _shared_meshcat()
    # The server outlives each call: clear the previous scene and animation so recordings never mix.
    meshcat.Delete()
    meshcat.DeleteRecording()
    meshcat.SetProperty("/Grid", "visible", False)
    meshcat.SetProperty("/Axes", "visible", False)
    _set_camera(meshcat, mech, points, margin)
    return meshcat


def sweep_fraction(t: float, duration: float) -> float:
    """The recordings' deployment fraction at time t: s = (1 - cos(2 pi t / duration)) / 2 (stowed at 0 and duration)."""
    return 0.5 * (1.0 - math.cos(2.0 * math.pi * t / duration))


def _check_sweep(frames, duration) -> None:
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 3:
        raise InputError("frames", f"must be an integer >= 3 (stowed, deployed, stowed), got {frames}")
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise InputError("duration", f"must be a finite number > 0, got {duration}")


def record_positions(builder, scene_graph, plant, positions, points: np.ndarray, path: str | Path, title: str, frames: int,
                     duration: float) -> dict:
    """The sweep recording of any plant: `positions(s)` (the plant's q at deployment fraction s) at `frames` instants evenly
    spaced over [0, duration], s = sweep_fraction(t), recorded by a MeshcatVisualizer added to `builder` (which holds the
    finalized `plant` and its `scene_graph`), the camera framing `points`; written as one captioned self-contained HTML."""
    meshcat = prepare_meshcat(None, points)
    params = MeshcatVisualizerParams(default_color=Rgba(0.7, 0.7, 0.7, 1.0))
    # The recording's frame rate is 1 / publish_period: keyframe k shows the pose at t_k = k duration / (frames - 1).
    period = duration / (frames - 1)
    params.publish_period = period
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, params)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)

    # Only the animation is wanted, not live updates to a browser nobody is watching.
    visualizer.StartRecording(set_transforms_while_recording=False)
    for k in range(frames):
        plant.SetPositions(plant_context, positions(sweep_fraction(k * period, duration)))
        # The recorder files a publish under keyframe floor(time / period): at t_k itself the product rounds to k - 1 for
        # some k (13 of the default 60), which overwrote the previous keyframe. A quarter frame later is keyframe k under
        # floor and round alike; the keyframe's time, which the viewer plays, is k period.
        context.SetTime((k + 0.25) * period)
        diagram.ForcedPublish(context)
    visualizer.StopRecording()
    visualizer.PublishRecording()

    half = duration / 2
    text = label_recording(meshcat.StaticHtml(), title, [(0.0, half, "deploying, s: 0 -> 1"), (half, duration, "stowing, s: 1 -> 0")],
                           duration)
    out = write_text(path, text, "output")
    return {"path": str(out), "frames": frames, "duration_s": float(duration), "bytes": out.stat().st_size}


def record_sweep(mech: Mechanism, path: str | Path, frames: int = 60, duration: float = 12.0) -> dict:
    """Kinematic sweep stowed -> deployed -> stowed (no dynamics), recorded with Drake's MeshcatVisualizer and
    saved as one self-contained HTML (Meshcat.StaticHtml()).

    Frames are evenly spaced in time over [0, duration]; the deployment fraction follows
    s = (1 - cos(2 pi t / duration)) / 2, so the motion eases in and out at both ends (an odd frame count
    samples s = 1 exactly; the viewer interpolates between keyframes). The file is written atomically;
    an unwritable destination raises ``OutputError`` (CLI exit 4). Returns path, frames, duration_s, bytes.
    """
    _check_sweep(frames, duration)
    rp = load_plant(mech, closure="constraint", with_scene_graph=True, visual_radius=visual_radius(mech))
    ss = [sweep_fraction(duration * k / (frames - 1), duration) for k in range(frames)]
    points = np.vstack([tube_ends(mech, x) for x in sorted(set(ss))[:: max(1, frames // 12)] + [1.0]])
    title = f"{mech.spec.aperture:g} m / {mech.n_units} unit(s), {mech.spec.variant}: kinematic sweep (closure solve, no dynamics)"
    return record_positions(rp.builder, rp.scene_graph, rp.plant, rp.q_from_geometry, points, path, title, frames, duration)


def double_ring_visual_radius(dr: DoubleRing) -> float:
    """visual_radius's rule for the double ring: the true tube radius or VISUAL_RADIUS_FRACTION of its span."""
    span = dr.aperture if dr.units == dr.ring_units else dr.lengths["outer"]
    return max(dr.section.outer_diameter / 2, VISUAL_RADIUS_FRACTION * span)


def double_ring_hubs(dr: DoubleRing, s: float) -> dict[str, np.ndarray]:
    """The hubs' world positions at deployment fraction s as its plant places them: the closed form (model/families/double_ring.py)
    translated so that the base hub (welded to the world) stays at its deployed position (the closed form's hubs only translate)."""
    from tsdtm_drake.multibody.double_ring import DoubleRingModel

    base = DoubleRingModel(dr).base
    pos = dr.positions(dr.theta_at(s))
    shift = dr.deployed[base] - pos[base]
    return {h: p + shift for h, p in pos.items()}


def record_double_ring_sweep(dr: DoubleRing, path: str | Path, frames: int = 60, duration: float = 12.0) -> dict:
    """record_sweep for the double-ring truss: its Drake plant (multibody/double_ring.py, the base hub welded) posed by its closed
    form (DoubleRingModel.q at theta_at(s)) over the same sweep, hubs drawn as spheres. Returns what record_sweep returns."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
    from pydrake.systems.framework import DiagramBuilder

    from tsdtm_drake.multibody.double_ring import DoubleRingModel
    from tsdtm_drake.multibody.plant import DEFAULT_TIME_STEP

    _check_sweep(frames, duration)
    model = DoubleRingModel(dr)
    builder = DiagramBuilder()
    # discrete SAP, as DoubleRingModel.plant(): its loop closures are ball constraints; nothing is simulated here
    plant, scene_graph = AddMultibodyPlant(MultibodyPlantConfig(time_step=DEFAULT_TIME_STEP, discrete_contact_approximation="sap"), builder)
    Parser(plant).AddModelsFromString(model.sdf(visual_radius=double_ring_visual_radius(dr)), "sdf")
    plant.Finalize()
    ss = sorted({sweep_fraction(duration * k / (frames - 1), duration) for k in range(frames)})
    points = np.vstack([np.array(list(double_ring_hubs(dr, x).values())) for x in ss[:: max(1, frames // 12)] + [1.0]])
    what = "one module" if dr.units == 1 else "the ring"
    title = (f"{dr.aperture:g} m / {dr.ring_units}-bay double ring, {what}, {dr.variant}: "
             "kinematic sweep (closed form, no dynamics)")
    return record_positions(builder, scene_graph, plant, lambda s: model.q(plant, dr.theta_at(s)), points, path, title, frames, duration)


def label_recording(static_html: str, title: str, phases: list[tuple[float, float, str]], duration: float) -> str:
    """Meshcat StaticHtml with an on-screen caption: the title, what plays now (the phase whose [t0, t1) holds the
    animation time) and the time. The caption reads the playback time as Meshcat's player keeps it: the latest time
    of its animation actions (what its own progress display shows). A seek (the Animations menu's time field, or
    `viewer.animator.seek`) sets those without advancing the mixer's clock, so the caption follows play, pause,
    scrubbing and looping alike."""
    import json

    data = json.dumps({"title": title, "phases": phases, "duration": duration})
    overlay = (
        "<div id='tsdtm-caption' style='position:fixed;top:6px;left:8px;z-index:20;pointer-events:none;"
        "background:rgba(255,255,255,.88);padding:4px 10px;border-radius:4px;font:14px sans-serif;color:#111'></div>\n"
        "<script>(function(){const d=" + data + ";const el=document.getElementById('tsdtm-caption');"
        f"{CAPTION_TIME_JS}"
        "function tick(){let t=playbackTime();"
        "if(d.duration>0){t=((t%d.duration)+d.duration)%d.duration;}"
        "let now='';for(const p of d.phases){if(t>=p[0]&&t<p[1]){now=p[2];}}"
        "el.innerHTML='<b>'+d.title+'</b><br>'+now+' &nbsp; t = '+t.toFixed(1)+' s (Animations menu: play, pause, scrub)';"
        "requestAnimationFrame(tick);}tick();})();</script>\n")
    i = static_html.rfind("</body>")
    return static_html[:i] + overlay + static_html[i:] if i >= 0 else static_html + overlay


# The player's time: the latest of its actions' times (Meshcat's Animator.update shows the same in its progress
# field); 0 before the animation has loaded.
CAPTION_TIME_JS = ("function playbackTime(){try{const a=viewer.animator;"
                   "if(a.actions.length>0){return a.actions.reduce((m,x)=>Math.max(m,x.time),0);}}catch(e){}return 0;}")
