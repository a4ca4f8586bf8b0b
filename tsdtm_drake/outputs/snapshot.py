"""Render a Meshcat HTML recording to PNG frames with headless Chromium, so a session without a browser can look at it.

Each frame is the recording with a small script appended that pauses Meshcat's animation player and seeks it to
the frame's time (the player's own `seek`), rendered by `chromium --headless --screenshot` (software GL). analyses/render_recording.py
is the command-line form. Chromium is
optional: without it `render_frames` returns None and writes nothing. Not used by the tests or the CLI.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from pathlib import Path

from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.outputs.io import write_text

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "chrome")
# no network, no first-run or background services, software WebGL (SwiftShader): renders Meshcat on a headless machine
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--use-gl=swiftshader", "--enable-unsafe-swiftshader")

# Meshcat loads the animation asynchronously (fetch of the embedded commands): wait for its actions, then pause at time t.
# Seek a few frames running (the load may add actions late), then stop: each seek re-renders the scene, and a page that
# renders every frame makes software GL crawl through the whole virtual-time budget.
# The seek alone moves the picture and the caption (outputs.animate.label_recording reads the actions' times that seek
# sets); display_progress updates the Animations menu's time field to match.
_SEEK = """<script>(function(){const T=%r;let n=0;function hold(){try{const a=viewer.animator;if(a.actions.length>0){a.pause();a.seek(T);
a.display_progress(T);n+=1;}}catch(e){}if(n<5){requestAnimationFrame(hold);}}hold();})();</script>
"""


def chromium() -> str | None:
    """Path of a Chromium-family browser on PATH, or None."""
    for name in CHROMIUM_NAMES:
        found = shutil.which(name)
        if found:
            return found
    return None


def seek_html(static_html: str, t: float) -> str:
    """The recording's HTML with its animation paused at time t (s)."""
    script = _SEEK % float(t)
    i = static_html.rfind("</body>")
    return static_html[:i] + script + static_html[i:] if i >= 0 else static_html + script


def render_frames(html: str | Path, times: list[float], out_dir: str | Path, size: tuple[int, int] = (1200, 900),
                  load_ms: int = 20000, browser: str | None = None, retries: int = 2) -> list[Path] | None:
    """PNG screenshots of the recording `html` at these animation times, written to out_dir as frame_<t>s.png.
    None (nothing written) when no Chromium is available. `load_ms`: the (real) time Chromium gives the page before the
    screenshot; the animation is paused, so it only has to be long enough for the scene to load. (Chromium's
    --virtual-time-budget stalled here on a 12-unit ring's recording, whose animation is one 1.6 MB data URL.)"""
    exe = browser or chromium()
    if exe is None:
        return None
    src = Path(html)
    if not src.is_file():
        raise InputError("html", f"no recording at {src}")
    if not times:
        raise InputError("times", "need at least one animation time")
    text = src.read_text(encoding="utf-8")
    out = Path(out_dir)
    timeout_s = load_ms / 1000.0 + 60.0
    written = []
    with tempfile.TemporaryDirectory(prefix="tsdtm-snap-") as tmp:
        for i, t in enumerate(times):
            page = write_text(Path(tmp) / "frame.html", seek_html(text, t))
            png = out / f"frame_{t:07.2f}s.png"
            png.parent.mkdir(parents=True, exist_ok=True)
            shot = Path(tmp) / "shot.png"
            for attempt in range(1 + retries):  # headless Chromium on a loaded machine now and then stalls: a fresh profile, again
                cmd = [exe, *CHROMIUM_FLAGS, f"--user-data-dir={Path(tmp) / f'profile{i}-{attempt}'}", f"--window-size={size[0]},{size[1]}",
                       f"--timeout={int(load_ms)}", f"--screenshot={shot}", page.as_uri()]
                try:
                    subprocess.run(cmd, capture_output=True, timeout=timeout_s, check=False)
                    break
                except subprocess.TimeoutExpired as e:
                    if attempt == retries:
                        raise SolveError(f"chromium did not render t = {t:g} s of {src} within {timeout_s:g} s ({1 + retries} tries)") from e
            if not shot.is_file():
                raise InputError("html", f"chromium wrote no screenshot for t = {t:g} s ({exe})")
            shutil.move(shot, png)
            written.append(png)
    return written
