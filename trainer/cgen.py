"""Generate the C headers: the policy header from a compressed-policy document, and the parameter
header (nav_params.h) from a config and a drive file.

Same inputs, same bytes: the banner names the command and the inputs' hashes (never a date);
numbers are written as the shortest decimal that reads back to the same float32.
"""

import re
from pathlib import Path

import numpy as np

from blurnav.runtime_py.fileio import write_text_atomic
from blurnav.runtime_py.policies.clusters import (
    POLICY_DATA_VERSION,
    cluster_data,
    features_of,
    goal_distance_of,
    policy_crc32,
)

__all__ = [
    "HEADER_FORMAT_VERSION",
    "params_header",
    "policy_crc32",
    "policy_header",
    "write_header",
]

HEADER_FORMAT_VERSION = POLICY_DATA_VERSION
"""nav_policy_data_t.version (NAV_POLICY_EXPECTED_VERSION in runtime_c/include/nav_policy.h)."""
_IDENT = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,62}$")
_PREFIX = re.compile(r"^[a-z_][a-z0-9_]{0,30}$")
_SHA256 = re.compile(r"^[0-9a-f]{64}$")
_RESERVED = frozenset(
    (
        "NAV_POLICY_H NAV_POLICY_EXPECTED_VERSION NAV_POLICY_TWO_PI NAV_POLICY_MAX_CLUSTERS "
        "NAV_POLICY_MAX_VELOCITY NAV_POLICY_F_LAST NAV_POLICY_F_ROOM NAV_POLICY_F_KNOWN "
        "nav_policy_init nav_policy_check nav_policy_lookup nav_policy_data_crc nav_policy_t "
        "nav_policy_data_t"
    ).split()
)
"""The names nav_policy.h declares: no generated name may be one of them."""
_SUFFIXES = ("_lo", "_hi", "_offset", "_scale", "_means", "_velocity", "_data")
_MACRO_SUFFIXES = ("_CLUSTERS", "_LAST_CLUSTERS", "_CRC32")


def _f32(x: float) -> str:
    """A float32 as a C float literal that parses back to the same value."""
    v = np.float32(x)
    if not np.isfinite(v):
        raise ValueError(f"policy data must be finite, got {x!r}")
    text = str(v)
    if "e" not in text and "." not in text:
        text += ".0"
    return text + "f"


def policy_header(
    doc: dict, command: str, guard: str = "NAV_POLICY_DATA_H", prefix: str = "nav_policy"
) -> str:
    """The header text for a compressed-policy document (see runtime_py.policies.clusters):
    `static const` arrays named `<prefix>_offset`, `_scale`, `_means`, `_velocity` and the
    descriptor `<prefix>_data` (a nav_policy_data_t) that nav_policy_init() binds at run time, so
    one program can include several headers of different prefixes. The arrays are sized by their
    initializers and checked at compile time against `<PREFIX>_CLUSTERS` (an edited count does not
    compile); the descriptor's lengths are their sizeof.

    Every value written into C is a validated number (runtime_py.policies.clusters.cluster_data)
    or a validated token (guard a C identifier, prefix lower-case [a-z_][a-z0-9_]*, the hashes 64
    hex digits, the command printable without '*/'); anything else is refused with one ValueError
    line.
    """
    if not _IDENT.match(guard):
        raise ValueError(f"not a C identifier: {guard!r}")
    if not _PREFIX.match(prefix):
        raise ValueError(f"the C name prefix must match [a-z_][a-z0-9_]{{0,30}}: {prefix!r}")
    names = [prefix + x for x in (*_SUFFIXES, "_means_check", "_velocity_check")]
    names += [prefix.upper() + x for x in _MACRO_SUFFIXES] + [guard]
    clash = sorted(set(names) & _RESERVED)
    if clash:
        raise ValueError(f"the C name prefix {prefix!r} makes {clash[0]}, a name of nav_policy.h")
    if not command.isprintable() or "*/" in command:
        raise ValueError(f"the command line must be printable, without '*/': {command!r}")
    for key in ("sha256", "source_policy_sha256"):
        if not isinstance(doc.get(key), str) or not _SHA256.match(doc[key]):
            raise ValueError(f"cluster policy: {key!r} is not 64 hex digits: {doc.get(key)!r}")
    rule = doc.get("rule")  # a rule's policy (trainer.rules) names it instead of its source
    if rule is not None and (not isinstance(rule, str) or not rule.isprintable() or "*/" in rule):
        raise ValueError(f"cluster policy: 'rule' must be printable text without '*/': {rule!r}")
    data = cluster_data(doc)
    if goal_distance_of(doc) != "waypoint":
        raise ValueError(
            f"cluster policy: learned with goal_distance = {goal_distance_of(doc)!r}; the C "
            "runtime computes d to the current waypoint (nav_runtime.c, eq. 7)"
        )
    means, vel = data["means"], data["velocities"]
    k = len(vel)
    features = features_of(data["last_count"], data["room"])
    last = k if data["last_count"] is None else data["last_count"]
    arrays = [data[key] for key in ("lo", "hi", "offset", "scale")]
    crc = policy_crc32(HEADER_FORMAT_VERSION, features, last, *arrays, means, vel)
    rows = ",\n".join("    {" + ", ".join(_f32(x) for x in m) + "}" for m in means)
    p, P = prefix, prefix.upper()
    flags = " | ".join(
        name for bit, name in ((1, "NAV_POLICY_F_LAST"), (2, "NAV_POLICY_F_ROOM")) if features & bit
    )
    sets = (
        f"/* clusters 0..{last - 1} serve the leg to the destination, {last}..{k - 1} the legs "
        "before it */"
        if data["last_count"] is not None
        else "/* one set of clusters for every leg */"
    )

    def vec(name: str, values, what: str) -> list[str]:
        return [
            f"/* {what} */",
            f"static const float {p}_{name}[3] = {{" + ", ".join(map(_f32, values)) + "};",
        ]

    lines = [
        "/* DO NOT EDIT: generated by",
        f" *   {command}",
        f" * from the cluster policy sha256 {doc['sha256']}",
        (
            f" * of the learned policy sha256 {doc['source_policy_sha256']}."
            if rule is None
            else f" * that drives as the rule {rule}."
        ),
        " * Regenerate with that command; tests/test_c_policy.py checks this header. */",
        f"#ifndef {guard}",
        f"#define {guard}",
        "",
        '#include "nav_policy.h"',
        "",
        f"#define {P}_CLUSTERS {k}u",
        f"#define {P}_LAST_CLUSTERS {last}u",
        "/* CRC-32 of version, features, count, last_count, lo, hi, offset, scale, means, velocity",
        " * (see nav_policy.h) */",
        f"#define {P}_CRC32 0x{crc:08X}u",
        "",
        *vec(
            "lo",
            arrays[0],
            "(d m, phi rad, h nats) are clamped to [lo, hi], the range learned over",
        ),
        *vec("hi", arrays[1], "the top of that range"),
        *vec("offset", arrays[2], "normalized = (clamp(x) - offset) * scale"),
        *vec("scale", arrays[3], "the scale of each feature"),
        sets,
        f"static const float {p}_means[][3] = {{",
        rows,
        "};",
        "/* cluster velocities, m/s: the target velocity of each cluster's cell */",
        f"static const float {p}_velocity[] = {{" + ", ".join(map(_f32, vel)) + "};",
        "",
        "/* the count agrees with both arrays, or this does not compile */",
        f"typedef char {p}_means_check[(sizeof {p}_means / sizeof {p}_means[0] == {P}_CLUSTERS)"
        " ? 1 : -1];",
        f"typedef char {p}_velocity_check[(sizeof {p}_velocity / sizeof {p}_velocity[0] == "
        f"{P}_CLUSTERS) ? 1 : -1];",
        "",
        "/* the descriptor nav_policy_init() binds */",
        f"static const nav_policy_data_t {p}_data = {{",
        f"    .version = {HEADER_FORMAT_VERSION}u,",
        f"    .features = {flags or '0u'},",
        f"    .count = {P}_CLUSTERS,",
        f"    .last_count = {P}_LAST_CLUSTERS,",
        f"    .lo = {p}_lo,",
        f"    .hi = {p}_hi,",
        f"    .offset = {p}_offset,",
        f"    .scale = {p}_scale,",
        f"    .means = &{p}_means[0][0],",
        f"    .velocity = {p}_velocity,",
        f"    .means_len = (uint32_t)(sizeof {p}_means / sizeof(float)),",
        f"    .velocity_len = (uint32_t)(sizeof {p}_velocity / sizeof(float)),",
        f"    .crc32 = {P}_CRC32,",
        "};",
        "",
        f"#endif /* {guard} */",
        "",
    ]
    return "\n".join(lines)


def _c_floats(vals) -> str:
    """Numbers as C float literals: each double's repr with an f suffix (the compiler rounds it
    to the float numpy's float32 is)."""
    out = []
    for v in vals:
        if not np.isfinite(v):
            raise ValueError(f"parameters must be finite, got {v!r}")
        out.append(f"{float(v)!r}f")
    return ", ".join(out)


def _cia402_lines(drives) -> list[str]:
    """nav_params.h's CiA 402 part: the drives of a drive file and the frames the board's
    receive filter lets through for them."""
    if drives is None:
        return []
    pol = -1 if drives.invert_right else 1
    ids = [
        b + n
        for n in (drives.left_node, drives.right_node)
        for b in (0x80, 0x180, 0x280, 0x580, 0x700)
    ]
    writes = drives.commissioning()
    table = [
        f"  {{.index = 0x{w.index:04X}u, .subindex = {w.subindex}u, .size = {w.size}u"
        + (" | NAV_CIA402_SDO_PLUS_NODE_ID" if w.plus_node_id else "")
        + f", .value = 0x{w.value:X}u}},"
        for w in writes
    ]
    return [
        "#define FW_MOTOR_CIA402 1",
        "/* written to each drive over SDO before it is started (Cia402Params.commissioning) */",
        "static const nav_cia402_sdo_t fw_cia402_sdo[] = {",
        *table,
        "};",
        "static const nav_cia402_params_t fw_cia402 = {",
        f"  .node_id = {{{drives.left_node}u, {drives.right_node}u}},",
        f"  .controller_id = {drives.controller_node}u,",
        f"  .counts_per_m = {drives.counts_per_m!r}f,",
        f"  .polarity = {{1, {pol}}},",
        f"  .drive_timeout_ticks = {drives.drive_timeout_ticks}u,",
        f"  .enable_timeout_ticks = {drives.enable_timeout_ticks}u,",
        "  .sdo = fw_cia402_sdo,",
        f"  .n_sdo = {len(writes)}u,",
        f"  .sdo_timeout_ticks = {drives.sdo_timeout_ticks}u,",
        f"  .following_tolerance = {round(drives.following_tolerance * drives.counts_per_m)},",
        f"  .following_ticks = {drives.following_ticks}u,",
        "};",
        "#define FW_CIA402_IDS " + ", ".join(f"0x{i:03X}u" for i in ids),
    ]


def _fields(indent: str = "    ", **values) -> list[str]:
    """Designated initializer lines `.name = value,`: floats with an f suffix (repr: the double
    written exactly), integers unsigned."""
    out = []
    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise TypeError(f"{name} = {v!r} is not a number")
        out.append(
            f"{indent}.{name} = {v}u," if isinstance(v, int) else f"{indent}.{name} = {v!r}f,"
        )
    return out


def params_header(cfg, drives=None, cmd: str | None = None) -> str:
    """nav_params.h: the runtime and node parameters of `cfg` (a config, configs/blurnav.toml
    by default) for the programs that link the C runtime without Python (a firmware, the
    SocketCAN program): `nav_node_params_default()` fills a nav_node_params_t with them; with
    `drives` (a Cia402Params, a drive file) the CiA 402 motor profile's too. `cmd` is the
    command the banner names (`blurnav header --params …` by default)."""
    from blurnav.runtime_py.c_core import check_c_state

    check_c_state(cfg)
    cmd = cmd or f"blurnav header --params nav_params.h --config {Path(cfg.source).name}"
    f, c = cfg.filter, cfg.controller
    g = cfg.geometry
    w, k = cfg.world, cfg.can
    P0 = [w.init_xy_std**2, 0, 0, 0, w.init_xy_std**2, 0, 0, 0, w.init_theta_std**2]
    return "\n".join(
        [
            f"/* DO NOT EDIT: generated by `{cmd}` */",
            "#ifndef NAV_PARAMS_H",
            "#define NAV_PARAMS_H",
            '#include "nav_node.h"',
            "#include NAV_POLICY_DATA /* the policy header the build names */",
            "/* designated initializers: a field reordered or renamed in nav_ukf.h,",
            "   nav_controller.h or nav_runtime.h fails the build instead of swapping values */",
            "static const nav_runtime_params_t fw_params = {",
            "  .ukf = {",
            *_fields(
                alpha=f.alpha,
                beta=f.beta,
                kappa=f.kappa,
                wheel_noise_rel=f.wheel_noise_rel,
                wheel_noise_abs=f.wheel_noise_abs,
                yaw_noise_per_m=f.yaw_noise_per_m,
                range_std=f.range_std,
                bearing_std=f.bearing_std,
                wheel_base=g.wheel_base,
                gate_chi2=f.gate_chi2,
                max_observations=f.max_observations,
                recover_frames=f.recover_frames,
                recover_std_xy=f.recover_std_xy,
                recover_std_theta=f.recover_std_theta,
            ),
            "  },",
            "  .controller = {",
            *_fields(
                k_heading=c.k_heading,
                max_turn_rate=c.max_turn_rate,
                hold_radius=c.hold_radius,
                wheel_base=g.wheel_base,
                camera_offset=g.camera_offset,
                max_wheel_speed=g.max_wheel_speed,
                lookahead=c.lookahead,
            ),
            "  },",
            *_fields(
                indent="  ", waypoint_reach=c.waypoint_reach, decision_ticks=cfg.decision_ticks
            ),
            "  .policy = &nav_policy_data,",
            "};",
            f"#define FW_P0 {{{_c_floats(P0)}}}",
            f"#define FW_MAX_DELTA_COUNTER {k.max_delta_counter}u",
            f"#define FW_FEEDBACK_TIMEOUT_TICKS {k.feedback_timeout_ticks}u",
            f"#define FW_FEEDBACK_RECOVER_TICKS {k.feedback_recover_ticks}u",
            *_cia402_lines(drives),
            "/* the node's parameters of this config (and drive file): every board program takes",
            "   them from here */",
            "static inline void nav_node_params_default(nav_node_params_t *p)",
            "{",
            "    const nav_node_params_t d = {",
            "        .runtime = fw_params,",
            "        .P0 = FW_P0,",
            "        .max_delta_counter = FW_MAX_DELTA_COUNTER,",
            "        .feedback_timeout_ticks = FW_FEEDBACK_TIMEOUT_TICKS,",
            "        .feedback_recover_ticks = FW_FEEDBACK_RECOVER_TICKS,",
            *(
                ["        .motor_profile = NAV_MOTOR_CIA402,", "        .cia402 = fw_cia402,"]
                if drives is not None
                else ["        .motor_profile = NAV_MOTOR_BLURNAV,"]
            ),
            "    };",
            "    *p = d;",
            "}",
            "#endif",
            "",
        ]
    )


def write_header(text: str, path: str | Path) -> Path:
    """Write atomically (`write_text_atomic`). An unwritable path raises OSError and leaves no
    partial file behind."""
    return write_text_atomic(path, text)
