"""`tsdtm compare`: every ring family at one aperture, material, section, winch and speed (outputs/family_compare.py)."""

from __future__ import annotations

from tsdtm_drake.cli.contract import OUT, _finite_float, _int, _print_json, load_catalog, load_deployment


def cmd_compare(args) -> None:
    from pathlib import Path

    from tsdtm_drake import progress
    from tsdtm_drake.errors import InputError
    from tsdtm_drake.model.mechanism import RingSpec
    from tsdtm_drake.outputs.family_compare import COMPARE_FILES, CompareCase, compare_families, markdown, parse_units, write_compare
    from tsdtm_drake.outputs.io import check_output_dir, moved, result_dir

    cat = load_catalog()
    units = parse_units(args.units_per_family, cat.defaults.units if args.units is None else args.units)
    names = tuple(cat.families) if not args.families else tuple(dict.fromkeys(n.strip() for n in args.families.split(",") if n.strip()))
    for n in names:
        if n not in cat.spatial:  # a spatial family (data/units/spatial/) is compared when named
            cat.family(n)  # an unknown name fails here, naming --family
    if not names:
        raise InputError("--families", "names no family")
    if args.speed is not None and not args.speed > 0:
        raise InputError("--speed", f"must be > 0 m/s, got {args.speed:g}")
    if args.segments is not None and args.segments < 1:
        raise InputError("--segments", f"must be >= 1, got {args.segments}")
    ring = tuple(dict.fromkeys(n.strip() for n in (args.deploy_ring or "").split(",") if n.strip()))
    for n in ring:
        if n not in names or n in cat.spatial:
            planar = ", ".join(x for x in names if x not in cat.spatial)
            raise InputError("--deploy-ring", f"'{n}' is not a planar family of this comparison ({planar})")
    case = CompareCase(aperture=args.aperture, units=units, material=args.material, section=args.section, speed=args.speed,
                       segments=args.segments, deploy=not args.no_deploy, min_mass=args.min_mass, names=names, ring_deploy=ring)
    for n in names:  # every design is checked (aperture, material, section, buildable) before anything runs
        if n in cat.spatial:
            from tsdtm_drake.model.families.double_ring import DoubleRing

            DoubleRing(aperture=case.aperture, ring_units=units[n], material=case.material, section=case.section)
            continue
        RingSpec(aperture=case.aperture, units=units[n], material=case.material, section=case.section, topology=cat.family(n).topology)
    check_output_dir(args.output, OUT)
    with progress.using(progress.Reporter()):
        result = compare_families(case)
    with result_dir(args.output, OUT, owns=COMPARE_FILES) as tmp:
        files = write_compare(case, result, tmp)
    files = moved(files, tmp, args.output)
    if args.json:
        _print_json(result | {"files": {k: str(v) for k, v in files.items()}})
        return
    print(markdown(result), end="")
    print(f"wrote {Path(files['json'])}")


def add_compare_parser(sub) -> None:
    cat = load_catalog()
    speed = load_deployment()["simulation"]["speed_m_s"]
    c = sub.add_parser("compare", help="every ring family at one aperture, material, section, winch and speed: mass, stowed size, f1, "
                       "deployment times (a few minutes: one unit's deployment cycle per family)",
                       description=f"One row per ring family ({', '.join(cat.families)}; tsdtm_drake/data/units/) at the same aperture, "
                                   "material, tube section, winch and reel speed, with the paper's Table 3 and frequency table beside, "
                                   "labelled as quoted. The deployment columns are one unit of each planar family's ring, and the whole ring of a "
                                   "spatial family (the double ring; docs/families.md).")
    c.add_argument("--aperture", type=_finite_float, default=cat.defaults.aperture, help="deployed ring diameter D, m (default %(default)s)")
    c.add_argument("--units", type=_int, default=None, help=f"units N of every family's ring (default {cat.defaults.units})")
    c.add_argument("--units-per-family", nargs="+", default=None, metavar="FAMILY=N", help="N for a named family (overrides --units)")
    c.add_argument("--families", "--family", dest="families", default=None, metavar="A,B",
                   help=f"the families to compare: {', '.join(cat.families)} (default: all); spatial, compared when named: "
                        f"{', '.join(cat.spatial)}")
    c.add_argument("--material", default=None, help=f"tube material (default {cat.defaults.material})")
    c.add_argument("--section", default=None, help=f"tube section (default {cat.defaults.section})")
    c.add_argument("--speed", type=_finite_float, default=None, help=f"winch reel speed, m/s (default {speed:g})")
    c.add_argument("--segments", type=_int, default=None, help="elements per tube of the structural model (default data/structure.json)")
    c.add_argument("--deploy-ring", default=None, metavar="A,B", help="deploy the whole ring (every unit on the one winch) of these "
                   "planar families instead of one unit (minutes per family; docs/families.md)")
    c.add_argument("--no-deploy", action="store_true", help="skip the deployment runs (their columns null, with the reason)")
    c.add_argument("--min-mass", action="store_true", help="also size each family the optimiser can (optimize-design min-mass, "
                   "geometry fixed, f_min from data/design.json): minutes per family")
    c.add_argument("--json", action="store_true", help="one JSON object on stdout")
    c.add_argument("-o", "--output", required=True, help="output directory: " + ", ".join(
        ("compare.json", "compare.csv", "compare.md", "shapes.png", "bars.png")))
    c.set_defaults(func=cmd_compare)
