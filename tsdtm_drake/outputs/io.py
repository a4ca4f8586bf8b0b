"""Atomic file output: a user's previous file survives any failure mid-write, and a result set appears whole or not at all.

Nothing is created before there is something to write: `check_output_file` / `check_output_dir` only look,
so a run refused for bad input or interrupted leaves no empty directory. A command that writes several
files writes them into a hidden temporary directory (`result_dir`) and moves them into place at the end,
replacing its own files of an earlier run in that folder (and only its own); JSON is strict (NaN and infinities become null).

Every temporary name is `.<target>.partial-<pid>-<random>` (beside a new target, inside an existing result
folder): a run removes its own on any failure, Ctrl-C or SIGTERM, and the leftovers of earlier runs that were killed
outright (their process is gone) the next time it writes there. A write that fails (disk full, a file-size
limit) raises `OutputError` naming the option, after removing what it had begun.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import shutil
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

from tsdtm_drake.errors import InputError, OutputError


def _umask() -> int:
    """The process umask (read and restored at once: there is no getter)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def strict(obj):
    """A copy of obj that strict JSON accepts: non-finite floats -> None (recursively, numpy scalars too)."""
    if isinstance(obj, dict):
        return {k: strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [strict(v) for v in obj]
    if hasattr(obj, "tolist") and not isinstance(obj, (str, bytes)):  # numpy scalars and arrays
        return strict(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_text(obj, indent: int | None = None) -> str:
    """Strict JSON text (no NaN, no Infinity) of obj."""
    return json.dumps(strict(obj), indent=indent, allow_nan=False, default=str)


def _nonempty(path: str | Path, parameter: str) -> Path:
    if not str(path).strip():
        raise InputError(parameter, "must not be empty")
    if "\0" in str(path):
        raise InputError(parameter, "must not contain a NUL character")
    return Path(path)


def _name_limits(p: Path, parameter: str) -> None:
    """Every component of p within the file system's name length (with room for the temporary prefix), the whole
    path within its path length: refused up front, not as ENAMETOOLONG after the run."""
    a = p.absolute()
    anchor = next((d for d in a.parents if _exists(d)), Path(a.anchor))
    try:
        name_max = os.pathconf(anchor, "PC_NAME_MAX")
        path_max = os.pathconf(anchor, "PC_PATH_MAX")
    except (OSError, ValueError):
        name_max, path_max = 255, 4096
    room = _TMP_ROOM if p.name else 0  # `.<name>.partial-<pid>-<8 random>` beside it
    for part in a.parts[1:]:
        if len(os.fsencode(part)) + (room if part == a.name else 0) > name_max:
            raise InputError(parameter, f"the name '{part[:24]}...' is {len(os.fsencode(part))} bytes long; this file system allows "
                                        f"{name_max - room} here ({name_max} bytes, less {room} for the temporary name written beside it)")
    if len(os.fsencode(str(a))) + room >= path_max:
        raise InputError(parameter, f"the path is {len(os.fsencode(str(a)))} bytes long; this file system allows {path_max - room - 1}")


def _exists(p: Path) -> bool:
    try:
        return p.exists()
    except (OSError, ValueError):
        return False


_TMP_ROOM = len(".") + len(".partial-") + 7 + 1 + 8  # a pid up to 7 digits, mkstemp's 8 random characters


def _look(p: Path, parameter: str) -> tuple[bool, bool]:
    """(exists, is a directory) of p without raising: a dangling symbolic link, an over-long name or a path through a
    file are refused here, naming the option."""
    _name_limits(p, parameter)
    try:
        if p.is_symlink() and not p.exists():
            raise InputError(parameter, f"'{p}' is a symbolic link to '{os.readlink(p)}', which does not exist")
        return p.exists(), p.is_dir()
    except OSError as e:
        raise InputError(parameter, f"cannot use '{p}': {e.strerror or e}") from None


def _existing_ancestor(p: Path, parameter: str) -> Path:
    """The nearest existing ancestor of p; it must be a writable directory (p's missing parents would be made in it)."""
    a = p.absolute()
    while not _look(a, parameter)[0]:
        a = a.parent
    if not a.is_dir():
        raise InputError(parameter, f"cannot create '{p}': '{a}' is a file")
    if not os.access(a, os.W_OK | os.X_OK):
        raise InputError(parameter, f"directory '{a}' is not writable")
    return a


def check_output_file(path: str | Path, parameter: str = "output") -> Path:
    """Fail early, before a long computation, if a file could not be written at path; creates nothing."""
    p = _nonempty(path, parameter)
    exists, is_dir = _look(p, parameter)
    if is_dir:
        raise InputError(parameter, f"'{p}' is a directory, not a file")
    _not_special(p, exists, parameter)
    _existing_ancestor(p.parent if exists else p, parameter)
    return p


def _not_special(p: Path, exists: bool, parameter: str) -> None:
    """A device, FIFO or socket is refused: the atomic write would replace it by a regular file (/dev/null!)."""
    if exists and not p.is_file():
        raise InputError(parameter, f"'{p}' is not a regular file (a device, FIFO or socket); results are written as files")


def check_output_dir(path: str | Path, parameter: str = "output") -> Path:
    """Fail early if a result directory could not be made or written at path; creates nothing."""
    p = _nonempty(path, parameter)
    exists, is_dir = _look(p, parameter)
    if exists and not is_dir:
        raise InputError(parameter, f"'{p}' is a file, not a directory")
    _existing_ancestor(p, parameter)
    return p


def run_name(prefix: str, tail: str = "") -> str:
    """The name of this run's temporary file or folder: PREFIX<pid>, then '-TAIL' if given. remove_dead removes the
    ones whose process is gone; every staging folder of the package (result_dir's, the report's, its cache's) is
    named so."""
    return f"{prefix}{os.getpid()}" + (f"-{tail}" if tail else "")


def _tmp_prefix(name: str) -> str:
    return run_name(f".{name}.partial-") + "-"  # mkdtemp/mkstemp add the random tail


def process_alive(pid: int) -> bool:
    """Whether process `pid` exists (a leftover whose writer is gone may be removed)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


def remove_dead(parent: Path, prefixes: tuple[str, ...]) -> list[Path]:
    """Remove the entries of `parent` named by run_name with one of `prefixes` (PREFIX<pid>, PREFIX<pid>-TAIL) whose
    process is gone (killed outright: SIGKILL, a power cut); a live run's are left alone. Returns what was removed."""
    gone: list[Path] = []
    try:
        entries = list(Path(parent).iterdir())
    except OSError:
        return gone
    for e in entries:
        prefix = next((p for p in prefixes if e.name.startswith(p)), None)
        if prefix is None:
            continue
        pid = e.name[len(prefix):].split("-", 1)[0]
        if not pid.isdigit() or int(pid) == os.getpid() or process_alive(int(pid)):
            continue  # not ours, this run's own (it removes them itself) or a live run's
        if e.is_dir() and not e.is_symlink():
            shutil.rmtree(e, ignore_errors=True)
        else:
            with suppress(OSError):
                e.unlink()
        gone.append(e)
    return gone


def remove_stale(parent: Path, name: str) -> list[Path]:
    """Remove the temporary files and directories of earlier runs writing `name` in `parent` whose process is gone."""
    return remove_dead(parent, (f".{name}.partial-",))


_DEFERRED = tuple(s for s in (signal.SIGINT, getattr(signal, "SIGTERM", None)) if s is not None)


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Hold Ctrl-C and SIGTERM back for the few renames that put a result set in place; the first one that arrived
    is raised again afterwards, through the handler the process had."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    old = {s: signal.signal(s, lambda signum, _frame: got.append(signum)) for s in _DEFERRED}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if got:
            signal.raise_signal(got[0])  # whatever the process does with it: the CLI's handler raises, SIG_DFL ends it


sigint_deferred = _signals_deferred  # for callers outside this module that move a result set into place


def _remove(p: Path) -> None:
    if p.is_dir() and not p.is_symlink():
        shutil.rmtree(p)
    elif p.exists() or p.is_symlink():
        p.unlink()


@contextmanager
def result_dir(path: str | Path, parameter: str = "output", owns: tuple[str, ...] | list[str] = ()) -> Iterator[Path]:
    """Write a result set into the yielded temporary directory (beside a new `path`, inside an existing one); on
    success it becomes `path`. Into an existing folder each file or folder the run wrote replaces the one of that
    name, and the names in `owns` that this run did not write (an optional file of an earlier run, e.g. a
    recording) are removed; everything else there is kept. On any failure, Ctrl-C or SIGTERM the temporary
    directory is removed, so no half-written set is ever visible under `path`. A failed write raises OutputError."""
    final = check_output_dir(path, parameter)
    absolute = final.absolute()
    made = [a for a in (absolute, *absolute.parents) if not a.exists()][1:]  # parents this call creates
    # Staged inside an existing folder (writable: checked; the same file system, also behind a symbolic link), else
    # beside the new one, in its parent (made if need be).
    parent = absolute if absolute.is_dir() else ensure_dir(absolute.parent, parameter)
    for where in {parent, absolute.parent}:
        remove_stale(where, absolute.name)
    try:
        tmp = Path(tempfile.mkdtemp(prefix=_tmp_prefix(absolute.name), dir=parent))
    except OSError as e:
        _remove_made(made)
        raise OutputError(parameter, f"cannot write beside '{final}': {e.strerror or e}") from None
    try:
        yield tmp
        with _signals_deferred():
            os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes 0700; give the directory the mode mkdir would
            if tmp.parent == absolute:
                written = {e.name for e in tmp.iterdir()}
                for name in sorted(set(owns) - written):
                    _remove(absolute / name)
                for entry in tmp.iterdir():
                    target = absolute / entry.name
                    if target.is_dir() and not target.is_symlink():
                        shutil.rmtree(target)
                    os.replace(entry, target)
                tmp.rmdir()
            else:
                os.rename(tmp, absolute)
    except BaseException as e:
        shutil.rmtree(tmp, ignore_errors=True)
        _remove_made(made)
        if isinstance(e, OutputError):  # a file of the set: named where it was to go, not in the temporary directory
            raise OutputError(parameter, str(e).split(": ", 1)[1].replace(str(tmp), str(final))) from None
        if isinstance(e, OSError):
            raise OutputError(parameter, f"cannot write '{final}': {e.strerror or e}") from None
        raise


def _remove_made(made: list[Path]) -> None:
    for d in made:  # innermost first
        try:
            d.rmdir()
        except OSError:
            break


def moved(files: dict, tmp: Path, final: str | Path) -> dict:
    """The paths in `files` (written under tmp) as they are after result_dir moved tmp to final."""
    out = {}
    for k, v in files.items():
        if isinstance(v, dict):
            out[k] = moved(v, tmp, final)
        elif isinstance(v, (str, Path)) and Path(v).is_relative_to(tmp):
            out[k] = type(v)(Path(final) / Path(v).relative_to(tmp)) if isinstance(v, Path) else str(Path(final) / Path(v).relative_to(tmp))
        else:
            out[k] = v
    return out


def ensure_dir(path: str | Path, parameter: str = "output") -> Path:
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except (OSError, ValueError) as e:
        raise OutputError(parameter, f"cannot create directory '{p}': {getattr(e, 'strerror', None) or e}") from None
    if not os.access(p, os.W_OK):
        raise OutputError(parameter, f"directory '{p}' is not writable")
    return p


def write_bytes(path: str | Path, data: bytes, parameter: str = "output") -> Path:
    """Write data to path atomically: into a temporary file beside it, renamed over path once complete. On any
    failure (disk full, a file-size limit, Ctrl-C) the temporary file is removed and path is untouched."""
    p = _nonempty(path, parameter)
    exists, is_dir = _look(p, parameter)
    if is_dir:
        raise InputError(parameter, f"'{p}' is a directory, not a file")
    _not_special(p, exists, parameter)
    parent_abs = p.absolute().parent
    made = [a for a in (parent_abs, *parent_abs.parents) if not _exists(a)]  # parents this call creates, innermost first
    parent = ensure_dir(p.parent if str(p.parent) else ".", parameter)
    remove_stale(parent, p.name)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=_tmp_prefix(p.name), dir=parent)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600; give the file the mode a plain open() would
        os.replace(tmp, p)
    except BaseException as e:
        if tmp is not None:
            with suppress(OSError):
                os.unlink(tmp)
        _remove_made(made)
        if isinstance(e, (OSError, ValueError)) and not isinstance(e, OutputError):
            raise OutputError(parameter, f"cannot write '{p}': {getattr(e, 'strerror', None) or e}") from None
        raise
    return p


def write_text(path: str | Path, text: str, parameter: str = "output") -> Path:
    return write_bytes(path, text.encode("utf-8"), parameter)


def write_json(path: str | Path, obj, parameter: str = "output") -> Path:
    return write_text(path, json_text(obj, indent=2) + "\n", parameter)


def write_csv(path: str | Path, rows: list[dict], parameter: str = "output") -> Path:
    buf = io.StringIO()
    if rows:
        w = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)
    return write_text(path, buf.getvalue(), parameter)


def save_figure(fig, path: str | Path, dpi: int = 130) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return write_bytes(path, buf.getvalue())


def design_record(spec) -> dict:
    """The design (a RingSpec) as plain data for a result's JSON, SI as in the spec (angles in rad): every field by
    name, a material or tube section by its name and its numbers, a unit topology by its name."""
    from dataclasses import asdict, fields, is_dataclass

    out: dict = {"units_of_measure": "SI: m, kg, rad; material Pa, kg/m^3, 1/K, deg C"}
    for f in fields(spec):
        if not f.init:
            continue
        v = getattr(spec, f.name)
        if f.name == "pin_errors" and not v:  # the nominal geometry: no entry (records are as they were before the field)
            continue
        if is_dataclass(v):
            v = v.name if f.name == "topology" else {k: x for k, x in asdict(v).items()
                                                      if k == "name" or x is None or isinstance(x, (int, float)) and not isinstance(x, bool)}
        out[f.name] = v
    return strict(out)
