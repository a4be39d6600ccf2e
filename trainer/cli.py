"""The `blurnav` command line: one module per subcommand in trainer/commands/ (each with its
`add_subparser` and `run`); here their assembly, the outputs checked and locked before any
work, and the one error line."""

from blurnav.trainer.kernels import pin_kernels

pin_kernels()  # before anything loads numpy: one set of kernels on AVX2 CPUs (trainer/kernels.py)

import argparse
import errno
import os
import sys
from pathlib import Path

from blurnav.trainer.commands import (
    average,
    calibrate,
    camlog,
    check,
    compare,
    compress,
    evaluate,
    firmware,
    header,
    hil,
    reproduce,
    sweep,
    train,
    world,
)
from blurnav.trainer.errors import HilError

__all__ = ["main"]

MODULES = (evaluate, hil, check, train, average, compress, header, firmware, compare, reproduce,
           sweep, world, calibrate, camlog)  # fmt: skip
"""Every subcommand, in the order `blurnav --help` lists them."""
COMMANDS = {m.NAME: m.run for m in MODULES}


def _version() -> str:
    """The installed distribution's version (its metadata, from pyproject.toml)."""
    import importlib.metadata

    try:
        return importlib.metadata.version("blurnav")
    except importlib.metadata.PackageNotFoundError:
        return "unknown (not installed)"


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="blurnav",
        description="Learn in simulation how fast a camera-localized robot should drive, "
        "compress the policy into a few cluster means, and run it on the C runtime (in "
        "process, as a CAN node, on a Cortex-M4F). `blurnav COMMAND --help` for each command.",
    )
    ap.add_argument("--version", action="version", version=f"blurnav {_version()}")
    sub = ap.add_subparsers(dest="cmd", required=True)
    for m in MODULES:
        m.add_subparser(sub)
    for command in sub.choices.values():  # the one --debug, on every command
        command.add_argument("--debug", action="store_true", help="show tracebacks")
    return ap


FOLDER_OUTPUTS = {"sweep", "reproduce", "check"}
"""Commands whose --out is a folder; every other output option names a file."""


def _writable_folder(folder: Path, option: str, value: str) -> None:
    """The nearest existing ancestor of `folder` must be a folder this process can write in."""
    anc = folder if str(folder) else Path(".")
    while not anc.exists():
        anc = anc.parent
    if not anc.is_dir() or not os.access(anc, os.W_OK | os.X_OK):
        raise ValueError(f"{option} {value}: cannot write in {anc}")


def _lock(path: Path, option: str, value: str, held: list) -> None:
    """An exclusive lock on `path` for this run (`.NAME.lock` beside it, released when the
    process ends): a second run writing the same output is refused, not raced. The lock holds
    only if the file locked is still the one at `.NAME.lock` (a run that releases removes it,
    so a run that opened it just before holds a lock on nothing): else it opens it again."""
    import fcntl

    lock = path.parent / f".{path.name}.lock"
    for _ in range(LOCK_ATTEMPTS):
        try:
            lock.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(lock, os.O_CREAT | os.O_RDWR | os.O_NOFOLLOW, 0o666)
        except OSError as e:
            why = "it is a symbolic link" if e.errno == errno.ELOOP else e.strerror
            raise ValueError(f"{option} {value}: cannot lock {lock}: {why}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise ValueError(
                f"{option} {value}: another blurnav run is writing it ({lock})"
            ) from None
        try:
            same = os.stat(lock, follow_symlinks=False).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if same:
            held.append((fd, lock))
            return
        os.close(fd)  # released and removed by its holder meanwhile: lock the file there now
    raise ValueError(f"{option} {value}: {lock} keeps changing; another run is racing this one")


LOCK_ATTEMPTS = 5


def _release(held: list) -> None:
    """Remove each lock file while still holding it, then let go (see _lock)."""
    for fd, lock in held:
        lock.unlink(missing_ok=True)
        os.close(fd)


def check_outputs(args, held: list | None = None) -> None:
    """Every output a command will write, checked before any work: a file option that names a
    folder (or ends in '/'), a device, a FIFO, or lies in a folder this process cannot write is
    refused with one line; so is a folder output that exists as something else. Derived
    outputs (train's OUT.ckpt and OUT.curve.png) are checked too. With `held` (a list), each
    output is also locked for the run (`_lock`)."""
    from blurnav.runtime_py.fileio import check_output

    outputs = ("out", "header", "params", "plot", "log", "mcap", "animate", "report")
    seen: dict[str, str] = {}  # a file named by two options would be written twice
    for name in (*outputs, "detections_out", "clusters_out"):
        value = getattr(args, name, None)
        if value is None:
            continue
        option, path = f"--{name.replace('_', '-')}", Path(value)
        other = seen.setdefault(os.path.realpath(value), option)
        if other != option:
            raise ValueError(f"{option} {value}: {other} names it too; give each its own file")
        if name == "out" and args.cmd in FOLDER_OUTPUTS:
            if path.exists() and not path.is_dir():
                raise ValueError(f"{option} {value}: exists and is not a folder")
            _writable_folder(path, option, value)
            if held is not None:
                _lock(path, option, value, held)
            continue
        if value.endswith(("/", os.sep)) or path.is_dir():
            raise ValueError(f"{option} {value}: names a folder; give the file to write")
        paths = [path]
        if args.cmd == "train" and name == "out":
            from blurnav.trainer.train import checkpoint_path

            paths += [checkpoint_path(path), path.with_suffix(".curve.png")]
        for p in paths:
            try:
                target = check_output(p)
            except ValueError as e:
                raise ValueError(f"{option}: {e}") from None
            _writable_folder(target.parent, option, value)
        if held is not None:
            _lock(check_output(path), option, value, held)


# C extensions that refuse to load (missing, or built from other sources than the tree holds):
# (module, error class), looked up only once the module is loaded
_EXTENSION_ERRORS = (
    ("blurnav.runtime_py.c_core", "CCoreError"),
    ("blurnav.sim.tick", "WorldTickError"),
)


def _one_line(e: Exception) -> bool:
    """Whether `e` is reported in one line: bad input (ValueError), the system (OSError), a run
    that cannot go on (HilError), a C extension that refuses to load."""
    known = [ValueError, OSError, HilError]
    for module, name in _EXTENSION_ERRORS:
        if module in sys.modules:
            known.append(getattr(sys.modules[module], name))
    return isinstance(e, tuple(known))


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    held: list = []
    try:
        check_outputs(args, held)
        return COMMANDS[args.cmd](args)
    except Exception as e:
        if args.debug or not _one_line(e):
            raise
        print(f"blurnav: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("blurnav: interrupted", file=sys.stderr)
        return 130
    finally:
        _release(held)


if __name__ == "__main__":
    sys.exit(main())
