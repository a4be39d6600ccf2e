"""Finished runs of episodes kept on disk, so that a long job interrupted (Ctrl-C, a crash)
resumes where it stood and ends with the numbers an uninterrupted run gives.

A run of a policy on episodes is named by everything its result depends on: the code that ran
it (`code_digest`: the sources of blurnav's packages, their compiled C extensions and the
versions of the libraries they run on), the numeric kernels (trainer.kernels), the config, the
worlds, the policy (a spec, with the bytes of the file it names) and the seeds. An episode is a
function of these, so a kept run is the run, and a changed input never reuses an old one. Each
run is one small JSON file, written atomically when the run ends; a file that is not sound
(cut, edited) is a miss and is written again.
"""

import functools
import hashlib
import importlib.metadata
import json
import math
import os
from pathlib import Path

from blurnav.protocol.inputs import InputError, load_json
from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.trainer.kernels import kernel_environment

__all__ = ["EpisodeCache", "code_digest", "policy_identity"]

_PACKAGES = ("protocol", "runtime_py", "sim", "trainer")
"""blurnav's sub-packages an episode's result may depend on."""
_SUFFIXES = (".py", ".so", ".pyd", ".dbc")
_LIBRARIES = ("numpy", "scipy", "pymunk", "filterpy", "python-can", "canopen", "cffi")
"""The installed libraries an episode runs on: their versions name the code too."""


@functools.cache
def code_digest() -> str:
    """16 hex digits of SHA-256 over blurnav's sources and compiled extensions (the files of
    _SUFFIXES in _PACKAGES, by their relative paths) and the versions of _LIBRARIES: another
    build, or another library, is another digest."""
    root = Path(__file__).resolve().parent.parent
    h = hashlib.sha256()
    for name in _LIBRARIES:
        try:
            version = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            version = "absent"
        h.update(f"{name}=={version}\0".encode())
    for pkg in _PACKAGES:
        for p in sorted((root / pkg).rglob("*")):
            if p.suffix in _SUFFIXES and "__pycache__" not in p.parts and p.is_file():
                h.update(str(p.relative_to(root)).encode() + b"\0")
                h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()[:16]


def policy_identity(spec: str) -> str:
    """What names the policy of `spec` in a kept run: the spec, and for one that reads a file
    (learned:PATH, clusters:PATH) the SHA-256 of the file's bytes too."""
    kind, _, arg = spec.partition(":")
    if kind in ("learned", "clusters") and Path(arg).is_file():
        return f"{spec}@{hashlib.sha256(Path(arg).read_bytes()).hexdigest()}"
    return spec


class EpisodeCache:
    """Kept runs in `folder` for one config (`cfg`) and runtime."""

    def __init__(self, folder: str | Path, cfg, runtime: str):
        self.folder = Path(folder)
        if self.folder.exists() and not self.folder.is_dir():
            raise ValueError(f"cache {folder}: exists and is not a folder")
        try:  # a folder it cannot write is one error before the first episode
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ValueError(f"cache {folder}: cannot be made ({e.strerror})") from None
        if not os.access(self.folder, os.W_OK | os.X_OK):
            raise ValueError(f"cache {folder}: not writable")
        self._base = {
            "code": code_digest(),
            "kernels": kernel_environment(),
            "config": cfg.cache_raw,
            "runtime": runtime,
        }
        self.hits = self.misses = 0

    def _path(self, worlds, policy: str, seeds: list[int]) -> Path:
        doc = {**self._base, "worlds": repr(worlds), "policy": policy, "seeds": list(seeds)}
        digest = hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode())
        return self.folder / f"{digest.hexdigest()[:24]}.json"

    def get(self, worlds, policy: str, seeds: list[int]) -> tuple | None:
        """(times, success, share) of the kept run, or None (none kept, or not sound)."""
        path = self._path(worlds, policy, seeds)
        try:
            doc = load_json(path, "kept run") if path.is_file() else None
        except InputError:
            doc = None
        got = _sound(doc, len(seeds))
        if got is None:
            self.misses += 1
        else:
            self.hits += 1
        return got

    def run(self, worlds, policy: str, seeds: list[int], compute) -> tuple:
        """The kept run of these inputs, or `compute()`'s (times, success, share), kept."""
        got = self.get(worlds, policy, seeds)
        if got is None:
            got = compute()
            self.put(worlds, policy, seeds, got)
        return got

    def put(self, worlds, policy: str, seeds: list[int], run: tuple) -> None:
        times, success, share = run
        doc = {"times": times, "success": success, "share": share}
        write_text_atomic(self._path(worlds, policy, seeds), json.dumps(doc) + "\n")


def _sound(doc, n: int) -> tuple | None:
    if not isinstance(doc, dict):
        return None
    times, success, share = doc.get("times"), doc.get("success"), doc.get("share")

    def number(x):
        return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)

    if not (isinstance(times, list) and len(times) == n and all(number(t) for t in times)):
        return None
    if not (number(success) and 0.0 <= success <= 1.0):
        return None
    if share is not None and not (number(share) and 0.0 <= share <= 1.0):
        return None
    return [float(t) for t in times], float(success), share
