"""The report's sections: each `section_x(out, opts) -> Section` writes its files under `out/x/` (registry.py lists them)."""
