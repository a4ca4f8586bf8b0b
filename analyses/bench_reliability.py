"""CPU seconds per reliability sample and the samples per hour on 2 cores (issue 21, target <= 20 CPU s per 12-unit sample).

    python analyses/bench_reliability.py [--units 12] [--samples 3] [--seed 1] [--scatter 1] [--plant full|windowed] [--time-step H]

Runs `--samples` samples of the study with `--seed` serially in this process (reliability.runner.run_sample_task: the
mechanism rebuilt, the sample's plant built and simulated to lock-up plus the hold, the outcome classified) and prints,
per sample, its outcome, its simulated end time and its process CPU seconds, then the mean CPU s per sample, the
simulated seconds per CPU second and the samples per hour two single-threaded workers would do (3600 * 2 / mean CPU s:
the samples are independent, so two workers scale by two when nothing else runs on the cores). Process CPU time is the
fair measure on a shared machine; wall time is printed beside it. --plant: data/reliability.json's plant (default its
study.plant); --time-step: the windowed plant's coarse step instead of its data's.
"""

import argparse
import time

from tsdtm_drake.model.mechanism import Mechanism, RingSpec
from tsdtm_drake.reliability.inputs import draw_sample
from tsdtm_drake.reliability.runner import run_sample_task, simulate_sample


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=12)
    ap.add_argument("--samples", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scatter", type=int, choices=[0, 1], default=1)
    ap.add_argument("--plant", default=None)
    ap.add_argument("--time-step", type=float, default=None)
    a = ap.parse_args()
    spec = RingSpec(units=a.units)
    mech = Mechanism(spec)
    n_h = len(mech.unit.topo["chord_hinges"]["nodes"]) * mech.n_units
    cpus, sims = [], []
    for i in range(a.samples):
        s = draw_sample(a.seed, i, n_h, mech.n_units, scatter=bool(a.scatter))
        w0 = time.perf_counter()
        if a.time_step is None:
            row, cpu = run_sample_task(spec, s, plant=a.plant)
        else:
            c0 = time.process_time()
            row, _ = simulate_sample(Mechanism(spec), s, plant=a.plant, time_step=a.time_step)
            cpu = time.process_time() - c0
        wall = time.perf_counter() - w0
        cpus.append(cpu)
        sims.append(row["end_time_s"])
        print(f"sample {i}: {row['outcome']:>15s}  lock-up {row['time_s']:.2f} s  end {row['end_time_s']:.2f} s  {cpu:.1f} CPU s  "
              f"{wall:.1f} wall s", flush=True)
    mean = sum(cpus) / len(cpus)
    print(f"plant {a.plant or 'study default'}" + ("" if a.time_step is None else f", coarse step {a.time_step:g} s"))
    print(f"{a.units} units: {mean:.1f} CPU s per sample (mean of {len(cpus)}), {sum(sims) / sum(cpus):.2f} simulated s per CPU s, "
          f"{2 * 3600 / mean:.0f} samples/hour on 2 cores; target <= 20 CPU s per 12-unit sample")


if __name__ == "__main__":
    main()
