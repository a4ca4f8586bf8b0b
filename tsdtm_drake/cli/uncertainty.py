"""`tsdtm uncertainty`: the distribution of f1 under the structural inputs' scatter (data/uncertainty.json)."""

from __future__ import annotations

from tsdtm_drake.cli.contract import OUT, _check_model_size, _finite_float, _int, _model_options, _print_json, _spec, _warn
from tsdtm_drake.errors import InputError


def cmd_uncertainty(args) -> None:
    from pathlib import Path

    from tsdtm_drake import progress
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.optimize.design.config import load_design_config
    from tsdtm_drake.outputs.io import check_output_dir, design_record, result_dir
    from tsdtm_drake.uncertainty.inputs import load_inputs
    from tsdtm_drake.uncertainty.run import Defaults, analyse, model_at, read_design_dir, with_scatter

    dflt = Defaults.load()
    inputs = load_inputs(args.inputs)
    method = dflt.method if args.method is None else args.method
    seed = dflt.seed if args.seed is None else args.seed
    segments = dflt.segments if args.segments is None else args.segments
    if segments < 1:
        raise InputError("--segments", f"must be >= 1, got {segments}")
    if seed < 0:
        raise InputError("--seed", f"must be >= 0, got {seed}")
    samples = args.samples
    if samples is not None and samples < (2 if method == "mc" else 8):
        raise InputError("--samples", f"must be >= {2 if method == 'mc' else 8} for --method {method}, got {samples}")
    if samples is not None and method == "first-order":
        raise InputError("--samples", "first order takes one evaluation and its gradient: no samples")
    if method == "mc" and samples is None:
        samples = dflt.mc_samples
    if method == "pce" and samples is not None and samples > 200:
        raise InputError("--samples", f"the chaos budget is at most 200 model evaluations, got {samples}")
    workers = dflt.workers if args.workers is None else args.workers
    if workers < 0:
        raise InputError("--workers", f"must be >= 0 (0: in this process), got {workers}")
    f_min = load_design_config().requirements.f_min_hz if args.f_min is None else args.f_min
    if not f_min > 0:
        raise InputError("--f-min", f"must be > 0 Hz, got {f_min:g}")
    if args.design is not None:
        spec, v, boundary, record = read_design_dir(args.design)
        args.warnings = []
    else:
        spec = _spec(args)
        boundary, record = None, None
        v = None
    if args.output is not None:
        check_output_dir(args.output, OUT)
    _check_model_size(Mechanism(spec), segments)
    _warn(args)
    with progress.using(progress.Reporter() if not args.json else progress.Silent()):
        if v is None:
            from tsdtm_drake.uncertainty.run import design_at_spec

            _, v = design_at_spec(spec, segments)
        model = with_scatter(model_at(spec, v, inputs, segments, boundary), args.scatter)
        an = analyse(model, method, seed, f_min, samples, workers or None, args.scheduler)
    r = an.result
    r["scatter"] = args.scatter
    r["design"] = design_record(spec)
    r["design_vector"] = [float(x) for x in v]
    if record is not None:
        r["design_source"] = str(args.design)
        r["design_mass_kg"] = record.get("mass_kg")
        r["design_verified_f1_hz"] = record.get("verified_frequency_hz")
    if args.output is not None:
        from tsdtm_drake.outputs.uncertainty import UNCERTAINTY_FILES, write_uncertainty_outputs

        out = Path(args.output)
        with result_dir(out, OUT, owns=UNCERTAINTY_FILES) as tmp:
            write_uncertainty_outputs(tmp, an, out)
    if args.json:
        _print_json(r)
        return
    ci = r.get("p_below_f_min_ci95")
    print(f"f1 ({method}, {r['model_evaluations']} model evaluations, k = {r['segments']}): mean {r['f1_mean_hz']:.6f} Hz, "
          f"std {r['f1_std_hz']:.3g} Hz, 1 % {r['f1_p1_hz']:.6f} Hz, 5 % {r['f1_p5_hz']:.6f} Hz")
    print(f"P(f1 < {f_min:g} Hz) = {r['p_below_f_min']:.4g}" + (f" (95 % interval {ci[0]:.4g} .. {ci[1]:.4g})" if ci else ""))
    if r.get("sobol_total"):
        top = sorted(r["sobol_total"].items(), key=lambda kv: -kv[1])[:5]
        print("largest total Sobol indices: " + ", ".join(f"{k} {x:.3f}" for k, x in top))
    print(f"wall {r['wall_time_s']:.1f} s, CPU {r['cpu_time_s']:.1f} s")
    if args.output is not None:
        print(f"wrote {r['files']['json']}")


def _add_uncertainty(sub) -> None:
    u = sub.add_parser("uncertainty", help="f1's distribution under joint and manufacturing scatter: Monte Carlo, polynomial chaos, first order",
                       epilog="Inputs and their distributions: tsdtm_drake/data/uncertainty.json (or --inputs FILE of the same form); "
                              "defaults there too. exit status: 0 done, 2 bad input (one line naming the option or the input), "
                              "3 a failed eigensolve, 130 interrupted. docs/uncertainty.md")
    _model_options(u)
    u.add_argument("--design", default=None, metavar="DIR", help="an optimize-design result folder (its design.json): that design, "
                                                                 "instead of the model options' ring at its baseline sections")
    u.add_argument("--method", default=None, choices=["mc", "pce", "first-order"], help="propagation (default: uncertainty.json, pce)")
    u.add_argument("--samples", type=_int, default=None, help="mc: samples (default 2000); pce: a fixed design size <= 200 instead of its rounds")
    u.add_argument("--seed", type=_int, default=None, help="random seed of the samples (default: uncertainty.json)")
    u.add_argument("--scatter", type=_int, default=1, choices=[0, 1], help="0: every input at its nominal value (default 1)")
    u.add_argument("--inputs", default=None, metavar="FILE", help="uncertain inputs JSON (default: tsdtm_drake/data/uncertainty.json)")
    u.add_argument("--segments", type=_int, default=None, help="elements per tube k (default: design.json segments.refine)")
    u.add_argument("--f-min", type=_finite_float, default=None, help="requirement f_min, Hz (default: design.json)")
    par = u.add_mutually_exclusive_group()
    par.add_argument("--workers", type=_int, default=None, help="Dask LocalCluster workers (default: uncertainty.json; 0 = in this process)")
    par.add_argument("--scheduler", default=None, metavar="ADDRESS", help="an existing Dask scheduler instead of a LocalCluster")
    u.add_argument("--json", action="store_true", help="one JSON object on stdout")
    u.add_argument("-o", "--output", default=None, help="output directory")
    u.set_defaults(func=cmd_uncertainty)
