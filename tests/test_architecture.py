"""The package's layout is its architecture: imports point one way along the pipeline, data ships inside."""

from __future__ import annotations

import ast
import fnmatch
import subprocess
import sys
import tomllib
from pathlib import Path

PKG = Path(__file__).resolve().parent.parent / "tsdtm_drake"

# stage -> the stages it may import (besides itself); errors, progress and the Dask client are the base everyone may use
BASE = {"errors", "progress", "distributed"}
ALLOWED = {
    "errors": set(),
    "progress": set(),
    "distributed": {"errors"},
    "config": BASE,
    "model": BASE | {"config"},
    "multibody": BASE | {"config", "model"},
    "deployment": BASE | {"config", "model", "multibody"},
    "structure": BASE | {"config", "model", "multibody"},
    "optimize": BASE | {"config", "model", "multibody", "deployment", "structure"},
    # the two optimisation pipelines: each may use the shared optimize/ modules (solver layer), never the other pipeline
    "optimize.trajectory": BASE | {"config", "model", "multibody", "deployment", "structure", "optimize"},
    "optimize.design": BASE | {"config", "model", "multibody", "deployment", "structure", "optimize"},
    # the reduced screening plant stands on the trajectory optimiser's path model
    "reliability": BASE | {"config", "model", "multibody", "deployment", "optimize.trajectory"},
    # frequency under uncertainty: the design's structural model as a function of uncertain inputs, and its propagation
    "uncertainty": BASE | {"config", "model", "multibody", "deployment", "structure", "optimize", "optimize.design"},
    "outputs": BASE | {"config", "model", "multibody", "deployment", "structure", "optimize", "optimize.trajectory", "optimize.design",
                       "reliability", "uncertainty"},
    "cli": BASE | {"config", "model", "multibody", "deployment", "structure", "optimize", "optimize.trajectory", "optimize.design", "outputs",
                   "reliability", "uncertainty"},
}
VIEWER_ONLY = ("matplotlib", "mpl_toolkits", "pydrake.geometry.Meshcat")


SUBSTAGES = {"optimize": ("trajectory", "design")}  # a subpackage that is a stage of its own


def _stage(path: Path) -> str:
    rel = path.relative_to(PKG)
    if len(rel.parts) > 2 and rel.parts[1] in SUBSTAGES.get(rel.parts[0], ()):
        return f"{rel.parts[0]}.{rel.parts[1]}"
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _target(module: str) -> str:
    """The stage an imported `tsdtm_drake.<...>` module belongs to."""
    parts = module.split(".")
    if len(parts) > 2 and parts[2] in SUBSTAGES.get(parts[1], ()) and (PKG / parts[1] / parts[2]).is_dir():
        return f"{parts[1]}.{parts[2]}"
    return parts[1]


def _imports(path: Path) -> list[tuple[str, list[str]]]:
    """Every import in the file, also those inside functions: (module, names)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{path}: relative import (use tsdtm_drake.<stage>...)"
            out.append((node.module or "", [a.name for a in node.names]))
    return out


def _modules() -> list[Path]:
    return [p for p in PKG.rglob("*.py") if p.name != "__init__.py" or p.parent != PKG]


def test_imports_point_one_way_along_the_pipeline():
    bad = []
    for path in _modules():
        stage = _stage(path)
        if stage == "__init__":
            continue
        for module, _ in _imports(path):
            if module.startswith("tsdtm_drake."):
                target = _target(module)
                if target != stage and target not in ALLOWED[stage]:
                    bad.append(f"{path.relative_to(PKG)} imports {module}")
    assert not bad, "\n".join(bad)


def test_only_outputs_and_cli_import_matplotlib_or_meshcat():
    bad = []
    for path in _modules():
        if _stage(path) in ("outputs", "cli"):
            continue
        for module, names in _imports(path):
            full = [module] + [f"{module}.{n}" for n in names]
            if any(f == v or f.startswith(v + ".") for f in full for v in VIEWER_ONLY):
                bad.append(f"{path.relative_to(PKG)} imports {module} {names}")
    assert not bad, "\n".join(bad)


def test_model_stage_loads_neither_pydrake_nor_matplotlib():
    code = ("import sys, tsdtm_drake.model.mechanism, tsdtm_drake.model.envelope, tsdtm_drake.model.compare;"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in ('pydrake', 'matplotlib')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "[]"


def test_library_modules_have_no_import_time_side_effects():
    code = ("import os, sys; m0 = os.umask(0o022); os.umask(m0);"
            "import matplotlib; b0 = matplotlib.get_backend(); r0 = dict(matplotlib.rcParams);"
            "import tsdtm_drake.outputs.figures, tsdtm_drake.outputs.deployment, tsdtm_drake.outputs.modal, tsdtm_drake.outputs.io;"
            "m1 = os.umask(0); os.umask(m1);"
            "print(m0 == m1, matplotlib.get_backend() == b0, dict(matplotlib.rcParams) == r0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["True", "True", "True"]


def test_every_data_file_is_declared_package_data():
    """A data file the wheel would not ship is a crash for every non-editable install."""
    conf = tomllib.loads((PKG.parent / "pyproject.toml").read_text(encoding="utf-8"))
    globs = conf["tool"]["setuptools"]["package-data"]["tsdtm_drake"]
    files = [p.relative_to(PKG).as_posix() for p in (PKG / "data").rglob("*") if p.is_file()]
    assert files
    missing = [f for f in files if not any(fnmatch.fnmatch(f, g) and f.count("/") == g.count("/") for g in globs)]
    assert not missing, f"not shipped in the wheel: {missing}"
