"""The paper's route: sample the design space, train a neural surrogate, SQP on it, check the optimum on the model.

* samples: scipy.stats.qmc Sobol points mapped into the design bounds (design.json; the wall is drawn
  between max(wall_min, od / (D/t)_max) and wall_max so every sample is manufacturable);
* evaluation with dask.distributed: a LocalCluster on this machine by default or an existing scheduler
  (`scheduler` address); a failed sample is recorded with its error, not fatal; progress on the active
  progress.py reporter;
* an sklearn MLPRegressor (tanh, standardised inputs and outputs) for f1, mass and the stowed envelope,
  its k-fold hold-out error beside a GaussianProcessRegressor's;
* SNOPT on the network (its gradient from the weights, `MLPSurrogate.predict_grad`), then the
  surrogate optimum evaluated on the model: the surrogate-vs-model error of f1 (the paper's 1.94 %
  analogue).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from tsdtm_drake import progress
from tsdtm_drake.distributed import dask_client
from tsdtm_drake.errors import InputError, SolveError
from tsdtm_drake.optimize.design.config import DesignConfig, load_design_config
from tsdtm_drake.optimize.design.model import N_GROUPS, VARIABLES, RingDesign, verify
from tsdtm_drake.optimize.design.sqp import Problem, ad_evaluator, solve

OUTPUTS = ("f1_hz", "mass_kg", "stowed_diameter_m", "stowed_height_m")


# ---- the design space ------------------------------------------------------------------------------
@dataclass(frozen=True)
class DesignSpace:
    """Coordinates the surrogate sees: 'full' = the 12 VARIABLES; 'tied' = aperture, angle and one outer diameter and
    wall shared by every group (4 variables: the paper's setting, geometry with the sections tied, is of this size)."""

    name: str
    names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    pairs: tuple[tuple[int, int], ...]  # (outer diameter, wall) column pairs

    def expand(self, x: np.ndarray) -> np.ndarray:
        """The full design vector(s) of x."""
        x = np.asarray(x, float)
        if self.name == "full":
            return x
        return np.concatenate([x[..., :2]] + [x[..., 2:4]] * N_GROUPS, axis=-1)


def design_space(design: RingDesign, name: str = "full") -> DesignSpace:
    lo, hi = design.bounds()
    if name == "full":
        return DesignSpace("full", VARIABLES, lo, hi, tuple((2 + 2 * g, 3 + 2 * g) for g in range(N_GROUPS)))
    if name == "tied":
        return DesignSpace("tied", VARIABLES[:2] + ("od_m", "wall_m"), lo[:4], hi[:4], ((2, 3),))
    raise InputError("space", f"must be full or tied, got '{name}'")


# ---- sampling ------------------------------------------------------------------------------------
def sample_designs(design: RingDesign, n: int, seed: int = 0, space: DesignSpace | None = None,
                   box: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """n Sobol points of the design space (rows in `space` coordinates, the full VARIABLES by default), or of a
    sub-box (lo, hi) of it (the infill rounds); walls drawn above od / (D/t)_max."""
    from scipy.stats import qmc

    if not (isinstance(n, int) and n >= 4):
        raise InputError("samples", f"must be an integer >= 4, got {n}")
    sp_ = design_space(design) if space is None else space
    lo, hi = (sp_.lo, sp_.hi) if box is None else box
    u = qmc.Sobol(len(lo), scramble=True, seed=seed).random(n)
    v = lo + u * (hi - lo)
    rmax = design.config.manufacturing.d_over_t_max
    for i_od, i_w in sp_.pairs:
        wmin = np.minimum(np.maximum(lo[i_w], v[:, i_od] / rmax), hi[i_w])
        v[:, i_w] = wmin + u[:, i_w] * (hi[i_w] - wmin)
    return v


def infill_box(space: DesignSpace, x: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """The box x / (1 + radius) .. x (1 + radius), clipped to the space's bounds (every variable is positive)."""
    return np.maximum(space.lo, x / (1 + radius)), np.minimum(space.hi, x * (1 + radius))


def evaluate_sample(v: np.ndarray, units: int, segments: int, spec_kw: dict | None = None, config: DesignConfig | None = None) -> dict:
    """Responses of one design on the model (a picklable task for a Dask worker); never raises."""
    try:
        from tsdtm_drake.model.mechanism import RingSpec

        spec = RingSpec(**{"units": units, **(spec_kw or {})})
        d = RingDesign(units, segments, spec=spec, config=config)
        r = d.responses(np.asarray(v, float), with_grad=False)
        return {"ok": True, "f1_hz": float(r.freq[0]), "mass_kg": r.mass, "stowed_diameter_m": float(r.envelope[0]),
                "stowed_height_m": float(r.envelope[1])}
    except Exception as e:  # a failed sample is data, not a crash of the whole run
        return {"ok": False, "error": f"{type(e).__name__}: {e}"}


def evaluate_serial(samples: np.ndarray, units: int, segments: int, **kw) -> list[dict]:
    return [evaluate_sample(v, units, segments, **kw) for v in samples]


def evaluate_dask(samples: np.ndarray, units: int, segments: int, scheduler: str | None = None, workers: int = 2,
                  processes: bool = True, show_progress: bool = True, **kw) -> tuple[list[dict], dict]:
    """Evaluate samples on a Dask cluster (LocalCluster with `workers` single-threaded workers unless `scheduler`); a stage of
    the active progress reporter unless `show_progress` is False."""
    from dask.distributed import as_completed

    t0 = time.perf_counter()
    with dask_client(workers, scheduler, processes) as client:
        futures = client.map(evaluate_sample, list(samples), units=units, segments=segments, pure=False, **kw)
        index = {f.key: i for i, f in enumerate(futures)}
        out: list[dict] = [{}] * len(futures)
        reporter = progress.current() if show_progress else progress.Silent()
        with reporter.stage("design samples", total=len(futures), unit="samples") as st:
            for fut in as_completed(futures):
                try:
                    out[index[fut.key]] = fut.result()
                except Exception as e:  # a worker died: record the sample as failed
                    out[index[fut.key]] = {"ok": False, "error": f"{type(e).__name__}: {e}"}
                st.advance()
        n_workers = len(client.scheduler_info().get("workers", {}))
    return out, {"wall_s": time.perf_counter() - t0, "workers": n_workers, "scheduler": scheduler or "LocalCluster"}


# ---- the network and its gradient ------------------------------------------------------------------
@dataclass
class MLPSurrogate:
    """Standardised-in, standardised-out sklearn MLPRegressor (tanh) with its exact input gradient.

    With `log` the network sees log x and predicts log y (positive quantities): frequencies and masses of
    tubes are close to power laws of the sizes, so they are nearly linear in logs.
    """

    model: object
    x_mean: np.ndarray
    x_std: np.ndarray
    y_mean: np.ndarray
    y_std: np.ndarray
    log: bool = False

    @classmethod
    def fit(cls, x: np.ndarray, y: np.ndarray, hidden: tuple[int, ...] = (32, 32), seed: int = 0, max_iter: int = 2000,
            log: bool = False) -> MLPSurrogate:
        import warnings

        from sklearn.exceptions import ConvergenceWarning
        from sklearn.neural_network import MLPRegressor

        if log:
            x, y = np.log(x), np.log(y)
        xm, xs = x.mean(axis=0), x.std(axis=0)
        xs = np.where(xs > 0, xs, 1.0)
        ym, ys = y.mean(axis=0), y.std(axis=0)
        ys = np.where(ys > 0, ys, 1.0)
        from threadpoolctl import threadpool_limits

        net = MLPRegressor(hidden_layer_sizes=hidden, activation="tanh", solver="lbfgs", max_iter=max_iter, alpha=1e-4, random_state=seed,
                           tol=1e-8)
        with threadpool_limits(1), warnings.catch_warnings():  # a small network: BLAS threads only contend (15x slower on 2 shared cores)
            warnings.simplefilter("ignore", category=ConvergenceWarning)  # an unconverged fit is judged by its hold-out error
            net.fit((x - xm) / xs, (y - ym) / ys)
        return cls(net, xm, xs, ym, ys, log)

    def predict(self, x: np.ndarray) -> np.ndarray:
        x = np.atleast_2d(np.asarray(x, float))
        u = np.log(x) if self.log else x
        y = self.model.predict((u - self.x_mean) / self.x_std).reshape(len(x), -1) * self.y_std + self.y_mean
        return np.exp(y) if self.log else y

    def predict_grad(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(y, dy/dx) at one point from the weights: tanh hidden layers, identity output (chained through the logs)."""
        x = np.asarray(x, float)
        a = ((np.log(x) if self.log else x) - self.x_mean) / self.x_std
        jac = np.diag(1.0 / self.x_std)
        w, b = self.model.coefs_, self.model.intercepts_
        for layer in range(len(w) - 1):
            z = a @ w[layer] + b[layer]
            a = np.tanh(z)
            jac = ((1.0 - a**2)[:, None] * w[layer].T) @ jac
        y = a @ w[-1] + b[-1]
        jac = self.y_std[:, None] * (w[-1].T @ jac)
        y = y * self.y_std + self.y_mean
        if self.log:  # d y / d x = y (d log y / d log x) / x
            y = np.exp(y)
            jac = y[:, None] * jac / x[None, :]
        return y, jac


def kfold_errors(x: np.ndarray, y: np.ndarray, folds: int = 5, seed: int = 0, hidden: tuple[int, ...] = (32, 32),
                 max_iter: int = 2000, log: bool = False) -> dict:
    """Hold-out relative RMS error per output of the MLP and of a GP baseline (k-fold)."""
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel
    from sklearn.model_selection import KFold

    pred_mlp, pred_gp = np.zeros_like(y), np.zeros_like(y)
    t_mlp = t_gp = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=ConvergenceWarning)  # an unconverged fit is judged by its hold-out error
        for tr, te in KFold(folds, shuffle=True, random_state=seed).split(x):
            t0 = time.perf_counter()
            pred_mlp[te] = MLPSurrogate.fit(x[tr], y[tr], hidden, seed, max_iter, log).predict(x[te])
            t1 = time.perf_counter()
            u, w = (np.log(x), np.log(y)) if log else (x, y)
            xm, xs = u[tr].mean(0), np.where(u[tr].std(0) > 0, u[tr].std(0), 1.0)
            kernel = ConstantKernel() * RBF(length_scale=np.ones(x.shape[1])) + WhiteKernel(1e-4)
            for j in range(y.shape[1]):
                gp = GaussianProcessRegressor(kernel, normalize_y=True, random_state=seed)
                from threadpoolctl import threadpool_limits

                with threadpool_limits(1):
                    gp.fit((u[tr] - xm) / xs, w[tr, j])
                p = gp.predict((u[te] - xm) / xs)
                pred_gp[te, j] = np.exp(p) if log else p
            t_gp += time.perf_counter() - t1
            t_mlp += t1 - t0

    def rel(p):
        return {name: float(np.sqrt(np.mean(((p[:, j] - y[:, j]) / y[:, j]) ** 2))) for j, name in enumerate(OUTPUTS[: y.shape[1]])}

    return {"folds": folds, "log": log, "mlp_rel_rms": rel(pred_mlp), "gp_rel_rms": rel(pred_gp), "mlp_train_s": t_mlp, "gp_train_s": t_gp}


# ---- SQP on the surrogate -------------------------------------------------------------------------
def solve_on_surrogate(sur: MLPSurrogate, design: RingDesign, f_min: float, v0: np.ndarray,
                       space: DesignSpace | None = None) -> tuple[np.ndarray, dict]:
    """min predicted mass s.t. predicted f1 >= f_min, predicted stowed envelope in the fairing, bounds and D/t (in `space`)."""
    from pydrake.solvers import MathematicalProgram

    from tsdtm_drake.optimize.snopt import solve_counted

    sp_ = design_space(design) if space is None else space
    lo, hi = sp_.lo, sp_.hi
    scale = np.abs(v0)
    dia, hgt = design.config.fairing.limits()
    prog = MathematicalProgram()
    z = prog.NewContinuousVariables(len(v0), "z")
    prog.AddBoundingBoxConstraint(lo / scale, hi / scale, z)
    rmax = design.config.manufacturing.d_over_t_max
    for i_od, i_w in sp_.pairs:
        prog.AddLinearConstraint(np.array([[scale[i_od], -rmax * scale[i_w]]]), [-np.inf], [0.0], [z[i_od], z[i_w]])
    m_ref = float(sur.predict(v0)[0, 1])

    def cost(zz):
        y, j = sur.predict_grad(zz * scale)
        return y[1] / m_ref, j[1] * scale / m_ref

    def con(zz):
        y, j = sur.predict_grad(zz * scale)
        g = np.array([y[0] / f_min - 1.0, 1.0 - y[2] / dia, 1.0 - y[3] / hgt])
        jac = np.vstack([j[0] / f_min, -j[2] / dia, -j[3] / hgt]) * scale[None, :]
        return g, jac

    prog.AddCost(ad_evaluator(cost), z)
    prog.AddConstraint(ad_evaluator(con), np.zeros(3), np.full(3, np.inf), z)
    prog.SetInitialGuess(z, np.clip(v0, lo, hi) / scale)
    t0 = time.perf_counter()
    result, its = solve_counted(prog)
    v = result.GetSolution(z) * scale
    info = int(result.get_solver_details().info)
    return v, {"solver": "SNOPT", "solver_info": info, "iterations": its, "solve_time_s": time.perf_counter() - t0,
               "success": bool(result.is_success())}


def run(units: int, f_min: float | None = None, samples: int | None = None, scheduler: str | None = None, segments: int | None = None,
        verify_segments: int | None = None, show_progress: bool = True, workers: int = 2, compare: bool = True, space: str | None = None,
        config: DesignConfig | None = None) -> dict:
    """The whole surrogate route for one N; returns the result JSON, table rows and the sample history.

    `space` 'full' (12 variables) or 'tied' (aperture, angle, one section for every group; default design.json)."""
    cfg = load_design_config() if config is None else config
    sg = cfg.surrogate
    n = sg.samples if samples is None else samples
    f_req = cfg.requirements.f_min_hz if f_min is None else float(f_min)
    design = RingDesign(units, segments, config=cfg)
    dspace = design_space(design, sg.space if space is None else space)
    x = sample_designs(design, n, sg.seed, dspace)
    t0 = time.perf_counter()
    res, dask_info = evaluate_dask(dspace.expand(x), units, design.segments, scheduler=scheduler, workers=workers, show_progress=show_progress,
                                   config=cfg)
    sample_s = time.perf_counter() - t0
    ok = np.array([r.get("ok", False) for r in res])
    if ok.sum() < 8:
        raise SolveError(f"only {int(ok.sum())} of {n} samples evaluated; first error: {next(r['error'] for r in res if not r.get('ok'))}")
    y = np.array([[r[k] for k in OUTPUTS] for r, good in zip(res, ok, strict=True) if good])
    xs = x[ok]
    hidden = sg.hidden_layers
    log = sg.log
    cv = kfold_errors(xs, y, sg.folds, sg.seed, hidden, log=log)
    t1 = time.perf_counter()
    sur = MLPSurrogate.fit(xs, y, hidden, sg.seed, log=log)
    train_s = time.perf_counter() - t1
    dia, hgt = cfg.fairing.limits()
    feasible = (y[:, 0] >= f_req) & (y[:, 2] <= dia) & (y[:, 3] <= hgt)
    x0 = xs[np.argmin(np.where(feasible, y[:, 1], np.inf))] if feasible.any() else xs[np.argmax(y[:, 0])]
    # Infill (a trust-region-like refinement): the global sample leaves the network least accurate where the optimum
    # sits, at the corner of thin tubes. Each round adds the model at the surrogate optimum and a small Sobol batch in a
    # box around it, refits, and re-solves with the requirement q on the network scaled by f_min / f_model of the last
    # round, until the model's f1 at the surrogate optimum lies in [f_min, f_min (1 + band)].
    rounds, batch = sg.infill_rounds, sg.infill_batch
    radius, band = sg.infill_radius, cfg.segments.verify_overshoot
    q, infill, kept = f_req, [], []
    x_opt, sinfo = solve_on_surrogate(sur, design, q, x0, dspace)
    t_infill = 0.0
    for rnd in range(rounds + 1):
        pred = sur.predict(x_opt)[0]
        v_opt = dspace.expand(x_opt)
        r_model = design.responses(v_opt, with_grad=False)
        f_model = float(r_model.freq[0])
        infill.append({"round": rnd, "samples": int(len(xs)), "requirement_hz": q, "surrogate_frequency_hz": float(pred[0]),
                       "model_frequency_hz": f_model, "relative_error": abs(float(pred[0]) - f_model) / f_model,
                       "surrogate_mass_kg": float(pred[1]), "mass_kg": r_model.mass, "solver_info": sinfo["solver_info"]})
        kept.append((x_opt, sinfo, pred, v_opt, r_model, f_model))
        if f_req * (1 - 1e-6) <= f_model <= f_req * (1 + band) or rnd == rounds:
            break
        t3 = time.perf_counter()
        xb = np.vstack([x_opt[None, :], sample_designs(design, max(4, batch - 1), sg.seed + 1 + rnd, dspace,
                                                        infill_box(dspace, x_opt, radius))])
        resb, _ = evaluate_dask(dspace.expand(xb), units, design.segments, scheduler=scheduler, workers=workers, show_progress=False,
                               config=cfg)
        okb = np.array([r.get("ok", False) for r in resb])
        xs = np.vstack([xs, xb[okb]])
        y = np.vstack([y, np.array([[r[k] for k in OUTPUTS] for r, good in zip(resb, okb, strict=True) if good])])
        res, x = res + resb, np.vstack([x, xb])
        sur = MLPSurrogate.fit(xs, y, hidden, sg.seed, log=log)
        q = float(np.clip(q * f_req / f_model, 0.5 * f_req, 2 * f_req))
        x_opt, sinfo = solve_on_surrogate(sur, design, q, x_opt, dspace)
        t_infill += time.perf_counter() - t3
    # the result: the lightest round whose optimum meets f_min on the model (the refitted network moves the optimum
    # around f_min from round to round), else the last
    meets = [i for i, k in enumerate(kept) if k[5] >= f_req * (1 - 1e-6)]
    pick = min(meets, key=lambda i: kept[i][4].mass) if meets else len(kept) - 1
    x_opt, sinfo, pred, v_opt, r_model, f_model = kept[pick]
    infill[pick]["picked"] = True
    ok = np.array([r.get("ok", False) for r in res])
    t2 = time.perf_counter()
    model_opt: dict = {}
    if compare:  # the same problem by SQP on the model
        model_opt = solve(RingDesign(units, segments, config=cfg), Problem(f_min=f_req)).as_dict()
    model_s = time.perf_counter() - t2
    verified = {}
    if verify_segments:
        verified = verify(design, v_opt, verify_segments)
    design_out = {name: float(val) for name, val in zip(VARIABLES, v_opt, strict=True)}
    design_out["deployed_angle_deg"] = math.degrees(design_out.pop("deployed_angle_rad"))
    design_out["units"] = units
    result = {"problem": "min-mass", "method": "surrogate", "space": dspace.name, "space_variables": list(dspace.names), "design": design_out,
              "frequency_hz": f_model, "surrogate_frequency_hz": float(pred[0]),
              "model_frequency_hz": f_model, "relative_error": abs(float(pred[0]) - f_model) / f_model, "mass_kg": r_model.mass,
              "surrogate_mass_kg": float(pred[1]), "mass_relative_error": abs(float(pred[1]) - r_model.mass) / r_model.mass,
              "stowed_diameter_m": float(r_model.envelope[0]), "stowed_height_m": float(r_model.envelope[1]),
              "feasible_on_model": bool(f_model >= f_req * (1 - 1e-6)), "active_constraints": [], **sinfo,
              "solver_status": "optimal" if sinfo["solver_info"] == 1 else f"info {sinfo['solver_info']}",
              "samples": n, "failed_samples": [{"index": int(i), **res[i]} for i in np.flatnonzero(~ok)],
              "sampling": {**dask_info, "samples_per_s": n / sample_s}, "train_s": train_s, "cross_validation": cv,
              "time_including_sampling_s": sample_s + train_s + sinfo["solve_time_s"] + t_infill, "model_sqp": model_opt,
              "model_sqp_time_s": model_s, "infill": infill, "infill_time_s": t_infill, "samples_total": int(len(x)),
              "relative_error_before_infill": infill[0]["relative_error"],
              "verified": verified}
    from tsdtm_drake.optimize.design.paper import paper_designs

    rows = paper_designs(segments, cfg) + [{"design": "surrogate optimum (on the model)", "aperture_m": float(v_opt[0]), "units": units,
                                       "deployed_angle_deg": math.degrees(v_opt[1]), "frequency_hz": f_model, "mass_kg": r_model.mass,
                                       "stowed_diameter_m": float(r_model.envelope[0]), "stowed_height_m": float(r_model.envelope[1]),
                                       "deployed_height_m": float(r_model.envelope[2]), "paper_frequency_hz": None}]
    history = [{"eval": i + 1, "mass_kg": float(yy[1]), "f1_hz": float(yy[0])} for i, yy in enumerate(y)]
    sample_rows = [{**{name: float(val) for name, val in zip(VARIABLES, xi, strict=True)}, **ri}
                   for xi, ri in zip(dspace.expand(x), res, strict=True)]
    return {"result": result, "rows": rows, "history": history, "samples": sample_rows}
