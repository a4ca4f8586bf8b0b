"""The docs table of reliability studies: one row per study folder (its summary.json), in the order given.

    python analyses/reliability_results_table.py out/rel_nominal out/rel_cold ...

Prints a Markdown row per study: samples, lock-ups, P(lock-up) with its 95 % Clopper-Pearson interval, the outcomes,
the lock-up time p5 / p50 / p95, the peak tension, latch load and joint reaction p50 / p99 (on the reduced plant the
latch and joint values are its load model's), the CPU s of its samples, and the two inputs with the
largest rank correlation with the time and with the peak tension (docs/reliability.md, 'Results').
"""

import json
import sys
from pathlib import Path


def _top(sens: dict, key: str, n: int = 2) -> str:
    vals = {k: v for k, v in (sens.get(key) or {}).items() if v is not None}
    return ", ".join(f"`{k}` {v:+.2f}" for k, v in sorted(vals.items(), key=lambda kv: -abs(kv[1]))[:n]) or "—"


def _f(x, fmt: str) -> str:
    return "—" if x is None else format(x, fmt)


def main() -> None:
    print("| study | samples | locked | P(lock-up) [95 % CI] | outcomes | time p5 / p50 / p95 (s) | peak tension p50 / p99 (N) | "
          "latch load p50 / p99 (N) | joint reaction p50 / p99 (N) | CPU s | time: top ρ | tension: top ρ |")
    print("|---|---:|---:|---|---|---|---|---|---|---:|---|---|")
    for folder in sys.argv[1:]:
        d = json.loads((Path(folder) / "summary.json").read_text(encoding="utf-8"))
        lo, hi = d["p_lockup_ci95"]
        t, T = d["time_s"], d["peak_tension_N"]
        label = ", ".join([d["case"]] + list(d["faults"])) + (" (--cycle)" if d["cycle"] else "")
        outcomes = ", ".join(f"{k} {v}" for k, v in sorted(d["outcomes"].items()))
        times = " / ".join(_f(t.get(k), ".2f") for k in ("p5", "p50", "p95"))
        tensions = " / ".join(_f(T.get(k), ".1f") for k in ("p50", "p99"))
        latch, joint = (" / ".join(_f(d[q].get(k), ",.0f") for k in ("p50", "p99")) for q in ("peak_latch_load_N", "peak_joint_force_N"))
        print(f"| {label} | {d['samples']} | {d['lockups']} | {d['p_lockup']:.3f} [{lo:.3f}, {hi:.3f}] | {outcomes} | {times} | "
              f"{tensions} | {latch} | {joint} | {d['cpu_time_s']:.0f} | "
              f"{_top(d['sensitivity'], 'time_s')} | {_top(d['sensitivity'], 'peak_tension_N')} |")


if __name__ == "__main__":
    main()
