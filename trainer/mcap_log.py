"""An episode as an MCAP file that Foxglove opens: JSON messages with Foxglove's schemas.

Topics (frame `map`, the scenario's world frame, z = 0; stamped with the simulation's time):

| topic | schema | what |
|---|---|---|
| `/pose/true` | foxglove.PoseInFrame | the robot's true pose |
| `/pose/estimate` | foxglove.PoseInFrame | the filter's estimate |
| `/pose/covariance` | foxglove.SceneUpdate | the estimate's (x, y) 2-sigma ellipse, flat |
| `/landmarks/seen` | foxglove.SceneUpdate | the landmarks the camera reported this tick |
| `/landmarks/map` | foxglove.SceneUpdate | every landmark of the world, once |
| `/navigation` | blurnav.Navigation | d, phi, h, the target velocity, the goal, landmarks fused |

`write_mcap(result, path)` takes an episode run with record=True (`run_episode(..., True)`).

`write_hil_mcap` writes a HIL episode (`blurnav hil --mcap`): the same topics (the estimate, its
covariance and `/navigation` from the in-process C node's runtime after each tick), and beside
them every frame on the bus at its simulated time, decoded by protocol/blurnav.dbc: topic
`/can/<MESSAGE>` with schema `blurnav.can.<MESSAGE>` (the frame's ID, its data as hex, and its
signals by name); a frame the DBC does not decode (a CiA 402 PDO, CiA 301's SYNC) goes to
`/can/other` (`blurnav.can.Frame`, ID and data).
"""

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["SCHEMAS", "TOPICS", "can_schemas", "write_hil_mcap", "write_mcap"]

_NUM = {"type": "number"}
_TIME = {
    "type": "object",
    "properties": {"sec": {"type": "integer", "minimum": 0}, "nsec": {"type": "integer"}},
}
_VEC3 = {"type": "object", "properties": {k: _NUM for k in "xyz"}}
_QUAT = {"type": "object", "properties": {k: _NUM for k in "xyzw"}}
_POSE = {"type": "object", "properties": {"position": _VEC3, "orientation": _QUAT}}
_COLOR = {"type": "object", "properties": {k: _NUM for k in "rgba"}}
_SPHERE = {
    "type": "object",
    "properties": {"pose": _POSE, "size": _VEC3, "color": _COLOR},
}
_PRIMITIVES = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")
_ENTITY = {
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "id": {"type": "string"},
        "lifetime": _TIME,
        "frame_locked": {"type": "boolean"},
        "metadata": {"type": "array"},
        **{p: {"type": "array"} for p in _PRIMITIVES},
    },
}
_ENTITY["properties"]["spheres"] = {"type": "array", "items": _SPHERE}
SCHEMAS = {
    "foxglove.PoseInFrame": {
        "title": "foxglove.PoseInFrame",
        "type": "object",
        "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
    },
    "foxglove.SceneUpdate": {
        "title": "foxglove.SceneUpdate",
        "type": "object",
        "properties": {
            "deletions": {"type": "array"},
            "entities": {"type": "array", "items": _ENTITY},
        },
    },
    "blurnav.Navigation": {
        "title": "blurnav.Navigation",
        "type": "object",
        "properties": {
            "timestamp": _TIME,
            "d": {**_NUM, "description": "distance to the goal, m"},
            "phi": {**_NUM, "description": "angle to the goal, rad"},
            "h": {**_NUM, "description": "entropy of the pose estimate, nats"},
            "v_target": {**_NUM, "description": "the policy's target velocity, m/s"},
            "goal": {"type": "integer", "description": "index of the waypoint driven to"},
            "last": {"type": "boolean", "description": "the leg to the destination"},
            "fused": {"type": "integer", "description": "landmarks fused this tick"},
        },
    },
}
"""JSON schemas of what each topic carries (Foxglove's for its own, by their names)."""
TOPICS = {
    "/pose/true": "foxglove.PoseInFrame",
    "/pose/estimate": "foxglove.PoseInFrame",
    "/pose/covariance": "foxglove.SceneUpdate",
    "/landmarks/seen": "foxglove.SceneUpdate",
    "/landmarks/map": "foxglove.SceneUpdate",
    "/navigation": "blurnav.Navigation",
}


def _stamp(t: float) -> dict:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _pose(x: float, y: float, theta: float) -> dict:
    return {
        "position": {"x": float(x), "y": float(y), "z": 0.0},
        "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2), "w": math.cos(theta / 2)},
    }


def _entity(t: float, eid: str, spheres: list[dict]) -> dict:
    e = {
        "timestamp": _stamp(t),
        "frame_id": "map",
        "id": eid,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
        **{p: [] for p in _PRIMITIVES},
    }
    e["spheres"] = spheres
    return e


def _dots(t: float, eid: str, xy, size: float, rgba) -> dict:
    color = dict(zip("rgba", rgba, strict=True))
    spheres = [
        {"pose": _pose(x, y, 0.0), "size": {"x": size, "y": size, "z": size}, "color": color}
        for x, y in xy
    ]
    return {"deletions": [], "entities": [_entity(t, eid, spheres)]}


def ellipse(est, P) -> dict:
    """The 2-sigma ellipse of the (x, y) block of P as a sphere: centre, diameters and yaw."""
    w, v = np.linalg.eigh(np.asarray(P)[:2, :2])
    w = np.clip(w, 0.0, None)
    yaw = math.atan2(v[1, 1], v[0, 1])  # the major axis (eigh sorts ascending)
    size = {"x": 4 * math.sqrt(w[1]), "y": 4 * math.sqrt(w[0]), "z": 0.01}
    return {"pose": _pose(est[0], est[1], yaw), "size": size,
            "color": {"r": 1.0, "g": 0.2, "b": 0.2, "a": 0.4}}  # fmt: skip


class _Out:
    """An MCAP file being written: schemas and channels on first use, JSON messages stamped
    with the simulation's time; whole or not at all (a temporary file, then renamed)."""

    def __init__(self, path: str | Path, schemas: dict, ordered: bool = False):
        from mcap.writer import Writer

        self.held: list | None = [] if ordered else None
        """ordered: messages held until close, then written in time order (stable)."""
        self.path = Path(path)
        self.tmp = self.path.with_name(f".{self.path.name}.tmp")
        self.f = open(self.tmp, "wb")
        self.w = Writer(self.f)
        self.w.start(profile="", library="blurnav")
        self.schemas, self.schema_ids, self.chans, self.n = schemas, {}, {}, 0

    def put(self, topic: str, schema: str, t: float, msg: dict) -> None:
        if self.held is not None:
            self.held.append((round(t * 1e9), len(self.held), topic, schema, msg))
            return
        self._write(topic, schema, t, msg)

    def _write(self, topic: str, schema: str, t: float, msg: dict) -> None:
        if topic not in self.chans:
            if schema not in self.schema_ids:
                data = json.dumps(self.schemas[schema]).encode()
                self.schema_ids[schema] = self.w.register_schema(schema, "jsonschema", data)
            self.chans[topic] = self.w.register_channel(topic, "json", self.schema_ids[schema])
        ns = round(t * 1e9)
        self.w.add_message(self.chans[topic], log_time=ns, data=json.dumps(msg).encode(),
                           publish_time=ns, sequence=self.n)  # fmt: skip
        self.n += 1

    def close(self) -> int:
        for ns, _, topic, schema, msg in sorted(self.held or (), key=lambda m: m[:2]):
            self._write(topic, schema, ns / 1e9, msg)
        self.w.finish()
        self.f.close()
        self.tmp.replace(self.path)
        return self.n

    def abort(self) -> None:
        self.f.close()
        self.tmp.unlink(missing_ok=True)


def _brain(out: _Out, t: float, est, P, nav: dict) -> None:
    """The onboard brain's topics at `t`: the estimate, its ellipse and /navigation."""
    out.put("/pose/estimate", "foxglove.PoseInFrame", t,
            {"timestamp": _stamp(t), "frame_id": "map", "pose": _pose(*est)})  # fmt: skip
    cov = {"deletions": [], "entities": [_entity(t, "estimate", [ellipse(est, P)])]}
    out.put("/pose/covariance", "foxglove.SceneUpdate", t, cov)
    out.put("/navigation", "blurnav.Navigation", t, {
        "timestamp": _stamp(t), "d": float(nav["d"]), "phi": float(nav["phi"]),
        "h": float(nav["h"]), "v_target": float(nav["v_target"]), "goal": int(nav["goal"]),
        "last": bool(nav["last"]), "fused": int(nav["fused"]),
    })  # fmt: skip


def _world(out: _Out, t_true: float, true, t: float, seen) -> None:
    out.put("/pose/true", "foxglove.PoseInFrame", t_true,
            {"timestamp": _stamp(t_true), "frame_id": "map", "pose": _pose(*true)})  # fmt: skip
    xy = np.asarray(seen).reshape(-1, 4)[:, :2]
    out.put("/landmarks/seen", "foxglove.SceneUpdate", t,
            _dots(t, "seen", xy, 0.06, (0.1, 0.8, 0.1, 1.0)))  # fmt: skip


def write_mcap(res, path: str | Path) -> int:
    """Write the recorded episode `res` to `path` (MCAP, JSON messages); returns the number of
    messages. The file is written whole or not at all (a temporary file, then renamed)."""
    tr = res.trace
    if tr is None:
        raise ValueError("write_mcap needs an episode run with record=True")
    out = _Out(path, SCHEMAS)
    try:
        t0 = float(tr["t"][0])
        out.put("/landmarks/map", "foxglove.SceneUpdate", t0,
                _dots(t0, "map", tr["landmarks"], 0.02, (0.6, 0.6, 0.6, 1.0)))  # fmt: skip
        for k, t in enumerate(map(float, tr["t"])):
            _world(out, t, tr["true"][k], t, tr["seen"][k])
            nav = {key: tr[key][k] for key in ("d", "phi", "h", "goal", "last", "fused")}
            _brain(out, t, tr["est"][k], tr["P"][k], nav | {"v_target": tr["v"][k]})
    except BaseException:
        out.abort()
        raise
    return out.close()


_FRAME = {
    "timestamp": _TIME,
    "id": {"type": "integer", "description": "CAN ID (11 bit)"},
    "data": {"type": "string", "description": "the frame's data bytes, hex"},
}


def can_schemas() -> tuple[dict, object]:
    """The JSON schema of each DBC message's topic (`blurnav.can.<NAME>`, its signals as
    numbers with their units), `blurnav.can.Frame` for frames the DBC does not decode, and the
    cantools database."""
    import cantools

    from blurnav.protocol.codec import DBC_PATH

    db = cantools.database.load_file(DBC_PATH)
    out = {"blurnav.can.Frame": {"title": "blurnav.can.Frame", "type": "object",
                                 "properties": dict(_FRAME)}}  # fmt: skip
    for m in db.messages:
        sig = {s.name: {**_NUM, "description": s.unit or ""} for s in m.signals}
        out[f"blurnav.can.{m.name}"] = {
            "title": f"blurnav.can.{m.name}",
            "type": "object",
            "properties": {**_FRAME, "signals": {"type": "object", "properties": sig}},
        }
    return out, db


def write_hil_mcap(ticks: list[dict], frames, landmarks, path: str | Path) -> int:
    """A HIL episode as MCAP: per tick (dicts of t, seen, t_true, true, and node: the C node's
    state() or None) the world's and the brain's topics, and every bus frame (time, ID, data)
    decoded by the DBC. Returns the number of messages."""
    schemas, db = can_schemas()
    out = _Out(path, SCHEMAS | schemas, ordered=True)
    try:
        if ticks:
            t0 = float(ticks[0]["t"])
            out.put("/landmarks/map", "foxglove.SceneUpdate", t0,
                    _dots(t0, "map", landmarks, 0.02, (0.6, 0.6, 0.6, 1.0)))  # fmt: skip
        for k in ticks:
            _world(out, float(k["t_true"]), k["true"], float(k["t"]), k["seen"])
            if (node := k["node"]) is not None:
                _brain(out, float(k["t"]), node["x"], node["P"], node)
        for t, can_id, data in frames:
            msg = {"timestamp": _stamp(t), "id": int(can_id), "data": data.hex()}
            try:
                m = db.get_message_by_frame_id(can_id)
                if len(data) != m.length:
                    raise ValueError("length")
                signals = m.decode(data, decode_choices=False)
            except (KeyError, ValueError):
                out.put("/can/other", "blurnav.can.Frame", t, msg)
                continue
            msg["signals"] = {name: float(v) for name, v in signals.items()}
            out.put(f"/can/{m.name}", f"blurnav.can.{m.name}", t, msg)
    except BaseException:
        out.abort()
        raise
    return out.close()
