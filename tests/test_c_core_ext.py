"""The C core is an extension that pip builds with blurnav, and a stale build is refused."""

from pathlib import Path

import pytest

import blurnav.runtime_py.c_core as c_core


@pytest.mark.parametrize("double", [True, False])
def test_core_extension_is_the_pip_built_module_of_the_current_sources(double):
    mod = c_core.c_module(double)
    assert Path(mod.__file__).parent == Path(c_core.__file__).parent
    real = mod.ffi.typeof("nav_obs_t").fields[0][1].type.cname
    assert real == ("double" if double else "float")


def test_a_stale_extension_is_refused_with_the_rebuild_command(monkeypatch):
    c_core.c_module.cache_clear()
    monkeypatch.setattr(c_core, "core_source_hash", lambda: "0" * 16)
    try:
        with pytest.raises(c_core.CCoreError, match="make venv"):
            c_core.c_module(True)
    finally:
        monkeypatch.undo()
        c_core.c_module.cache_clear()


def test_the_command_line_says_a_stale_extension_in_one_line(monkeypatch, capsys):
    from blurnav.trainer.cli import main

    c_core.c_module.cache_clear()
    monkeypatch.setattr(c_core, "core_source_hash", lambda: "0" * 16)
    try:
        argv = ["eval", "--policy", "constant:1", "--episodes", "1", "--runtime", "c"]
        assert main(argv) == 2
    finally:
        monkeypatch.undo()
        c_core.c_module.cache_clear()
    err = capsys.readouterr().err  # (after eval's progress bar)
    errors = [ln for ln in err.splitlines() if ln.startswith("blurnav: error:")]
    assert "Traceback" not in err and len(errors) == 1, err
    assert errors[0].startswith("blurnav: error: the C core extension") and "make venv" in errors[0]
