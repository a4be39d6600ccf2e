"""Parameters of the CAN link (section [can] of the config). Each field's metadata gives its
valid range; `blurnav.trainer.config` checks it."""

from dataclasses import dataclass, field

__all__ = ["CanParams"]

POS = {"min": 0.0, "min_open": True}


@dataclass(frozen=True)
class CanParams:
    """The CAN link (section [can]): protocol/blurnav.dbc's timing and E2E tolerances."""

    bitrate: int = field(metadata={"min": 10_000, "max": 1_000_000})
    """bit/s of the classic CAN bus, for the bus-load figure."""
    watchdog_s: float = field(metadata=POS)
    """A motor driver brakes to zero when its last valid command is this old, s."""
    max_delta_counter: int = field(metadata={"min": 1, "max": 14})
    """E2E: largest accepted alive-counter step (frames lost in a row + 1)."""
    feedback_timeout_ticks: int = field(metadata={"min": 1, "max": 1000})
    """The controller commands zero and raises a fault after this many ticks without fresh
    feedback from both wheels."""
    feedback_recover_ticks: int = field(metadata={"min": 1, "max": 1000})
    """Ticks of fresh feedback from both wheels before it drives again."""
