"""The deployment sweep lands in one self-contained HTML file that carries a recorded Meshcat animation."""

from __future__ import annotations

import base64
import re

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.multibody.plant import load_plant
from tsdtm_drake.outputs import animate

# StaticHtml() inlines every Meshcat command as a base64 msgpack data URI fed to the viewer.
_COMMAND = re.compile(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)')


def _animation_tracks(html: str) -> list[int]:
    """Track count of each embedded set_animation command (0 for an empty recording)."""
    out = []
    for blob in _COMMAND.findall(html):
        raw = base64.b64decode(blob)
        if b"set_animation" not in raw[:24]:
            continue
        # msgpack array header right after the "animations" key: fixarray 0x90-0x9f or array16 0xdc.
        head = raw[raw.index(b"\xaaanimations") + 11 :]
        out.append(head[0] - 0x90 if 0x90 <= head[0] <= 0x9F else int.from_bytes(head[1:3], "big"))
    return out


def test_record_sweep_writes_self_contained_animation(tmp_path):
    path = tmp_path / "sweep.html"
    info = animate.record_sweep(Mechanism(RingSpec(units=3)), path, frames=6, duration=2.0)

    assert path.is_file() and info["path"] == str(path)
    assert info["frames"] == 6 and info["duration_s"] == 2.0
    html = path.read_text(encoding="utf-8")
    assert info["bytes"] == path.stat().st_size
    assert not re.search(r"<script[^>]*\bsrc=[\"']?https?:", html, re.IGNORECASE)
    # Exactly one animation, with at least one track per jointed body of the 3-unit ring.
    (tracks,) = _animation_tracks(html)
    assert tracks >= len(load_plant(Mechanism(RingSpec(units=3))).tree.joints)

    # The same scene with an emptied recording is the baseline the animation must add to.
    meshcat = animate._shared_meshcat()
    meshcat.DeleteRecording()
    meshcat.PublishRecording()
    baseline = meshcat.StaticHtml()
    assert _animation_tracks(baseline) == [0]
    assert len(html) > len(baseline)


def test_recordings_draw_tubes_thick_enough_to_see_and_keep_the_model():
    """The recording SDF draws every tube at least 1/250 of the ring's span thick; masses, inertias and joints are the model's."""
    from tsdtm_drake.multibody.sdf import generate_sdf

    mech = Mechanism(RingSpec(units=3, aperture=12.0))
    sdf = generate_sdf(mech, "constraint")
    thick = generate_sdf(mech, "constraint", visual_radius=animate.visual_radius(mech))
    assert animate.visual_radius(mech) == 12.0 / 250 > max(b.radius for b in mech.bodies.values())
    radii = [float(r) for v in re.findall(r"<visual name=\"v\">.*?</visual>", thick, re.S) for r in re.findall(r"<radius>([^<]+)</radius>", v)]
    assert len(radii) == len(mech.bodies) and min(radii) >= 12.0 / 250 - 1e-9
    strip = re.compile(r"<visual name=\"v\">.*?</visual>", re.S)
    assert strip.sub("", thick) == strip.sub("", sdf)  # nothing but the visuals changed
    a, b = load_plant(mech, sdf_text=sdf).plant, load_plant(mech, sdf_text=thick).plant
    assert a.num_positions() == b.num_positions()
    assert abs(a.CalcTotalMass(a.CreateDefaultContext()) - b.CalcTotalMass(b.CreateDefaultContext())) < 1e-12


def _projected(points, eye, target):
    """Points in the picture: (horizontal / (aspect tan half-fov), vertical / tan half-fov) per unit depth; +-1 = frame edge."""
    import math

    import numpy as np

    fwd = (target - eye) / np.linalg.norm(target - eye)
    right = np.cross(fwd, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, fwd)
    v = points - eye
    t = math.tan(animate._HALF_FOV)
    return (v @ right) / (v @ fwd) / (animate._ASPECT * t), (v @ up) / (v @ fwd) / t


def test_camera_frames_the_recorded_poses_centred_and_whole():
    """Default framing (all recordings): every tube end at stowed, half-way and deployed is inside the picture, the
    picture is centred both ways, and the tighter direction fills it to 1/margin (one tall unit and a flat 12-unit ring;
    the former bounding-box framing cut off the stowed unit's top and left the unit left of centre)."""
    import numpy as np

    for units in (1, 12):
        mech = Mechanism(RingSpec(units=units, aperture=25.0))
        pts = np.vstack([animate.tube_ends(mech, s) for s in (0.0, 0.5, 1.0)])
        eye, target = animate.camera_pose(pts, margin=1.1)
        x, y = _projected(pts, eye, target)
        assert max(np.abs(x).max(), np.abs(y).max()) < 1.0
        assert abs(x.max() + x.min()) < 1e-9 and abs(y.max() + y.min()) < 1e-9
        assert max(x.max(), y.max()) > 0.85  # ~1/1.1 at the binding edge


# What the Animations menu's time field does on a change (Meshcat: `time_scrubber.onChange(A => this.seek(A))`): a
# seek and nothing else, after the animation has loaded.
_USER_SEEK = """<script>(function(){let n=0;function go(){try{const a=viewer.animator;if(a.actions.length>0){a.pause();a.seek(%r);
n+=1;}}catch(e){}if(n<3){requestAnimationFrame(go);}}go();})();</script>
"""


def test_caption_follows_a_seek(tmp_path):
    """In headless Chromium: a 12 s sweep seeked to 9 s (as the time field does) is captioned 't = 9.0 s' and the
    stowing phase (the caption once read the mixer's clock, which a seek does not move: 't = 0.0 s', deploying)."""
    import subprocess

    import pytest

    from tsdtm_drake.outputs.snapshot import CHROMIUM_FLAGS, chromium

    exe = chromium()
    if exe is None:
        pytest.skip("no Chromium on PATH (apt-get install chromium)")
    html = tmp_path / "sweep.html"
    animate.record_sweep(Mechanism(RingSpec(units=1)), html, frames=7, duration=12.0)
    text = html.read_text(encoding="utf-8")
    assert animate.CAPTION_TIME_JS in text
    page = tmp_path / "seek.html"
    i = text.rfind("</body>")
    page.write_text(text[:i] + _USER_SEEK % 9.0 + text[i:], encoding="utf-8")
    dom = subprocess.run([exe, *CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000", "--dump-dom",
                          page.as_uri()], capture_output=True, text=True, timeout=180).stdout
    caption = re.search(r'id="tsdtm-caption"[^>]*>(.*?)</div>', dom, re.S)
    assert caption, "no caption in the rendered page"
    assert "t = 9.0 s" in caption.group(1) and "stowing" in caption.group(1), caption.group(1)
