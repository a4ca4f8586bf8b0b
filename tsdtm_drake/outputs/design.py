"""Files of a design optimisation: JSON, the baseline / optimum / paper table, convergence and Pareto plots."""

from __future__ import annotations

from pathlib import Path

from tsdtm_drake.outputs.io import ensure_dir, save_figure, write_csv, write_json, write_text

TABLE_KEYS = ("aperture_m", "units", "deployed_angle_deg", "frequency_hz", "mass_kg", "stowed_diameter_m", "stowed_height_m",
              "deployed_height_m", "paper_frequency_hz")


def table_markdown(rows: list[dict]) -> str:
    head = "| design | " + " | ".join(TABLE_KEYS) + " |\n|---|" + "---|" * len(TABLE_KEYS) + "\n"
    body = ""
    for r in rows:
        cells = []
        for k in TABLE_KEYS:
            v = r.get(k)
            cells.append("—" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v)))
        body += f"| {r['design']} | " + " | ".join(cells) + " |\n"
    return head + body


def convergence_figure(history: list[dict], path: Path, f_min: float | None = None, title: str | None = None) -> Path:
    """Mass and f1 per model evaluation of the SQP stages in `history`, the requirement f_min as a line, a dashed line where a
    stage on a finer model starts."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 1, figsize=(6, 5.5), sharex=True)
    ev = [h["eval"] for h in history]
    ax[0].plot(ev, [h["mass_kg"] for h in history], "-o", ms=3, label="mass of the evaluated design")
    ax[0].set_ylabel("mass (kg)")
    k0 = history[0].get("segments") if history else None
    ax[1].plot(ev, [h["f1_hz"] for h in history], "-o", ms=3, color="C1",
               label="f1 on the model optimised" + (f" (k = {k0} elements per tube)" if k0 is not None else ""))
    if f_min is not None:
        ax[1].axhline(f_min, color="C3", ls=":", lw=1.2, label=f"required f_min = {f_min:g} Hz")
    ax[1].set_ylabel("f1 (Hz)")
    ax[1].set_xlabel("model evaluation")
    starts = [h1 for h0, h1 in zip(history, history[1:], strict=False) if h1.get("segments") != h0.get("segments")]
    for n, h in enumerate(starts):  # a stage on a finer model (f1 there drops): where it starts
        for a in ax:
            a.axvline(h["eval"] - 0.5, color=f"{0.5 - 0.2 * n:g}", ls="--", lw=0.8,
                      label=None if a is ax[0] else f"from here the k = {h['segments']} model")
    handles, labels = [sum(x, []) for x in zip(*(a.get_legend_handles_labels() for a in ax), strict=True)]
    fig.legend(handles, labels, loc="lower center", ncol=2, fontsize=7, frameon=False)  # below the axes: none covers a curve
    fig.suptitle(title or "SQP convergence: mass and f1 per model evaluation", fontsize=10)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def pareto_figure(curves: dict[int, list[tuple[float, float]]], path: Path, limits: dict[int, float] | None = None,
                  title: str | None = None, achieved: dict[int, list[tuple[float, float]]] | None = None,
                  notes: list[str] | None = None, unaccepted: dict[int, list[tuple[float, float]]] | None = None) -> Path:
    """Minimum mass against f_min, one curve per N; `achieved` (f1 the design reaches, mass) as open markers,
    `limits` marks, per N, the best f1 an infeasible f_min reached (on the verification model), `notes` are printed
    in the plot (e.g. an N that does not fit the fairing at any sizing), `unaccepted` (f_min, mass) of the sized points
    the verification did not accept (f1 short of f_min or not converged) as crosses, off the curve."""
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 5))
    unaccepted = unaccepted or {}
    for n in sorted(set(curves) | set(unaccepted)):
        pts, color = curves.get(n, []), None
        if pts:
            line, = ax.plot([p[0] for p in pts], [p[1] for p in pts], "-o", ms=3, label=f"N = {n}")
            color = line.get_color()
            if achieved and achieved.get(n):
                ax.plot([p[0] for p in achieved[n]], [p[1] for p in achieved[n]], "o", mfc="none", color=color,
                        label=f"N = {n}: f1 the design reaches")
        if unaccepted.get(n):
            mark, = ax.plot([p[0] for p in unaccepted[n]], [p[1] for p in unaccepted[n]], "x", color=color,
                            label=f"N = {n}: sized, not accepted (f1 short or not converged)")
            color = mark.get_color()
        if pts and limits and n in limits:
            ax.axvline(limits[n], color=color, ls=":", label=f"N = {n}: best f1 reached, infeasible beyond")
    if notes:
        ax.text(0.02, 0.98, "\n".join(notes), transform=ax.transAxes, va="top", ha="left", fontsize=7)
    ax.set_xlabel("required f1 (Hz)")
    ax.set_ylabel("minimum mass (kg)")
    if title:
        ax.set_title(title, fontsize=9)
    if ax.get_legend_handles_labels()[0]:  # below the axes: inside, it would cover a curve
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2, frameon=False)
    fig.tight_layout()
    try:
        return save_figure(fig, path)
    finally:
        plt.close(fig)


def pareto_series(rows: list[dict]) -> dict:
    """What the Pareto plot draws from the rows (pareto_sweep's, or read back from CSV), per N: `curves` (f_min, mass)
    of the points that meet f_min on the verification model, `achieved` (f1 reached there, mass) of the same,
    `unaccepted` (f_min, mass) of the sized points it did not accept, `limits` the best f1 of an infeasible f_min,
    `notes` an N whose fixed geometry fits the fairing at no sizing; `ks` the k of the rows' f1_k<k>_hz columns."""
    import re

    keys = list(dict.fromkeys(k for r in rows for k in r))
    ks = sorted({k[len("f1_k"):-len("_hz")] for k in keys if re.fullmatch(r"f1_k\d+_hz", k)})
    curves: dict[int, list[tuple[float, float]]] = {}
    achieved: dict[int, list[tuple[float, float]]] = {}
    unaccepted: dict[int, list[tuple[float, float]]] = {}
    limits: dict[int, float] = {}
    notes: dict[int, str] = {}
    for r in rows:
        n, f = int(r["units"]), float(r["f_min_hz"])
        if str(r.get("meets_f_min_verified")) == "True":
            curves.setdefault(n, []).append((f, float(r["mass_kg"])))
            f_got = (float(r["f1_converged_hz"]) if r.get("f1_converged_hz") not in (None, "") else  # older rows: one k only
                     min(float(r[f"f1_k{k}_hz"]) for k in ks if r.get(f"f1_k{k}_hz") not in (None, "")))
            achieved.setdefault(n, []).append((f_got, float(r["mass_kg"])))
        elif m := re.search(r"best f1 reached ([0-9.eE+-]+) Hz", str(r.get("infeasible", ""))):
            limits[n] = max(limits.get(n, 0.0), float(m.group(1)))
        elif m := re.search(r"infeasible at any sizing: (.*?) \(", str(r.get("infeasible", ""))):
            notes[n] = f"N = {n}: {m.group(1)}, infeasible at any f_min"
        elif r.get("mass_kg") not in (None, ""):
            unaccepted.setdefault(n, []).append((f, float(r["mass_kg"])))
    return {"curves": curves, "achieved": achieved, "unaccepted": unaccepted, "limits": limits,
            "notes": [notes[n] for n in sorted(notes)], "ks": ks}


def write_pareto(rows: list[dict], csv_path: str | Path, png_path: str | Path) -> list[Path]:
    """The Pareto points (optimize/design/sweeps.pareto_sweep rows, or the same read back from CSV) as CSV and plot. A point is on a
    curve only when it meets f_min on the verification model (an open marker at the f1 it reaches there); a sized point
    the verification did not accept is a cross off the curve; an infeasible f_min gives, per N, the best f1 reached on
    the verification model (a dotted line); an N whose fixed geometry does not fit the fairing is named in the plot."""
    keys = list(dict.fromkeys(k for r in rows for k in r))
    ser = pareto_series(rows)
    ks = ser["ks"]
    geo = sorted({(float(r["aperture_m"]), float(r["deployed_angle_deg"])) for r in rows if r.get("aperture_m") not in (None, "")})
    fixed = all("fix" in str(r.get("geometry", "fixed")) for r in rows)
    title = ("; ".join(f"D = {a:g} m, angle {b:g} deg fixed" for a, b in geo) if fixed and geo else "geometry free per point")
    conv = any(r.get("f1_converged_hz") not in (None, "") for r in rows)
    title += (f", each point verified on f1 converged from k = {', '.join(ks)} up" if conv else f", each point verified on k = {', '.join(ks)}"
              ) if ks else ""
    return [write_csv(csv_path, [{k: r.get(k) for k in keys} for r in rows]),
            pareto_figure(ser["curves"], Path(png_path), ser["limits"], title, ser["achieved"], ser["notes"], ser["unaccepted"])]


def write_design_outputs(out_dir: str | Path, result: dict, rows: list[dict], history: list[dict] | None = None,
                         pareto: dict[int, list[tuple[float, float]]] | None = None, f_min: float | None = None,
                         title: str | None = None) -> list[Path]:
    """design.json, the table (.md, .csv), the convergence figure (`f_min` drawn, `title` over it) and a Pareto figure."""
    out = ensure_dir(out_dir)
    keys = list(dict.fromkeys(k for r in rows for k in r))  # rows carry different extras (paper values, L1)
    files = [write_json(out / "design.json", result)]
    if rows:  # a Pareto sweep has no baseline / optimum / paper table
        files += [write_text(out / "design_table.md", table_markdown(rows)),
                  write_csv(out / "design_table.csv", [{k: r.get(k) for k in keys} for r in rows])]
    if history:
        files.append(convergence_figure(history, out / "design_convergence.png", f_min, title))
    if pareto:
        files.append(pareto_figure(pareto, out / "design_pareto.png"))
        files.append(write_json(out / "design_pareto.json", {str(k): v for k, v in pareto.items()}))
    return files


def write_optimum_model(out_dir: str | Path, design, v, segments: int | None = None, modes: int = 3, record: bool = True) -> list[Path]:
    """The optimum v of `design` (optimize/design/model.RingDesign) as SDF (per-group tube sections, k elements per tube) and a
    Meshcat HTML of its lowest modes (mode 1 first), both from `optimize.design.sizing.resized_structure`. None: the
    verification model, the finer k of the pair its f1 is extrapolated from (2 x design.json segments.verify; the SQP's
    k when verify = 0)."""
    from tsdtm_drake.optimize.design.sizing import resized_structure
    from tsdtm_drake.structure.sdf import structure_sdf

    out = ensure_dir(out_dir)
    kv = design.config.segments.verify
    k = (2 * kv if kv else design.segments) if segments is None else segments
    st = resized_structure(design.geometry(v[0], v[1], None if k == design.segments else k).model, design.sizing(v))
    files = [write_text(out / "design_optimum.sdf", structure_sdf(st), "output")]
    if record:
        from tsdtm_drake.outputs.modal import record_modes

        title = f"design optimum: {v[0]:.2f} m / {design.units} units, per-group tubes"
        rec = record_modes(st.mech, out / "design_optimum_modes.html", modes, design.boundary, structure=st, title=title)
        files.append(Path(rec["path"]))
    return files
