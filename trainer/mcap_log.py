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
"""

import json
import math
from pathlib import Path

import numpy as np

__all__ = ["SCHEMAS", "TOPICS", "write_mcap"]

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


def write_mcap(res, path: str | Path) -> int:
    """Write the recorded episode `res` to `path` (MCAP, JSON messages); returns the number of
    messages. The file is written whole or not at all (a temporary file, then renamed)."""
    from mcap.writer import Writer

    tr = res.trace
    if tr is None:
        raise ValueError("write_mcap needs an episode run with record=True")
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp")
    n = 0
    with open(tmp, "wb") as f:
        w = Writer(f)
        w.start(profile="", library="blurnav")
        schema_ids = {
            name: w.register_schema(name, "jsonschema", json.dumps(s).encode())
            for name, s in SCHEMAS.items()
        }
        chans = {
            topic: w.register_channel(topic, "json", schema_ids[name])
            for topic, name in TOPICS.items()
        }

        def put(topic: str, t: float, msg: dict) -> None:
            nonlocal n
            ns = round(t * 1e9)
            w.add_message(chans[topic], log_time=ns, data=json.dumps(msg).encode(),
                          publish_time=ns, sequence=n)  # fmt: skip
            n += 1

        t0 = float(tr["t"][0])
        put("/landmarks/map", t0, _dots(t0, "map", tr["landmarks"], 0.02, (0.6, 0.6, 0.6, 1.0)))
        for k, t in enumerate(map(float, tr["t"])):
            true, est = tr["true"][k], tr["est"][k]
            put("/pose/true", t, {"timestamp": _stamp(t), "frame_id": "map", "pose": _pose(*true)})
            put("/pose/estimate", t, {"timestamp": _stamp(t), "frame_id": "map",
                                      "pose": _pose(*est)})  # fmt: skip
            cov = {
                "deletions": [],
                "entities": [_entity(t, "estimate", [ellipse(est, tr["P"][k])])],
            }
            put("/pose/covariance", t, cov)
            seen = np.asarray(tr["seen"][k]).reshape(-1, 4)[:, :2]
            put("/landmarks/seen", t, _dots(t, "seen", seen, 0.06, (0.1, 0.8, 0.1, 1.0)))
            put("/navigation", t, {
                "timestamp": _stamp(t), "d": float(tr["d"][k]), "phi": float(tr["phi"][k]),
                "h": float(tr["h"][k]), "v_target": float(tr["v"][k]),
                "goal": int(tr["goal"][k]), "last": bool(tr["last"][k]),
                "fused": int(tr["fused"][k]),
            })  # fmt: skip
        w.finish()
    tmp.replace(path)
    return n
