"""blurnav's CAN protocol, shared by the controller node (runtime_py) and the simulated robot's
devices (sim): the frames of blurnav.dbc, their codec, the end-to-end protection, and the
[can] parameters. It imports neither side. Names are imported on first use (PEP 562): the
parameters alone do not load cantools."""

import importlib

_EXPORTS = {
    "DBC_PATH": "codec",
    "E2E_MESSAGES": "codec",
    "REASONS": "codec",
    "Codec": "codec",
    "E2EReceiver": "codec",
    "E2ESender": "codec",
    "FrameError": "codec",
    "RxCounters": "codec",
    "CanParams": "params",
    "Cia402Params": "params",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__():
    return __all__
