"""How the probes (`python -m trainer.*`) leave their results: `<stem>.md` beside `<stem>.json`."""

import json
from pathlib import Path

__all__ = ["write_tables"]


def write_tables(out, stem: str, lines: list[str], doc=None) -> str:
    """Write `lines` as `<out>/<stem>.md` and `doc` (if given) as `<out>/<stem>.json`, print the
    markdown and return it."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    md = "\n".join(lines) + "\n"
    (out / f"{stem}.md").write_text(md)
    if doc is not None:
        (out / f"{stem}.json").write_text(json.dumps(doc, indent=1) + "\n")
    print(md)
    return md
