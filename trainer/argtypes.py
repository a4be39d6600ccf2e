"""argparse types shared by the `blurnav` command and the `python -m trainer.*` probes."""

import argparse

__all__ = ["positive_int", "seed_int"]


def positive_int(text: str) -> int:
    """A count (episodes, policies, workers, seeds, rounds): an integer >= 1, else a clear
    argparse error rather than a crash deep inside a run."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {v}")
    return v


def seed_int(text: str) -> int:
    """A random seed: an integer >= 0 (numpy's SeedSequence takes no negative entropy), else a
    clear argparse error before anything runs."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer seed, got {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a seed >= 0, got {v}")
    return v
