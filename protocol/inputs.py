"""Reading the files blurnav is given (configs, scenarios, families, drive files, policies,
evaluation results) so that no input can take a tool down: only regular files are opened (a
FIFO or a device would block or never end), the size is checked before a byte is parsed, and
so is the nesting depth (Python's JSON and TOML parsers recurse, and a deep enough file ends
in a RecursionError). Each refusal is one InputError line that names the file.

sim, runtime_py and trainer all read through here, so it lives beside the wire formats that
each of them already imports."""

import errno
import json
import os
import stat
import tomllib
from pathlib import Path

__all__ = ["MAX_DEPTH", "MAX_INPUT_BYTES", "InputError", "load_json", "load_toml", "read_input"]

MAX_INPUT_BYTES = 16 * 2**20
"""The largest file a tool reads: 270 × the largest one blurnav writes (a learned policy,
61 kB), far below what a 2-core, 24 GiB machine can parse."""

MAX_DEPTH = 32
"""The deepest nesting of arrays and tables a file may have (blurnav writes at most 5)."""


class InputError(ValueError):
    """A file that may not be read: missing, not a regular file, too large, too deeply nested,
    not UTF-8 or not of its format."""


def _kind(mode: int) -> str:
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def read_input(path: str | Path, what: str = "input", limit: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file `path`, at most `limit` of them. Opened without blocking
    (a FIFO opens at once and is refused) and checked with fstat on the open file, so what is
    read is what was checked; a file that grows past `limit` while read is refused too."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        noun = what if what.endswith("file") else f"{what} file"
        raise InputError(f"{noun} not found: {path}") from None
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise InputError(f"{what} {path}: a symbolic link loop") from None
        raise InputError(f"{what} {path}: cannot be read ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise InputError(f"{what} {path} is {_kind(st.st_mode)}: give a regular file")
        if st.st_size > limit:
            raise InputError(f"{what} {path}: {st.st_size} bytes, more than the {limit} allowed")
        chunks, size = [], 0
        while chunk := os.read(fd, min(1 << 20, limit + 1 - size)):
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise InputError(f"{what} {path}: grew past the {limit} bytes allowed")
        return b"".join(chunks)
    finally:
        os.close(fd)


def _text(path: Path, what: str, limit: int) -> str:
    try:
        return read_input(path, what, limit).decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{what} {path}: not UTF-8 text ({e.reason} at byte {e.start})") from None


def nesting_depth(text: str, comments: bool) -> int:
    """The deepest nesting of [ and { in `text` outside strings (JSON's "…", TOML's "…", '…' and
    their triple-quoted forms; with `comments`, TOML's # to the end of the line). Linear, no
    recursion: it runs before a parser that would recurse."""
    depth = deepest = 0
    i, n = 0, len(text)
    while i < n:
        c = text[i]
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth = max(depth - 1, 0)
        elif c == "#" and comments:
            j = text.find("\n", i)
            i = n if j < 0 else j
            continue
        elif c == '"' or (c == "'" and comments):
            quote = text[i : i + 3] if comments and text[i : i + 3] == c * 3 else c
            i += len(quote)
            while i < n and not text.startswith(quote, i):
                i += 2 if text[i] == "\\" and c == '"' else 1
            i += len(quote)
            continue
        i += 1
    return deepest


def _check_depth(path: Path, what: str, text: str, comments: bool) -> None:
    if (depth := nesting_depth(text, comments)) > MAX_DEPTH:
        raise InputError(
            f"{what} {path}: nested {depth} deep, more than the {MAX_DEPTH} levels allowed"
        )


def load_json(path: str | Path, what: str = "input", limit: int = MAX_INPUT_BYTES, **kw):
    """The JSON document in `path` (read_input's limits, then the depth), or one InputError.
    Keyword arguments go to json.loads (e.g. parse_constant to refuse NaN)."""
    path = Path(path)
    text = _text(path, what, limit)
    _check_depth(path, what, text, comments=False)
    try:
        return json.loads(text, **kw)
    except json.JSONDecodeError as e:
        raise InputError(f"{what} {path}: truncated or not JSON ({e})") from None


def load_toml(path: str | Path, what: str = "input", limit: int = MAX_INPUT_BYTES) -> dict:
    """The TOML tables in `path` (read_input's limits, then the depth), or one InputError."""
    path = Path(path)
    text = _text(path, what, limit)
    _check_depth(path, what, text, comments=True)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(f"{what} {path}: not valid TOML: {e}") from None
