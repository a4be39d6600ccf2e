"""`blurnav eval --mcap`: the first episode as MCAP with Foxglove's schemas, read back with the
format's own reader (the `mcap` package) and checked message by message against the episode."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from blurnav.runtime_py.policies import parse_policy
from blurnav.sim.generator import world_for
from blurnav.trainer.cli import main
from blurnav.trainer.loop import run_episode
from blurnav.trainer.mcap_log import SCHEMAS, TOPICS


def _conforms(value, schema, where="") -> list[str]:
    """Where `value` breaks the JSON schema's types and properties (the subset the schemas use)."""
    kinds = {"object": dict, "array": list, "string": str, "boolean": bool}
    t = schema.get("type")
    bad = []
    if t == "number" and (isinstance(value, bool) or not isinstance(value, int | float)):
        bad.append(f"{where}: {value!r} is not a number")
    elif t == "integer" and (isinstance(value, bool) or not isinstance(value, int)):
        bad.append(f"{where}: {value!r} is not an integer")
    elif t in kinds and not isinstance(value, kinds[t]):
        bad.append(f"{where}: {type(value).__name__} is not {t}")
    elif t == "object":
        for k, sub in schema.get("properties", {}).items():
            if k not in value:
                bad.append(f"{where}.{k}: missing")
            else:
                bad += _conforms(value[k], sub, f"{where}.{k}")
    elif t == "array" and "items" in schema:
        for i, item in enumerate(value):
            bad += _conforms(item, schema["items"], f"{where}[{i}]")
    return bad


def _yaw(q) -> float:
    return 2 * math.atan2(q["z"], q["w"])


def test_an_episode_as_mcap_is_every_tick_of_it_in_foxgloves_schemas(cfg, hallway, tmp_path):
    path = tmp_path / "episode.mcap"
    assert main(["eval", "--policy", "dual:-6", "--episodes", "1", "--seed", "3",
                 "--mcap", str(path), "--json"]) == 0  # fmt: skip
    ep = run_episode(cfg, world_for(hallway, 3), parse_policy("dual:-6", cfg.policy), 3, True)
    tr = ep.trace
    by_topic: dict[str, list] = {t: [] for t in TOPICS}
    with open(path, "rb") as f:
        reader = make_reader(f)
        schemas = {s.id: s for s in reader.get_summary().schemas.values()}
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding == "json" and schema.encoding == "jsonschema"
            assert schema.name == TOPICS[channel.topic]
            assert json.loads(schema.data) == SCHEMAS[schema.name]
            msg = json.loads(message.data)
            assert _conforms(msg, SCHEMAS[schema.name]) == [], channel.topic
            by_topic[channel.topic].append((message.log_time, msg))
    assert len(schemas) == len(SCHEMAS)
    n = ep.ticks
    assert {t: len(m) for t, m in by_topic.items()} == {
        t: (1 if t == "/landmarks/map" else n) for t in TOPICS
    }
    ((_, lm),) = by_topic["/landmarks/map"]
    got = [
        (s["pose"]["position"]["x"], s["pose"]["position"]["y"])
        for s in lm["entities"][0]["spheres"]
    ]
    assert np.allclose(got, tr["landmarks"])
    for k in range(n):
        ns = round(float(tr["t"][k]) * 1e9)
        rows = {t: by_topic[t][k] for t in TOPICS if t != "/landmarks/map"}
        assert {log_time for log_time, _ in rows.values()} == {ns}
        for topic, want in (("/pose/true", tr["true"][k]), ("/pose/estimate", tr["est"][k])):
            pose = rows[topic][1]["pose"]
            assert (pose["position"]["x"], pose["position"]["y"]) == pytest.approx(want[:2])
            assert math.remainder(_yaw(pose["orientation"]) - want[2], math.tau) == pytest.approx(
                0, abs=1e-9
            )
        (sphere,) = rows["/pose/covariance"][1]["entities"][0]["spheres"]
        w = np.linalg.eigvalsh(tr["P"][k][:2, :2])
        assert (sphere["size"]["x"], sphere["size"]["y"]) == pytest.approx(4 * np.sqrt(w[::-1]))
        seen = rows["/landmarks/seen"][1]["entities"][0]["spheres"]
        xy = [(s["pose"]["position"]["x"], s["pose"]["position"]["y"]) for s in seen]
        assert np.allclose(np.reshape(xy, (-1, 2)), tr["seen"][k][:, :2])
        nav = rows["/navigation"][1]
        assert (nav["d"], nav["phi"], nav["h"], nav["v_target"]) == pytest.approx(
            (tr["d"][k], tr["phi"][k], tr["h"][k], tr["v"][k])
        )
        assert (nav["goal"], nav["fused"]) == (int(tr["goal"][k]), int(tr["fused"][k]))
    assert sum(len(s) > 1 for s in tr["seen"]) > 10  # ticks with landmarks: the check had content


def test_an_mcap_output_that_is_a_device_is_refused_before_any_episode(capsys):
    assert main(["eval", "--policy", "dual:-6", "--episodes", "1", "--mcap", "/dev/null"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--mcap" in err[0] and "/dev/null" in err[0]


def test_a_hil_episode_as_mcap_holds_every_bus_frame_decoded_beside_the_world(tmp_path):
    """`blurnav hil --mcap` beside `--log`: every frame of python-can's log (read back with
    can.LogReader) is in the MCAP, in order, at its time, its signals as cantools decodes them;
    every message conforms to its schema; per tick the world's topics and the C node's, whose
    v_target is what NAV_STATUS carried."""
    import can

    from blurnav.trainer.mcap_log import can_schemas

    fixture = Path(__file__).resolve().parent / "data" / "clusters_fixture.json"
    path, log = tmp_path / "hil.mcap", tmp_path / "hil.asc"
    argv = ["hil", "--policy", f"clusters:{fixture}", "--scenario", "hallway_2m", "--episodes"]
    assert main([*argv, "1", "--seed", "4", "--mcap", str(path), "--log", str(log), "--json"]) == 0
    schemas, db = can_schemas()
    every = SCHEMAS | schemas
    frames, by_topic, last = [], {}, -1
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages(log_time_order=False):
            assert message.log_time >= last  # written in time order
            last = message.log_time
            msg = json.loads(message.data)
            assert json.loads(schema.data) == every[schema.name]
            assert _conforms(msg, every[schema.name]) == [], channel.topic
            by_topic.setdefault(channel.topic, []).append((message.log_time, msg))
            if channel.topic.startswith("/can/"):
                frames.append((message.log_time, channel.topic, msg))
    logged = list(can.LogReader(str(log)))
    assert len(frames) == len(logged) > 100
    for (ns, topic, msg), m in zip(frames, logged, strict=True):
        assert msg["id"] == m.arbitration_id and bytes.fromhex(msg["data"]) == bytes(m.data)
        assert abs(ns / 1e9 - m.timestamp) < 1e-6
        want = db.get_message_by_frame_id(m.arbitration_id)
        assert topic == f"/can/{want.name}"
        assert msg["signals"] == pytest.approx(want.decode(bytes(m.data), decode_choices=False))
    ticks = len(by_topic["/pose/true"])
    for topic in ("/pose/estimate", "/pose/covariance", "/navigation", "/landmarks/seen"):
        assert len(by_topic[topic]) == ticks, topic
    status = {ns: m["signals"]["VTarget"] for ns, m in by_topic["/can/NAV_STATUS"]}
    nav = [(ns, m["v_target"]) for ns, m in by_topic["/navigation"] if ns in status]
    assert len(nav) >= ticks - 1
    assert all(abs(v - status[ns]) < 0.006 for ns, v in nav)  # VTarget's 0.01 m/s step
