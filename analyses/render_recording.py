"""Render a Meshcat HTML recording (deployment, replay, mode shapes) to PNG frames at chosen animation times.

    PYTHONPATH=. python analyses/render_recording.py RECORDING.html --times 0 10 20 32 -o DIR

Needs a Chromium-family browser on PATH (headless, software GL); without one it says so and writes nothing.
"""

from __future__ import annotations

import argparse

from tsdtm_drake.outputs.snapshot import render_frames


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("html")
    p.add_argument("--times", type=float, nargs="+", required=True, help="animation times, s")
    p.add_argument("-o", "--out", required=True, help="directory for frame_<t>s.png")
    p.add_argument("--size", type=int, nargs=2, default=(1200, 900), metavar=("W", "H"))
    p.add_argument("--load-ms", type=int, default=20000, help="time the page gets to load before each screenshot")
    a = p.parse_args()
    frames = render_frames(a.html, a.times, a.out, size=tuple(a.size), load_ms=a.load_ms)
    if frames is None:
        print("no Chromium on PATH: nothing rendered")
        return
    for f in frames:
        print(f)


if __name__ == "__main__":
    main()
