"""`tsdtm geometry`, `sdf`, `mobility`, `animate`: the quick commands on the model."""

from __future__ import annotations

from tsdtm_drake.cli import spatial
from tsdtm_drake.cli.contract import OUT, _check_model_size, _print_json, _spec
from tsdtm_drake.errors import InputError


def cmd_geometry(args) -> None:
    from tsdtm_drake.model.envelope import storage

    if (dr := spatial.spatial_ring(args)) is not None:
        return spatial.geometry(args, dr)
    spec = _spec(args)
    d = storage(spec).as_dict()
    if args.json:
        _print_json(d)
        return
    print("link lengths (m): " + ", ".join(f"{k}={v:.4f}" for k, v in d.pop("link_lengths_m").items()))
    for k, v in d.items():
        print(f"{k:>26}: {v:.6g}")


def cmd_sdf(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.multibody.sdf import generate_sdf
    from tsdtm_drake.outputs.io import check_output_file, write_text

    if (dr := spatial.spatial_ring(args)) is not None:
        return spatial.sdf(args, dr)
    spec = _spec(args)
    check_output_file(args.output, OUT)
    mech = Mechanism(spec)
    if args.segments is not None:
        _check_model_size(mech, args.segments)
    if args.segments is None:
        text = generate_sdf(mech, args.closure)
    else:
        from tsdtm_drake.structure.elements import build_structure
        from tsdtm_drake.structure.sdf import structure_sdf

        text = structure_sdf(build_structure(mech, args.segments, args.boundary))
    path = write_text(args.output, text, OUT)
    kind = f"closure={args.closure}" if args.segments is None else f"structural, k={args.segments}, boundary={args.boundary}"
    print(f"wrote {path} ({len(text)} bytes, {kind})")


def cmd_mobility(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.multibody.mobility import mobility
    from tsdtm_drake.multibody.plant import load_plant

    if (dr := spatial.spatial_ring(args)) is not None:
        return spatial.mobility(args, dr)
    if not 0 <= args.at <= 1:
        raise InputError("--at", f"must lie in [0, 1], got {args.at:g}")
    spec = _spec(args)
    rep = mobility(load_plant(Mechanism(spec)), args.at)
    d = rep.as_dict()
    if args.json:
        _print_json({k: d[k] for k in ("bodies", "joints", "closures", "grubler", "numerical")} | d)
        return
    for k, v in d.items():
        print(f"{k:>26}: {v}")


def cmd_animate(args) -> None:
    from tsdtm_drake.model.mechanism import Mechanism
    from tsdtm_drake.outputs.animate import record_sweep
    from tsdtm_drake.outputs.io import check_output_file

    if (dr := spatial.spatial_ring(args)) is not None:
        return spatial.animate(args, dr)
    spec = _spec(args)
    check_output_file(args.output, OUT)
    info = record_sweep(Mechanism(spec), args.output)
    print(f"wrote {info['path']} ({info['bytes']} bytes, {info['frames']} frames)")
