"""What a report section returns: the files it wrote, how the index shows them, and which design they show.

A plain value (picklable, and stored in the cache as JSON): the worker that ran the section sends it to the parent.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

LISTS = ("tables", "files", "images", "recordings")


@dataclass
class Section:
    """title, Markdown `summary`; the files by kind; captions and designs by file name; `design` labels the section."""

    title: str
    summary: str = ""  # Markdown shown above the artefacts
    design: str = ""  # the design the section shows (report.options.design_label), "" for the report's
    tables: list[Path] = field(default_factory=list)  # Markdown tables, shown inline
    files: list[Path] = field(default_factory=list)  # CSV/JSON/SDF, linked
    images: list[Path] = field(default_factory=list)  # PNG, shown
    recordings: list[Path] = field(default_factory=list)  # HTML, linked
    captions: dict[str, str] = field(default_factory=dict)  # image/recording file name -> caption
    after: dict[str, str] = field(default_factory=dict)  # image file name -> the table file name it belongs under
    designs: dict[str, str] = field(default_factory=dict)  # file name -> the design it shows, where not the section's

    def figure(self, path: Path, caption: str, table: Path | None = None, design: str | None = None) -> Path:
        """Add an image with its caption (and its design, where it is not the section's), shown under `table`."""
        name = Path(path).name
        self.images.append(Path(path))
        self.captions[name] = caption
        if table is not None:
            self.after[name] = Path(table).name
        if design:
            self.designs[name] = design
        return Path(path)

    def recording(self, path: Path, caption: str, design: str | None = None) -> Path:
        name = Path(path).name
        self.recordings.append(Path(path))
        self.captions[name] = caption
        if design:
            self.designs[name] = design
        return Path(path)

    def design_of(self, path: Path, default: str) -> str:
        """The design a file (figure, recording, JSON) shows."""
        return self.designs.get(Path(path).name) or self.design or default

    def paths(self) -> list[Path]:
        return [*self.tables, *self.files, *self.images, *self.recordings]

    def relative_to(self, root: Path) -> Section:
        def rel(ps: list[Path]) -> list[Path]:
            return [Path(os.path.relpath(Path(p).resolve(), root.resolve())) for p in ps]

        return replace(self, **{k: rel(getattr(self, k)) for k in LISTS})

    def under(self, root: Path) -> Section:
        """The (relative) paths joined to root."""
        return replace(self, **{k: [root / p for p in getattr(self, k)] for k in LISTS})

    def as_dict(self) -> dict:
        d = asdict(self)
        return {k: [Path(p).as_posix() for p in v] if k in LISTS else v for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> Section:
        """The inverse of as_dict; a ValueError for anything else (a cache entry is checked with it)."""
        if not isinstance(d, dict) or set(d) - {f.name for f in fields(cls)} or not isinstance(d.get("title"), str):
            raise ValueError("not a Section")
        kw = {}
        for k, v in d.items():
            if k in LISTS:
                if not isinstance(v, list) or not all(isinstance(p, str) and p for p in v):
                    raise ValueError(f"Section.{k}: not a list of paths")
                kw[k] = [Path(p) for p in v]
            elif k in ("captions", "after", "designs"):
                if not isinstance(v, dict) or not all(isinstance(a, str) and isinstance(b, str) for a, b in v.items()):
                    raise ValueError(f"Section.{k}: not a map of names to text")
                kw[k] = dict(v)
            elif not isinstance(v, str):
                raise ValueError(f"Section.{k}: not text")
            else:
                kw[k] = v
        return cls(**kw)
