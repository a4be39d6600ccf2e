"""results/MANIFEST.sha256: the SHA-256 of every kept result, so a rerun can be checked with
`cd results && sha256sum -c MANIFEST.sha256`. `python -m tools.manifest` rewrites it;
`--check` exits 1 naming what differs (tests/test_results.py runs it)."""

import argparse
import hashlib
import sys
from pathlib import Path

__all__ = ["MANIFEST", "check", "manifest"]

RESULTS = Path(__file__).resolve().parent.parent / "results"
MANIFEST = RESULTS / "MANIFEST.sha256"


def _files() -> list[Path]:
    return sorted(
        p for p in RESULTS.rglob("*") if p.is_file() and p != MANIFEST and p.name[0] != "."
    )


def manifest() -> str:
    """The manifest text, in `sha256sum` format, paths relative to results/."""
    lines = []
    for p in _files():
        digest = hashlib.sha256(p.read_bytes()).hexdigest()
        lines.append(f"{digest}  {p.relative_to(RESULTS).as_posix()}")
    return "\n".join(lines) + "\n"


def check() -> list[str]:
    """Lines that differ between the kept manifest and the files as they are."""
    kept = set(MANIFEST.read_text().splitlines()) if MANIFEST.is_file() else set()
    now = set(manifest().splitlines())
    return sorted(kept ^ now)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.manifest", description=__doc__)
    ap.add_argument("--check", action="store_true", help="exit 1 if the manifest is stale")
    args = ap.parse_args(argv)
    if args.check:
        diff = check()
        for line in diff:
            print(f"results/MANIFEST.sha256 differs: {line}")
        return 1 if diff else 0
    MANIFEST.write_text(manifest())
    return 0


if __name__ == "__main__":
    sys.exit(main())
