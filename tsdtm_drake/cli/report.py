"""`tsdtm report`: every section on one design."""

from __future__ import annotations

from tsdtm_drake.cli import spatial
from tsdtm_drake.cli.contract import OUT, _family, _spec, load_catalog
from tsdtm_drake.errors import InputError


def cmd_report(args) -> None:
    from tsdtm_drake.outputs.io import check_output_dir
    from tsdtm_drake.outputs.report import ReportOptions, run_report, select
    from tsdtm_drake.outputs.report.registry import for_family
    from tsdtm_drake.outputs.report.sections.spatial import spatial_only

    check_output_dir(args.output, OUT)
    ring = spatial.spatial_ring(args)  # a spatial family's design (its own angles: the lattice's are refused), else None
    if ring is None:
        _family(args)  # an unknown family fails first, naming --family
    select(args.only)  # an unknown section name fails before anything runs
    if args.workers < 1:
        raise InputError("--workers", f"must be >= 1, got {args.workers}")
    if args.modes < 1:
        raise InputError("--modes", f"must be >= 1, got {args.modes}")
    if args.segments is not None and args.segments < 1:
        raise InputError("--segments", f"must be >= 1, got {args.segments}")
    if args.speed is not None and args.speed <= 0:
        raise InputError("--speed", f"must be > 0 m/s, got {args.speed:g}")
    if ring is not None:  # every section: its double-ring form, or the reason it does not apply (a status)
        spatial_only(args.only)
        only, design = args.only, ring
    else:
        only = for_family(args.only, args.family, load_catalog().defaults.topology)  # another family: the sections that run on any
        design = _spec(args)
    opts = ReportOptions(spec=design, segments=args.segments, modes=args.modes, speed=args.speed, recordings=not args.no_recordings)
    index = run_report(args.output, opts, only=only, cache_dir=args.cache, workers=args.workers, show_progress=not args.quiet)
    print(f"report: {index}")
