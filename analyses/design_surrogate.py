"""The paper's route (issue 10 §4): Sobol samples on Dask, an MLP surrogate, SQP on it, its optimum on the model.

    python analyses/design_surrogate.py [--units 20] [--space tied|full] [--samples 128] [--workers 2] [--compare]
                                        [-o out/design_surrogate]

Prints the k-fold hold-out errors (MLP and GP), the surrogate optimum against the model at it (the paper's 1.94 %
analogue), its f1 on the k = 16 model, and the times; writes surrogate.json and samples.csv through outputs/.
--compare also runs the SQP on the model for the same problem (geometry free, k = 4, uncorrected).
"""

import argparse

from tsdtm_drake import progress
from tsdtm_drake.optimize.design.surrogate import run
from tsdtm_drake.outputs.io import write_csv, write_json


def main() -> None:
    """Module level stays import-safe: the Dask workers (spawned processes) import this file."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--units", type=int, default=20)
    parser.add_argument("--space", default="tied", choices=["tied", "full"])
    parser.add_argument("--samples", type=int, default=128)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--segments", type=int, default=4)
    parser.add_argument("--verify-segments", type=int, default=16)
    parser.add_argument("--compare", action="store_true")
    parser.add_argument("-o", "--output", default="out/design_surrogate")
    args = parser.parse_args()

    with progress.using(progress.Reporter()):
        out = run(args.units, samples=args.samples, segments=args.segments, verify_segments=args.verify_segments, workers=args.workers,
                  compare=args.compare, space=args.space)
    r = out["result"]
    print(write_json(f"{args.output}/surrogate.json", r))
    print(write_csv(f"{args.output}/samples.csv", out["samples"]))
    cv = r["cross_validation"]
    print(f"{args.space} space, {args.samples} samples: {r['sampling']['samples_per_s']:.3f} samples/s, failed {len(r['failed_samples'])}")
    for model in ("mlp", "gp"):
        print(f"{cv['folds']}-fold hold-out relative RMS, {model.upper()}:", {k: f"{100 * v:.2f} %" for k, v in cv[f"{model}_rel_rms"].items()},
              f"training {cv[f'{model}_train_s']:.1f} s")
    print(f"surrogate optimum: predicted f1 {r['surrogate_frequency_hz']:.5f} Hz, model {r['model_frequency_hz']:.5f} Hz "
          f"(relative error {100 * r['relative_error']:.3f} %); predicted mass {r['surrogate_mass_kg']:.2f} kg, model {r['mass_kg']:.2f} kg; "
          f"f1 on k = {args.verify_segments}: {r['verified'].get('frequencies_hz', [float('nan')])[0]:.5f} Hz; feasible on the model "
          f"{r['feasible_on_model']}; SNOPT {r['solver_status']}, {r['iterations']} major iterations, {r['solve_time_s']:.2f} s; "
          f"time including sampling {r['time_including_sampling_s']:.0f} s")
    print("design:", {k: round(v, 5) if isinstance(v, float) else v for k, v in r["design"].items()})


if __name__ == "__main__":
    main()
