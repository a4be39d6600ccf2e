"""blurnav's CAN protocol, shared by the controller node (runtime_py) and the simulated robot's
devices (sim): the frames of blurnav.dbc, their codec, the end-to-end protection, and the
[can] parameters. It imports neither side."""

from blurnav.protocol.codec import (
    DBC_PATH,
    E2E_MESSAGES,
    REASONS,
    Codec,
    E2EReceiver,
    E2ESender,
    FrameError,
    RxCounters,
)
from blurnav.protocol.params import CanParams

__all__ = [
    "DBC_PATH",
    "E2E_MESSAGES",
    "REASONS",
    "CanParams",
    "Codec",
    "E2EReceiver",
    "E2ESender",
    "FrameError",
    "RxCounters",
]
