"""Errors a command reports in one line (blurnav: error: ...) besides the ValueError of bad input
and the OSError of the system: a run that cannot go on for a reason outside the user's files."""

__all__ = ["HilError"]


class HilError(RuntimeError):
    """A hardware-in-the-loop run that cannot go on: the drives did not come up, the controller
    program or firmware exited or fell silent."""
