"""The report's section cache (`--cache DIR`): a section's files and its Section, keyed by everything they depend on.

An entry is `DIR/<key>/` with `section.json` (the Section, paths relative to the report, and the sha256 of every file)
and `files/` (the files). key = sha256 of the section name, the option groups it uses, the package version, the bytes
of every file under tsdtm_drake/data/ and of every .py file of the package (and the keys of the sections it reads);
any change to one of those makes a new key.

An entry is used only if it checks out: its JSON parses as a Section, every path in it is a plain relative path that
stays inside the report folder, every file is a regular file (no link) with the recorded sha256, and the entry's digest
(over the Section and the file hashes) matches. Anything else is a miss: the section is recomputed and the entry
replaced. Entries are built beside their place and renamed in, so a reader never sees half an entry.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
from functools import cache
from pathlib import Path, PurePosixPath

from tsdtm_drake.errors import OutputError
from tsdtm_drake.outputs.io import json_text, remove_dead, run_name, write_text
from tsdtm_drake.outputs.report.options import ReportOptions
from tsdtm_drake.outputs.report.registry import ReportSection, registry
from tsdtm_drake.outputs.report.section import Section

TMP = ".tmp-"  # an entry being stored (io.run_name: .tmp-<pid>-<key>)

FORMAT = 2  # section.json layout; an entry of another format is a miss


@cache
def _tree_digest(root: Path, pattern: str) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob(pattern)):
        if p.is_file() and "__pycache__" not in p.parts:
            h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def cache_key(entry: ReportSection, opts: ReportOptions) -> str:
    """sha256 of the section name, the option groups it uses, the package version, the data files and the package's code."""
    import tsdtm_drake

    pkg = Path(tsdtm_drake.__file__).parent
    reg = registry()
    payload = {"section": entry.name, "options": {g: opts.group(g) for g in entry.uses}, "version": tsdtm_drake.__version__,
               "data": _tree_digest(pkg / "data", "*"), "code": _tree_digest(pkg, "*.py"),
               "after": {n: cache_key(reg[n], opts) for n in entry.after if n in reg}}
    return hashlib.sha256(json.dumps(payload, sort_keys=True, default=str).encode()).hexdigest()[:32]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _digest(section: dict, files: dict) -> str:
    return hashlib.sha256(json.dumps({"format": FORMAT, "section": section, "files": files}, sort_keys=True).encode()).hexdigest()


def safe_relative(p: str | Path) -> PurePosixPath:
    """p as a plain relative path that stays inside the folder it is joined to; a ValueError otherwise."""
    text = Path(p).as_posix() if isinstance(p, Path) else p
    q = PurePosixPath(text)
    if not text or "\\" in text or "\0" in text or q.is_absolute() or any(part in ("", ".", "..") for part in text.split("/")):
        raise ValueError(f"not a path inside the report: {text!r}")
    return q


def _regular_file_inside(root: Path, rel: PurePosixPath) -> Path:
    """root/rel, a regular file with no link on the way from root; a ValueError otherwise."""
    p = root
    for part in rel.parts:
        p = p / part
        if p.is_symlink():
            raise ValueError(f"a link in the entry: {rel}")
    if not p.is_file():
        raise ValueError(f"missing file: {rel}")
    return p


def load(cache_dir: Path, key: str, staging: Path) -> Section | None:
    """The entry's Section with its files copied into staging (paths under staging), or None (a miss: no entry, or one
    that does not check out, which is removed)."""
    entry = cache_dir / key
    if not entry.exists() and not entry.is_symlink():
        return None
    copied: list[Path] = []
    try:
        if entry.is_symlink() or not entry.is_dir() or (entry / "files").is_symlink() or (entry / "section.json").is_symlink():
            raise ValueError("not a folder of plain files")
        meta = json.loads((entry / "section.json").read_text(encoding="utf-8"))
        if not isinstance(meta, dict) or meta.get("format") != FORMAT or not isinstance(meta.get("files"), dict):
            raise ValueError("not an entry of this format")
        if meta.get("digest") != _digest(meta.get("section"), meta["files"]):
            raise ValueError("digest mismatch")
        sec = Section.from_dict(meta["section"])
        rels = [safe_relative(p.as_posix()) for p in sec.paths()]
        if {str(r) for r in rels} != set(meta["files"]):
            raise ValueError("files and Section disagree")
        for rel in rels:
            src = _regular_file_inside(entry / "files", rel)
            if _sha256(src) != meta["files"][str(rel)]:
                raise ValueError(f"content hash mismatch: {rel}")
            dst = staging.joinpath(*rel.parts)
            try:
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
            except OSError as e:  # the report's folder cannot take the file (disk full, a size limit): not the entry's fault
                raise OutputError("-o/--output", f"cannot write '{dst}': {e.strerror or e}") from None
            copied.append(dst)
            if _sha256(dst) != meta["files"][str(rel)]:  # changed while being copied
                raise ValueError(f"content hash mismatch: {rel}")
    except (OSError, ValueError, TypeError, KeyError, UnicodeDecodeError):
        for p in copied:
            p.unlink(missing_ok=True)
        _discard(entry)
        return None
    return sec.under(staging)


def _discard(entry: Path) -> None:
    """Remove an entry that does not check out (a link only as a link)."""
    try:
        if entry.is_symlink() or entry.is_file():
            entry.unlink()
        else:
            shutil.rmtree(entry)
    except OSError:
        pass


def store(cache_dir: Path, key: str, staging: Path, sec: Section) -> None:
    """Copy a section's files (under staging) into cache_dir/<key>/, built in a temporary folder and renamed in; any
    failure (disk full, a file-size limit) removes the temporary folder and is raised."""
    rel = sec.relative_to(staging)
    tmp = cache_dir / run_name(TMP, key)
    try:
        files = {}
        for p in rel.paths():
            r = safe_relative(p)
            dst = tmp.joinpath("files", *r.parts)
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(staging / p, dst)
            files[str(r)] = _sha256(dst)
        section = rel.as_dict()
        write_text(tmp / "section.json", json_text({"format": FORMAT, "section": section, "files": files,
                                                    "digest": _digest(section, files)}, indent=2) + "\n", "--cache")
        if (cache_dir / key).exists() or (cache_dir / key).is_symlink():
            _discard(cache_dir / key)  # a bad entry that load() could not remove, or one stored meanwhile
        try:
            os.rename(tmp, cache_dir / key)
        except OSError as e:
            if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
                raise  # else another run stored the same key first
    except OSError as e:
        raise OutputError("--cache", f"cannot write '{cache_dir / key}': {e.strerror or e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def remove_leftovers(cache_dir: Path) -> None:
    """Temporary entries of runs that ended without cleaning up (their process is gone)."""
    remove_dead(cache_dir, (TMP,))


