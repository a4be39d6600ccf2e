"""No input takes a tool down: every file a command reads is a regular file of bounded size and
nesting, checked before it is parsed, and refused in one line naming it. Each case ran into a
RecursionError traceback, an endless read (/dev/zero) or a hang (a FIFO) before."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from blurnav.protocol.inputs import (
    MAX_DEPTH,
    InputError,
    load_json,
    load_toml,
    nesting_depth,
    read_input,
)
from blurnav.trainer import cli

ROOT = Path(__file__).resolve().parent.parent
CLUSTERS = ROOT / "results" / "policy.clusters.json"
EVAL = ROOT / "results" / "eval_clusters.json"


def _commands(p: Path, tmp: Path) -> list[list[str]]:
    """Every command that reads a JSON or TOML file the user names, with `p` in that place."""
    out, toml = str(tmp / "out"), str(p.with_suffix(".toml"))
    return [
        ["compare", str(p), str(EVAL)],
        ["compare", str(EVAL), str(p)],
        ["header", "--clusters", str(p), "--out", out + ".h"],
        ["compress", "--policy", str(p), "--out", out + ".json"],
        ["average", str(p), str(p), "--out", out + ".json"],
        ["eval", "--policy", f"learned:{p}", "--episodes", "1"],
        ["eval", "--policy", "dual:-6", "--scenario", toml, "--episodes", "1"],
        ["eval", "--policy", "dual:-6", "--family", toml, "--episodes", "1"],
        ["train", "--config", toml, "--episodes", "1", "--out", out],
        ["hil", "--policy", f"clusters:{CLUSTERS}", "--motor-profile", "cia402", "--drives", toml],
    ]


def _refused_in_one_line(argv: list[str], name: str, why: str, capsys) -> None:
    code = cli.main(argv)
    err = capsys.readouterr().err
    assert code == 2, (argv, err)
    assert err.count("\n") == 1 and name in err and why in err, (argv, err)


def test_deeply_nested_files_are_refused_before_parsing(tmp_path, capsys):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    deep.with_suffix(".toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    for argv in _commands(deep, tmp_path):
        _refused_in_one_line(argv, "deep.", "nested 100000 deep", capsys)


def test_devices_are_refused_without_reading_them(tmp_path, capsys):
    """/dev/zero never ends: `compare FILE /dev/zero` read 23.8 GB and was OOM-killed."""
    zero = tmp_path / "zero.json"
    zero.symlink_to("/dev/zero")
    zero.with_suffix(".toml").symlink_to("/dev/zero")
    for argv in _commands(zero, tmp_path):
        _refused_in_one_line(argv, "zero.", "is a device", capsys)


def test_files_larger_than_the_limit_are_refused_before_reading(tmp_path, capsys):
    big = tmp_path / "big.json"
    with open(big, "wb") as f:  # sparse: 17 MiB that take no disk
        f.truncate(17 * 2**20)
    os.link(big, big.with_suffix(".toml"))
    for argv in _commands(big, tmp_path):
        _refused_in_one_line(argv, "big.", "more than the 16777216 allowed", capsys)


def test_a_symlink_loop_is_refused_in_one_line(tmp_path, capsys):
    a, b = tmp_path / "loop.json", tmp_path / "other.json"
    a.symlink_to(b)
    b.symlink_to(a)
    a.with_suffix(".toml").symlink_to(a)
    for argv in _commands(a, tmp_path):
        _refused_in_one_line(argv, "loop.", "a symbolic link loop", capsys)


def test_a_fifo_is_refused_and_nothing_waits_for_a_writer(tmp_path):
    """In a child process with a deadline: a tool that opened the FIFO for reading would wait
    for a writer forever (the deadline is generous, so a loaded machine does not fail it)."""
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    os.mkfifo(fifo.with_suffix(".toml"))
    for argv in _commands(fifo, tmp_path):
        p = subprocess.run(
            [sys.executable, "-m", "blurnav.trainer.cli", *argv],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert p.returncode == 2 and "is a FIFO" in p.stderr and "fifo." in p.stderr, (argv, p)


def test_the_depth_limit_is_inclusive_and_one_more_is_refused(tmp_path):
    ok, deep = tmp_path / "ok.json", tmp_path / "deep.json"
    ok.write_text("[" * MAX_DEPTH + "]" * MAX_DEPTH)
    deep.write_text("[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1))
    assert load_json(ok) is not None
    with pytest.raises(InputError, match=f"nested {MAX_DEPTH + 1} deep"):
        load_json(deep)
    t_ok, t_deep = tmp_path / "ok.toml", tmp_path / "deep.toml"
    t_ok.write_text("a = " + "[" * MAX_DEPTH + "]" * MAX_DEPTH + "\n")
    t_deep.write_text("a = " + "[" * (MAX_DEPTH + 1) + "]" * (MAX_DEPTH + 1) + "\n")
    assert load_toml(t_ok)["a"] is not None
    with pytest.raises(InputError, match=f"nested {MAX_DEPTH + 1} deep"):
        load_toml(t_deep)


def test_the_size_limit_is_inclusive_and_one_more_byte_is_refused(tmp_path):
    p = tmp_path / "f"
    p.write_bytes(b"x" * 10)
    assert read_input(p, limit=10) == b"x" * 10
    p.write_bytes(b"x" * 11)
    with pytest.raises(InputError, match="11 bytes, more than the 10 allowed"):
        read_input(p, limit=10)


def test_brackets_in_strings_and_comments_do_not_count():
    assert nesting_depth('{"a": "[[[[{{{{", "b": "\\"[[["}', comments=False) == 1
    toml = 'a = "[[[[" # [[[[[[\nb = \'[[[\'\nc = """\n[[[ " [[\n"""\nd = [[1], [2]]\n[t]\n'
    assert nesting_depth(toml, comments=True) == 2


def test_every_shipped_file_is_within_the_limits():
    files = [*ROOT.glob("configs/**/*.toml"), *ROOT.glob("results/**/*.json")]
    assert len(files) > 20
    for f in files:
        (load_toml if f.suffix == ".toml" else load_json)(f)


def test_compare_refuses_a_file_whose_times_are_not_one_run(tmp_path, capsys):
    """Five runs' times concatenated under one run's keys gave 'ratio inf … significant'."""
    doc = json.loads(EVAL.read_text())
    a = tmp_path / "a.json"
    a.write_text(json.dumps({**doc, "times_s": doc["times_s"] * 5}))
    _refused_in_one_line(["compare", str(a), str(EVAL)], "a.json", "not one run", capsys)
    a.write_text(json.dumps({**doc, "time_mean_s": doc["time_mean_s"] + 0.01}))
    _refused_in_one_line(["compare", str(a), str(EVAL)], "a.json", "is not the mean", capsys)
    a.write_text(json.dumps(doc))
    assert cli.main(["compare", str(a), str(EVAL)]) == 0


def test_an_output_that_is_a_symlink_loop_is_refused_in_one_line(tmp_path, capsys):
    a, b = tmp_path / "loop.h", tmp_path / "other.h"
    a.symlink_to(b)
    b.symlink_to(a)
    argv = ["header", "--clusters", str(CLUSTERS), "--out", str(a)]
    _refused_in_one_line(argv, "loop.h", "a symbolic link loop", capsys)
    assert a.is_symlink() and b.is_symlink()
