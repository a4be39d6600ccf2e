"""Versioned policy files: JSON with a format name and version, and a SHA-256 over the content.

Loading refuses, with one clear line, a file that is not strict JSON (a truncated write, say, or
a NaN), of another format or version, or whose content does not match its hash.
"""

import hashlib
import json
import math
from pathlib import Path

from blurnav.protocol.inputs import InputError, load_json
from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies.base import PolicyError

__all__ = ["content_hash", "load_artifact", "write_artifact"]


def _canonical(doc: dict) -> bytes:
    return json.dumps(doc, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def content_hash(doc: dict) -> str:
    """SHA-256 of the canonical JSON of everything but the 'sha256' field."""
    return hashlib.sha256(_canonical({k: v for k, v in doc.items() if k != "sha256"})).hexdigest()


def _nonfinite(obj, where: str = "") -> str | None:
    """The key path ('weights[2][17]') of the first NaN or infinity in a JSON-able value."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return where or "the value"
    items = (
        obj.items()
        if isinstance(obj, dict)
        else enumerate(obj)
        if isinstance(obj, list | tuple)
        else ()
    )
    for k, v in items:
        sub = (
            f"{where}.{k}"
            if isinstance(obj, dict) and where
            else (str(k) if isinstance(obj, dict) else f"{where}[{k}]")
        )
        if (found := _nonfinite(v, sub)) is not None:
            return found
    return None


def write_artifact(doc: dict, path: str | Path) -> str:
    """Stamp `doc` with its hash and write it atomically (`write_text_atomic`). Returns the
    hash. A NaN or infinity anywhere (a diverged learner, say) is refused naming the file and
    the key: JSON has no such numbers, and the old file stays."""
    if (key := _nonfinite(doc)) is not None:
        raise PolicyError(f"{path}: {key} is not a finite number; nothing written")
    doc = dict(doc)
    doc["sha256"] = content_hash(doc)
    write_text_atomic(path, json.dumps(doc, sort_keys=True, indent=0, allow_nan=False) + "\n")
    return doc["sha256"]


def load_artifact(path: str | Path, fmt: str, version: int) -> dict:
    """Read and verify a policy file of format `fmt` and version `version`."""
    path = Path(path)

    def non_finite(name: str):
        raise PolicyError(f"{path}: not a valid policy file ({name} in it; blurnav writes none)")

    try:
        doc = load_json(path, "policy file", parse_constant=non_finite)
    except InputError as e:
        raise PolicyError(str(e)) from None
    if not isinstance(doc, dict) or "format" not in doc:
        raise PolicyError(f"{path}: not a blurnav policy file (no 'format' field)")
    if doc["format"] != fmt:
        raise PolicyError(f"{path}: is a {doc['format']!r} file, expected {fmt!r}")
    if doc.get("format_version") != version:
        raise PolicyError(
            f"{path}: format version {doc.get('format_version')!r}, this blurnav reads {version}"
        )
    if doc.get("sha256") != content_hash(doc):
        raise PolicyError(f"{path}: content does not match its sha256 (corrupt or edited)")
    return doc
