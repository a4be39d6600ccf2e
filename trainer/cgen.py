"""Generate the C policy header from a compressed-policy document.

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

__all__ = ["HEADER_FORMAT_VERSION", "policy_crc32", "policy_header", "write_header"]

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
        f" * of the learned policy sha256 {doc['source_policy_sha256']}.",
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


def write_header(text: str, path: str | Path) -> Path:
    """Write atomically (`write_text_atomic`). An unwritable path raises OSError and leaves no
    partial file behind."""
    return write_text_atomic(path, text)
