"""argparse types shared by the `blurnav` command and the `python -m blurnav.trainer.*` probes."""

import argparse
import math

__all__ = [
    "MAX_WORKERS",
    "nonnegative_int",
    "positive_int",
    "probability",
    "seed_int",
    "workers_int",
]

MAX_WORKERS = 256
"""More local processes than this is a typo, not a machine (each one holds a simulator)."""


def _int_at_least(text: str, low: int, noun: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < low:
        raise argparse.ArgumentTypeError(f"expected {noun} >= {low}, got {v}")
    return v


def positive_int(text: str) -> int:
    """A count (episodes, policies, workers, seeds, rounds): an integer >= 1, else a clear
    argparse error rather than a crash deep inside a run."""
    return _int_at_least(text, 1, "an integer")


def nonnegative_int(text: str) -> int:
    """A count where 0 means none (tuning episodes): an integer >= 0."""
    return _int_at_least(text, 0, "an integer")


def workers_int(text: str) -> int:
    """A number of worker processes: 1..MAX_WORKERS."""
    v = _int_at_least(text, 1, "an integer")
    if v > MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"expected at most {MAX_WORKERS} workers, got {v}")
    return v


def seed_int(text: str) -> int:
    """A random seed: an integer >= 0 (numpy's SeedSequence takes no negative entropy), else a
    clear argparse error before anything runs."""
    return _int_at_least(text, 0, "a seed")


def probability(text: str) -> float:
    """A probability (a frame loss rate): a number in [0, 1]."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and 0.0 <= v <= 1.0):
        raise argparse.ArgumentTypeError(f"expected a probability in [0, 1], got {text}")
    return v
