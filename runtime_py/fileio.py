"""Writing output files so that an interrupted or failed write loses nothing, and so that an
output path that is not a regular file (a device, a FIFO, a folder) is refused, not replaced."""

import errno
import os
import stat
from pathlib import Path

__all__ = ["OutputError", "check_output", "write_bytes_atomic", "write_text_atomic"]


class OutputError(ValueError):
    """An output path that may not be written: it names something that is not a regular file."""


def check_output(path: str | Path) -> Path:
    """The file an output to `path` replaces. A symlink is written through: its final target is
    replaced and the link stays. A path that exists and is not a regular file (a character or
    block device such as /dev/null, a FIFO, a socket, a folder) raises OutputError naming it,
    before any work: an atomic write would replace it with a plain file. Nothing is created."""
    path = Path(path)
    target = Path(os.path.realpath(path)) if path.is_symlink() else path
    try:
        st = os.stat(target)
    except FileNotFoundError:
        return target
    except OSError as e:
        if e.errno == errno.ELOOP:
            raise OutputError(f"output {path}: a symbolic link loop") from None
        raise
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a folder"
            if stat.S_ISDIR(st.st_mode)
            else "a device"
            if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
            else "a FIFO"
            if stat.S_ISFIFO(st.st_mode)
            else "not a regular file"
        )
        via = f" (through the link {path})" if target != path else ""
        raise OutputError(f"output {target}{via} is {kind}: give the path of a regular file")
    return target


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Write `data` to `path` atomically: a temporary file in the same folder, flushed to disk,
    then a rename over the target (`check_output`: a symlink's target; never a device). The file
    gets the permissions a plain open() would give it (0666 less the umask). On any error (an
    unwritable folder, an interrupt) the old file, if any, stays as it was and no partial file
    is left behind. Returns the path written."""
    import tempfile  # on first write: its import (random, shutil) costs a reader's start

    target = check_output(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        os.fchmod(fd, 0o666 & ~_umask())
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return Path(path)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """`write_bytes_atomic` of `text` in UTF-8."""
    return write_bytes_atomic(path, text.encode())
