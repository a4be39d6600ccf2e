"""How the probes (`python -m research.*`) leave their results: `<stem>.md` beside `<stem>.json`."""

import json
from pathlib import Path

from blurnav.runtime_py.fileio import write_text_atomic

__all__ = ["add_cache_argument", "default_cache", "write_tables"]

RESULTS = Path("results")
CACHE = Path("build") / "cache"


def default_cache(out) -> Path:
    """Where the job cache of a run writing its tables to `out` lives: results/X caches under
    build/cache/X (ignored by git); any other folder keeps its cache in <out>/cache."""
    out = Path(out)
    try:
        return CACHE / out.relative_to(RESULTS)
    except ValueError:
        return out / "cache"


def add_cache_argument(ap, what: str = "the per-run files") -> None:
    """A probe's --cache option: where its job cache goes (default: default_cache of --out)."""
    ap.add_argument("--cache", default=None, help=f"folder of {what} (default: build/cache/<out>)")


def write_tables(out, stem: str, lines: list[str], doc=None) -> str:
    """Write `lines` as `<out>/<stem>.md` and `doc` (if given) as `<out>/<stem>.json`, print the
    markdown and return it."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = "\n".join(lines) + "\n"
    write_text_atomic(out / f"{stem}.md", md)
    if doc is not None:
        write_text_atomic(out / f"{stem}.json", json.dumps(doc, indent=1) + "\n")
    print(md)
    return md
