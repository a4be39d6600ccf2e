"""The firmware: cross-build for the Cortex-M4F of QEMU's MPS2-AN386, its memory
budget, and its tests on the emulated MCU.

`python -m tools.firmware build` (= `make firmware`) compiles the runtime with
arm-none-eabi-gcc and prints flash / RAM of the runtime objects alone and the worst-case stack
(from -fstack-usage and GCC's call graph, -fcallgraph-info). `python -m tools.firmware test`
(= `make firmware-test`) runs the on-target tests (board/mps2_an386/fw_test.c) under
qemu-system-arm and checks the recorded traces against the host float build.
"""

import argparse
import hashlib
import json
import re
import shlex
import shutil
import socket
import struct
import subprocess
import sys
import time
from pathlib import Path

import can
import numpy as np

from blurnav.protocol.codec import Codec
from blurnav.runtime_py.can_node import MODES
from blurnav.runtime_py.cbuild import C_DIR, ROOT, STRICT, can_codec
from blurnav.trainer.config import load_config

__all__ = ["INSTALL_HINT", "build_firmware", "memory_report", "run_firmware_tests", "toolchain"]

BOARD = C_DIR / "board" / "mps2_an386"
OUT = ROOT / "build" / "firmware"
FIXTURE_H = C_DIR / "fixtures" / "nav_policy_data.h"
FIXTURE_JSON = ROOT / "tests" / "data" / "clusters_fixture.json"
"""The cluster policy FIXTURE_H is generated from."""
TRACES = ["trace_hallway_dual.json", "trace_hallway_fast.json"]
CPU = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]
# the host build's strict flags (runtime_py.cbuild.STRICT), without -fPIC, with dead-code sections
CFLAGS = [f for f in STRICT if f != "-fPIC"] + ["-ffunction-sections", "-fdata-sections"]
INSTALL_HINT = (
    "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm "
    "(.ci/run installs them)"
)
CLOCK_HZ = 168e6
INSNS_PER_SYSTICK = 40  # 25 MHz SysTick at 1 ns per instruction (-icount shift=0)


def toolchain() -> str | None:
    """None when the cross compiler and QEMU are there, else what is missing."""
    missing = [
        t
        for t in ("arm-none-eabi-gcc", "arm-none-eabi-size", "qemu-system-arm")
        if shutil.which(t) is None
    ]
    return f"missing {', '.join(missing)}: {INSTALL_HINT}" if missing else None


def _run(cmd, **kw):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if p.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed ({p.returncode}):\n{p.stderr}{p.stdout}")
    return p


def _link(objs: list[Path], elf: Path) -> Path:
    """An image for the board: our startup (no crt0), newlib-nano with semihosting, libm."""
    libs = ["-lc_nano", "-lrdimon_nano", "-lm", "-lgcc"]
    _run(
        [
            "arm-none-eabi-gcc",
            *CPU,
            "-nostartfiles",
            "-T",
            BOARD / "mps2_an386.ld",
            "--specs=nano.specs",
            "-Wl,--gc-sections",
            *objs,
            "-Wl,--start-group",
            *libs,
            "-Wl,--end-group",
            "-o",
            elf,
        ]
    )
    return elf


def _runtime_sources(codec: Path) -> list[Path]:
    return sorted((C_DIR / "src").glob("*.c")) + [codec / "nav_can.c"]


def _c_array(vals) -> str:
    return ", ".join(f"{float(v)!r}f" if np.isfinite(v) else "0.0f" for v in vals)


def _cia402_lines(drives) -> list[str]:
    """nav_params.h's CiA 402 part: the drives of a drive file and the frames the board's
    receive filter lets through for them."""
    if drives is None:
        return []
    pol = -1 if drives.invert_right else 1
    ids = [
        b + n for n in (drives.left_node, drives.right_node) for b in (0x80, 0x180, 0x280, 0x700)
    ]
    return [
        "#define FW_MOTOR_CIA402 1",
        "static const nav_cia402_params_t fw_cia402 = {",
        f"  .node_id = {{{drives.left_node}u, {drives.right_node}u}},",
        f"  .controller_id = {drives.controller_node}u,",
        f"  .counts_per_m = {drives.counts_per_m!r}f,",
        f"  .polarity = {{1, {pol}}},",
        f"  .drive_timeout_ticks = {drives.drive_timeout_ticks}u,",
        f"  .enable_timeout_ticks = {drives.enable_timeout_ticks}u,",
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


def params_header(cfg, drives=None) -> str:
    """nav_params.h: the runtime and node parameters of `cfg` (configs/blurnav.toml) for the
    builds that run without Python: the firmware and the SocketCAN program; with `drives` (a
    Cia402Params) also the CiA 402 motor profile's."""
    from blurnav.runtime_py.c_core import check_c_state

    check_c_state(cfg)
    f, c = cfg.filter, cfg.controller
    g = cfg.geometry
    w, k = cfg.world, cfg.can
    P0 = [w.init_xy_std**2, 0, 0, 0, w.init_xy_std**2, 0, 0, 0, w.init_theta_std**2]
    return "\n".join(
        [
            f"/* DO NOT EDIT: generated by tools.firmware from {cfg.source} */",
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
            ),
            "  },",
            *_fields(
                indent="  ", waypoint_reach=c.waypoint_reach, decision_ticks=cfg.decision_ticks
            ),
            "  .policy = &nav_policy_data,",
            "};",
            f"#define FW_P0 {{{_c_array(P0)}}}",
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


def trace_header(cfg) -> str:
    """fw_traces.h: the recorded sensor logs (and nav_params.h, the parameters)."""
    from blurnav.sim.scenario import leg_rooms, load_scenario

    lines = [
        "/* DO NOT EDIT: generated by tools.firmware from tests/data/trace_hallway_*.json */",
        '#include "nav_params.h"',
        "",
        "typedef struct { float odo[2]; uint32_t first_obs, n_obs; } fw_tick_t;",
        "typedef struct { const char *name; float waypoints[8][2]; float rooms[8];"
        " uint32_t n_waypoints; float x0[3]; float P0[9]; uint32_t first_tick, n_ticks; }"
        " fw_trace_t;",
    ]
    ticks, obs, traces = [], [], []
    for name in TRACES:
        t = json.loads((ROOT / "tests" / "data" / name).read_text())
        sc = load_scenario(t["scenario"])
        first = len(ticks)
        for tk in t["ticks"]:
            rows = np.array(tk["rows"]).reshape(-1, 4)
            ticks.append((tk["odometry"], len(obs), len(rows)))
            obs += [tuple(r) for r in rows]
        wps = [list(w) for w in sc.waypoints] + [[0.0, 0.0]] * (8 - len(sc.waypoints))
        rooms = list(leg_rooms(sc, cfg.world.lost_margin)) + [1.0] * (8 - len(sc.waypoints))
        traces.append(
            (
                Path(name).stem.replace("trace_", ""),
                wps,
                rooms,
                len(sc.waypoints),
                t["x0"],
                np.ravel(t["P0"]),
                first,
                len(t["ticks"]),
            )
        )
    lines.append(f"static const nav_obs_t fw_obs[{max(len(obs), 1)}] = {{")
    lines += [f"  {{{_c_array(o)}}}," for o in obs] or ["  {0}"]
    lines.append("};")
    lines.append(f"static const fw_tick_t fw_ticks[{len(ticks)}] = {{")
    lines += [f"  {{{{{_c_array(o)}}}, {a}u, {n}u}}," for o, a, n in ticks]
    lines.append("};")
    lines.append(f"#define FW_N_TRACES {len(traces)}u")
    lines.append(f"static const fw_trace_t fw_traces[{len(traces)}] = {{")
    for nm, wps, rooms, n, x0, P0, first, nt in traces:
        w = ", ".join(f"{{{_c_array(p)}}}" for p in wps)
        lines.append(
            f'  {{"{nm}", {{{w}}}, {{{_c_array(rooms)}}}, {n}u, {{{_c_array(x0)}}}, '
            f"{{{_c_array(P0)}}}, {first}u, {nt}u}},"
        )
    lines.append("};")
    return "\n".join(lines) + "\n"


def build_firmware(cfg=None, prop_steps: int = 20000) -> dict:
    """Cross-compile the runtime objects and the test image; returns paths."""
    cfg = cfg or load_config()
    OUT.mkdir(parents=True, exist_ok=True)
    codec = can_codec()
    (OUT / "nav_params.h").write_text(params_header(cfg))
    (OUT / "fw_traces.h").write_text(trace_header(cfg))
    inc = [f"-I{C_DIR / 'include'}", f"-I{codec}", f"-I{OUT}"]
    defs = [f'-DNAV_POLICY_DATA="{FIXTURE_H}"', "-DNAV_CIA402=0"]
    objs = runtime_objects(OUT, ["-DNAV_CIA402=0"])  # blurnav's own drives
    harness = []
    for src, extra in (
        (BOARD / "startup.c", []),
        (BOARD / "fw_test.c", []),
        (
            C_DIR / "tests" / "prop_ukf.c",
            ["-Dmain=prop_main", "-Wno-conversion", "-Wno-double-promotion"],
        ),
    ):
        o = OUT / ("h_" + src.stem + ".o")
        flags = [x for x in CFLAGS if x != "-Wpedantic"] + extra
        _run(
            [
                "arm-none-eabi-gcc",
                *CPU,
                *flags,
                f'-DFW_PROP_STEPS="{prop_steps}"',
                *inc,
                *defs,
                "-c",
                src,
                "-o",
                o,
            ]
        )
        harness.append(o)
    node_objs = [OUT / "h_startup.o", OUT / "n_fw_node.o"]  # the board's startup, strict C
    _run(
        [
            "arm-none-eabi-gcc",
            *CPU,
            *CFLAGS,
            *inc,
            *defs,
            "-c",
            BOARD / "fw_node.c",
            "-o",
            node_objs[1],
        ]
    )
    node_elf = _link([*node_objs, *objs], OUT / "blurnav_fw_node.elf")
    elf = _link([*harness, *objs], OUT / "blurnav_fw_test.elf")
    return {
        "objects": objs,
        "objects_cia402": runtime_objects(OUT / "cia402", ["-DNAV_CIA402=1"]),
        "elf": elf,
        "node_elf": node_elf,
    }


def runtime_objects(out: Path, defines: list[str]) -> list[Path]:
    """The runtime objects alone, strict flags with stack usage, built with `defines` (the
    memory report of another build configuration, e.g. the CiA 402 profile compiled in). They
    hold no policy: the program that links them binds one (nav_params.h's fw_params)."""
    out.mkdir(parents=True, exist_ok=True)
    codec = can_codec()
    objs = []
    for src in _runtime_sources(codec):
        o = out / (src.stem + ".o")
        _run(
            [
                "arm-none-eabi-gcc",
                *CPU,
                *CFLAGS,
                "-fstack-usage",
                "-fcallgraph-info=su",
                f"-I{C_DIR / 'include'}",
                f"-I{codec}",
                f"-I{OUT}",
                *defines,
                "-c",
                src,
                "-o",
                o,
            ],
            cwd=out,
        )
        objs.append(o)
    return objs


STM32 = C_DIR / "board" / "stm32f405"
OPENOCD = [
    "openocd", "-f", "interface/stlink.cfg", "-f", "target/stm32f4x.cfg", "-c",
]  # fmt: skip
"""ST-LINK (the STM32F4DISCOVERY's on-board probe, or a separate one) to an STM32F4 target."""


def _cc(src: Path, obj: Path, flags: list, cwd: Path | None = None) -> Path:
    _run(["arm-none-eabi-gcc", *CPU, *flags, "-c", src, "-o", obj], cwd=cwd)
    return obj


MAIN_POLICY_H = ROOT / "runtime_c" / "generated" / "nav_policy_data.h"
"""The main policy's header, written by `make compress`."""


def build_stm32(cfg=None, qemu: bool = False, drives=None, policy_h: Path | None = None) -> dict:
    """The node firmware for an STM32F405/407 board (runtime_c/board/stm32f405): the runtime
    objects (strict flags, stack usage), the board layer, linked for its flash and RAM, with the
    main policy's header when `make compress` has written it (else the kept fixture), or the
    policy header `policy_h`. `qemu`
    builds the image that QEMU's netduinoplus2 runs: its boot report, then an exit. `drives` (a
    Cia402Params) builds it for CiA 402 drives (the CiA 402 master compiled in)."""
    cfg = cfg or load_config()
    name = "stm32f405" + ("_cia402" if drives is not None else "") + ("_qemu" if qemu else "")
    out = OUT / name
    out.mkdir(parents=True, exist_ok=True)
    codec = can_codec()
    (out / "nav_params.h").write_text(params_header(cfg, drives))
    if policy_h is None:
        policy_h = MAIN_POLICY_H if MAIN_POLICY_H.exists() else FIXTURE_H
    inc = [f"-I{C_DIR / 'include'}", f"-I{codec}", f"-I{out}", f"-I{STM32}"]
    defs = [f'-DNAV_POLICY_DATA="{policy_h}"', f"-DNAV_CIA402={int(drives is not None)}"]
    defs += ["-DFW_QEMU"] if qemu else []
    su = ["-fstack-usage", "-fcallgraph-info=su"]
    objs = [
        _cc(src, out / (src.stem + ".o"), [*CFLAGS, *su, *inc, *defs], cwd=out)
        for src in _runtime_sources(codec)
    ]
    # the vector table's first entry is the stack's address as a function pointer, which ISO C
    # does not allow: startup.c alone builds without -Wpedantic (as the MPS2 image's does)
    loose = [x for x in CFLAGS if x != "-Wpedantic"]
    board = [
        _cc(
            STM32 / f"{n}.c",
            out / f"b_{n}.o",
            [*(loose if n == "startup" else CFLAGS), *su, *inc, *defs],
            cwd=out,
        )  # fmt: skip
        for n in ("startup", "fw_main", "nav_bxcan")
    ]
    elf = out / "blurnav_node.elf"
    _run(
        [
            "arm-none-eabi-gcc",
            *CPU,
            "-nostartfiles",
            "-T",
            STM32 / "stm32f405.ld",
            "--specs=nano.specs",
            "--specs=nosys.specs",
            "-Wl,--gc-sections",
            *board,
            *objs,
            "-Wl,--start-group",
            "-lc_nano",
            "-lm",
            "-lgcc",
            "-Wl,--end-group",
            "-o",
            elf,
        ]  # fmt: skip
    )
    binary = elf.with_suffix(".bin")
    _run(["arm-none-eabi-objcopy", "-O", "binary", elf, binary])
    return {"objects": objs, "board_objects": board, "elf": elf, "bin": binary, "policy": policy_h}


def image_size(elf: Path) -> dict[str, int]:
    """Flash (text + data) and static RAM (data + bss) of a whole linked image."""
    p = _run(["arm-none-eabi-size", "-B", elf])
    text, data, bss = (int(x) for x in p.stdout.splitlines()[1].split()[:3])
    return {"flash": text + data, "ram": data + bss}


def run_stm32_qemu(elf: Path, timeout: int = 120) -> dict:
    """The FW_QEMU image on QEMU's netduinoplus2 (an STM32F405 without bxCAN or RCC models):
    its boot report on USART1 and its exit code."""
    cmd = [
        "qemu-system-arm", "-M", "netduinoplus2", "-nographic", "-monitor", "none",
        "-serial", "stdio", "-semihosting-config", "enable=on,target=native", "-kernel", elf,
    ]  # fmt: skip
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout)
    lines = [x.strip() for x in p.stdout.replace("\r", "").splitlines() if x.strip()]
    return {"returncode": p.returncode, "lines": lines, "stderr": p.stderr}


def flash_command(elf: Path) -> list[str]:
    """The OpenOCD command that programs, verifies and resets an STM32F4 through an ST-LINK."""
    return [*OPENOCD, f"program {elf} verify reset exit"]


def _sections(obj: Path) -> dict[str, int]:
    out = _run(["arm-none-eabi-size", "-A", obj]).stdout
    sec: dict[str, int] = {}
    for line in out.splitlines():
        m = re.match(r"^(\.\S+)\s+(\d+)\s+\d+", line)
        if m:
            sec[m.group(1)] = sec.get(m.group(1), 0) + int(m.group(2))
    return sec


def _worst_stack(objs: list[Path]) -> tuple[int, list[str]]:
    """Worst-case stack over the call graph of the runtime objects (GCC .ci files): the deepest
    sum of frame sizes along any call chain; library calls (libm) count 0 here and are listed."""
    frames, edges = {}, {}
    for o in objs:
        ci = o.with_suffix(".ci")
        text = ci.read_text()
        for m in re.finditer(r'node: \{ title: "([^"]+)" label: "[^\n]*?\\n(\d+) bytes', text):
            frames[m.group(1)] = int(m.group(2))
        for m in re.finditer(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', text):
            edges.setdefault(m.group(1), set()).add(m.group(2))
    memo: dict[str, tuple[int, list[str]]] = {}

    def depth(f, seen=()):
        if f in memo:
            return memo[f]
        best = (0, [])
        for g in sorted(edges.get(f, ())):
            if g in seen:
                continue
            d = depth(g, (*seen, f))
            if d[0] > best[0]:
                best = d
        memo[f] = (frames.get(f, 0) + best[0], [f, *best[1]])
        return memo[f]

    worst, chain = max((depth(f) for f in sorted(frames)), key=lambda t: t[0])
    return worst, [c.rsplit(":", 1)[-1] for c in chain]  # "path/file.c:static_fn" -> "static_fn"


def policy_rodata(header: Path) -> int:
    """Flash of one policy's data (its arrays and its nav_policy_data_t descriptor): a unit that
    includes the generated `header` and keeps the descriptor, built as the firmware is."""
    OUT.mkdir(parents=True, exist_ok=True)
    tag = hashlib.sha256(str(header).encode()).hexdigest()[:8]
    src, obj = OUT / f"policy_{tag}.c", OUT / f"policy_{tag}.o"
    src.write_text(
        "#include NAV_POLICY_DATA\n"
        "extern const nav_policy_data_t *const nav_policy_keep;\n"
        "const nav_policy_data_t *const nav_policy_keep = &nav_policy_data;\n"
    )
    inc = [f"-I{C_DIR / 'include'}", f'-DNAV_POLICY_DATA="{header}"']
    _run(["arm-none-eabi-gcc", *CPU, *CFLAGS, *inc, "-c", src, "-o", obj])
    keep = 4  # the pointer that keeps the descriptor: not policy data
    return sum(v for k, v in _sections(obj).items() if k.startswith(".rodata")) - keep


def memory_report(objs: list[Path], policy_h: Path = FIXTURE_H) -> dict:
    """Flash and RAM per runtime object, the worst-case stack, and the policy data of `policy_h`
    (and of the main job's header, when it exists)."""
    per = {o.stem: _sections(o) for o in objs}

    def total(keys):
        return {
            n: sum(v for k, v in s.items() if any(k.startswith(p) for p in keys))
            for n, s in per.items()
        }

    flash = total((".text", ".rodata"))
    ram = total((".data", ".bss"))
    stack, chain = _worst_stack(objs)
    policy = policy_rodata(policy_h)
    main_h = ROOT / "runtime_c" / "generated" / "nav_policy_data.h"
    main_policy = policy_rodata(main_h) if main_h.exists() else None  # the main job's (compress)
    return {
        "flash": flash,
        "ram": ram,
        "stack": stack,
        "stack_chain": chain,
        "policy_rodata": policy,
        "main_policy_rodata": main_policy,
    }


def run_firmware_tests(elf: Path, timeout: int = 600) -> dict:
    cmd = [
        "qemu-system-arm",
        "-M",
        "mps2-an386",
        "-nographic",
        "-monitor",
        "none",
        "-serial",
        "none",
        "-icount",
        "shift=0",
        "-semihosting-config",
        "enable=on,target=native",
        "-kernel",
        str(elf),
    ]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    rows, tests, bench, sizes = [], [], None, ""
    for line in p.stdout.splitlines():
        if line.startswith("T "):
            rows.append(line.split()[1:])
        elif line.startswith("test "):
            tests.append(line)
        elif line.startswith("state sizes:"):
            sizes = line
        elif line.startswith("bench "):
            b = line.split()
            bench = (int(b[2]), int(b[4]))
    return {
        "returncode": p.returncode,
        "stdout": p.stdout,
        "stderr": p.stderr,
        "rows": rows,
        "tests": tests,
        "bench": bench,
        "sizes": sizes,
    }


def host_reference(cfg=None) -> dict[str, list]:
    """The same traces through the host float build (cffi), per tick: status, x, h, P00,
    v_target, v_left, v_right, goal."""
    cfg = cfg or load_config()
    from blurnav.runtime_py.c_core import CPolicyData, c_module, runtime_params
    from blurnav.runtime_py.policies.clusters import ClusterPolicy

    m = c_module(False)
    ffi, lib = m.ffi, m.lib
    data = CPolicyData(m, ClusterPolicy.load(FIXTURE_JSON))
    out = {}
    for name in TRACES:
        t = json.loads((ROOT / "tests" / "data" / name).read_text())
        from blurnav.sim.scenario import leg_rooms, load_scenario

        sc = load_scenario(t["scenario"])
        p = runtime_params(m, cfg, data)
        rt = ffi.new("nav_runtime_t *")
        f32 = lambda a: [float(np.float32(v)) for v in a]  # noqa: E731 - the target's inputs
        wps = ffi.new("float[][2]", [f32(w) for w in sc.waypoints])
        rooms = ffi.new("float[]", f32(leg_rooms(sc, cfg.world.lost_margin)))
        assert (
            lib.nav_runtime_init(
                rt, p, wps, rooms, len(sc.waypoints), f32(t["x0"]), f32(np.ravel(t["P0"]))
            )
            == 0
        )
        cmd = ffi.new("nav_wheel_cmd_t *")
        rows = []
        for tk in t["ticks"]:
            r = np.array(tk["rows"]).reshape(-1, 4)
            obs = ffi.new("nav_obs_t[]", [tuple(f32(x)) for x in r] or 1)
            st = lib.nav_runtime_step(rt, *f32(tk["odometry"]), obs, len(r), cmd)
            rows.append(
                [
                    st,
                    rt.ukf.x[0],
                    rt.ukf.x[1],
                    rt.ukf.x[2],
                    rt.h,
                    rt.ukf.P[0],
                    rt.v_target,
                    cmd.v_left,
                    cmd.v_right,
                    rt.goal_index,
                ]
            )
        out[Path(name).stem.replace("trace_", "")] = rows
    return out


def closed_loop(node_elf: Path, seed: int = 1, cfg=None) -> dict:
    """One hallway HIL episode with the firmware as the controller, and the same seed with the C
    runtime in process (float build, the fixture policy both): outcomes, times, and how many of
    the controller's frames are byte-identical tick by tick."""
    from blurnav.runtime_py.policies.clusters import ClusterPolicy
    from blurnav.sim.scenario import load_scenario
    from blurnav.trainer.hil import run_hil_episode

    cfg = cfg or load_config()
    sc = load_scenario("hallway")
    policy = ClusterPolicy.load(FIXTURE_JSON)
    out = {}
    firmware = {"controller": lambda bus: FirmwareController(bus, node_elf)}
    for name, kw in (("firmware", firmware), ("host", {"double": False})):
        sent: list[bytes] = []
        r = run_hil_episode(
            cfg,
            sc,
            policy,
            seed,
            **kw,
            sync_seed=seed,  # the same epoch and Tick offset for both: the same frames
            on_tick=lambda k, n, s=sent: s.extend(bytes(m.data) for m in n["nav"].sent),
        )
        out[name] = {"outcome": r.outcome, "time_s": r.time_s, "ticks": r.ticks, "sent": sent}
    a, b = out["firmware"].pop("sent"), out["host"].pop("sent")
    out["frames"] = max(len(a), len(b))
    out["same_frames"] = sum(x == y for x, y in zip(a, b, strict=False))
    return out


def _f(h: str) -> float:
    return struct.unpack("<f", struct.pack("<I", int(h, 16)))[0]


# scale below which a difference counts as absolute (x, y m; theta rad; h nats; P00 m^2;
# v_target, v_left, v_right m/s): a coordinate near 0 has no meaningful relative error
FLOORS = (1.0, 1.0, 1.0, 1.0, 1e-6, 0.1, 0.1, 0.1)


def compare(target_rows, host: dict) -> dict:
    """Worst relative difference of the continuous outputs (relative to max(|host|, FLOORS)),
    and discrete mismatches (status, goal, v_target)."""
    worst, mismatches, n = 0.0, 0, 0
    for r in target_rows:
        name, k = r[0], int(r[1])
        h = host[name][k]
        st, vals, goal = int(r[2]), [_f(x) for x in r[3:11]], int(r[11])
        ref = h[1:9]
        for a, b, fl in zip(vals, ref, FLOORS, strict=True):
            worst = max(worst, abs(a - b) / max(abs(b), fl))
        mismatches += (st != h[0]) + (goal != h[9]) + (vals[5] != np.float32(ref[5]))
        n += 1
    return {"ticks": n, "worst_rel": worst, "discrete_mismatches": mismatches}


def _report_runtime(rep: dict, policy: str = "fixture header", header: bool = True) -> None:
    fl, ra = sum(rep["flash"].values()), sum(rep["ram"].values())
    if header:
        print("runtime objects alone (no libc, startup or test harness):")
    print(
        f"  flash (.text + .rodata): {fl} B (target <= 16384); largest: "
        + ", ".join(f"{k} {v}" for k, v in sorted(rep["flash"].items(), key=lambda x: -x[1])[:4])
    )
    print(f"  RAM (.data + .bss): {ra} B (target <= 4096)")
    print(
        f"  worst-case stack: {rep['stack']} B (target <= 1024): " + " -> ".join(rep["stack_chain"])
    )
    print(
        f"  policy data (not in the runtime objects: arrays + descriptor, {policy}): "
        f"{rep['policy_rodata']} B (target <= 256)"
    )
    if rep["main_policy_rodata"] is not None and policy == "fixture header":
        print(
            f"  policy data of the main policy (runtime_c/generated/nav_policy_data.h): "
            f"{rep['main_policy_rodata']} B (target <= 256)"
        )


def _stm32(what: str, drives=None, policy_h: Path | None = None) -> int:
    if str(policy_h) == "fixture":
        policy_h = FIXTURE_H
    if what in ("build", "flash"):  # an image for a robot carries a policy someone chose
        policy_h = policy_h or MAIN_POLICY_H
        if not policy_h.is_file():
            print(
                f"{what}: no policy header at {policy_h}: run `make compress` first, or name "
                "one (make POLICY=H, --policy-header H; POLICY=fixture for the test fixture's); "
                "nothing built",
                file=sys.stderr,
            )
            return 2
    b = build_stm32(drives=drives, policy_h=policy_h)
    print(f"firmware {b['elf'].relative_to(ROOT)} (STM32F405/407, Cortex-M4F, -O2, float; "
          f"policy {b['policy'].relative_to(ROOT)})")  # fmt: skip
    shipped = "the main policy" if b["policy"] != FIXTURE_H else "fixture header"
    _report_runtime(memory_report(b["objects"], b["policy"]), shipped)
    board = {o.stem.removeprefix("b_"): sum(v for k, v in _sections(o).items()
                                             if k.startswith((".text", ".rodata")))
             for o in b["board_objects"]}  # fmt: skip
    print("board layer: " + ", ".join(f"{k} {v} B" for k, v in board.items()))
    size = image_size(b["elf"])
    print(f"whole image: flash {size['flash']} B of 1 MiB, static RAM {size['ram']} B of 128 KiB")
    if what == "build":
        return 0
    if what == "flash":
        cmd = flash_command(b["elf"])
        print("flash: " + shlex.join(cmd))
        if shutil.which("openocd") is None:
            print("flash: openocd is not installed (apt-get install openocd); nothing flashed",
                  file=sys.stderr)  # fmt: skip
            return 2
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if p.returncode != 0:
            tail = "\n".join(p.stderr.strip().splitlines()[-3:])
            print(f"flash: OpenOCD failed ({p.returncode}); is an ST-LINK probe connected?\n"
                  f"{tail}", file=sys.stderr)  # fmt: skip
            return 1
        print("flash: programmed and verified")
        return 0
    q = build_stm32(qemu=True, drives=drives)
    r = run_stm32_qemu(q["elf"])
    print("\n".join(f"  {x}" for x in r["lines"]))
    ok = r["returncode"] == 0 and "bxcan init: NAV_E_TIMEOUT" in r["lines"]
    ok = ok and "nav_node_init: 0" in r["lines"]
    print("firmware-test (netduinoplus2):", "PASS" if ok else f"FAIL (exit {r['returncode']})")
    return 0 if ok else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tools.firmware")
    ap.add_argument("what", choices=["build", "test", "flash"])
    ap.add_argument("--board", choices=["mps2-an386", "stm32f405"], default="mps2-an386")
    ap.add_argument(
        "--drives",
        metavar="TOML",
        help="stm32f405: build for the CiA 402 drives of this drive file (docs/cia402.md)",
    )
    ap.add_argument(
        "--policy-header",
        metavar="H",
        type=Path,
        help="stm32f405: the policy header to build in, or 'fixture' for the test fixture's "
        "(default: make compress's, runtime_c/generated/nav_policy_data.h, which build and "
        "flash require; test falls back to the fixture)",
    )
    args = ap.parse_args(argv)
    if args.drives is not None and args.board != "stm32f405":
        ap.error("--drives builds the STM32F405 node for CiA 402 drives: use --board stm32f405")
    drives = None
    if args.drives is not None:
        from blurnav.trainer.config import ConfigError, load_drives

        try:
            drives = load_drives(args.drives)
        except ConfigError as e:
            print(f"firmware: {e}", file=sys.stderr)
            return 2
    if (why := toolchain()) is not None:
        print(f"firmware: {why}", file=sys.stderr)
        return 2
    if args.board == "stm32f405":
        return _stm32(args.what, drives, args.policy_header)
    if args.what == "flash":
        print("flash: the MPS2-AN386 is an FPGA board QEMU emulates; flash --board stm32f405",
              file=sys.stderr)  # fmt: skip
        return 2
    b = build_firmware()
    rep = memory_report(b["objects"])
    print(f"firmware {b['elf'].relative_to(ROOT)} (Cortex-M4F, -O2, float)")
    _report_runtime(rep)
    rep402 = memory_report(b["objects_cia402"])
    print("with the CiA 402 motor profile compiled in (NAV_CIA402=1):")
    _report_runtime(rep402, header=False)
    if args.what == "build":
        return 0
    r = run_firmware_tests(b["elf"])
    print(f"{r['sizes']} B (caller-owned; a firmware holds one nav_node_t in .bss)")
    print("\n".join(r["tests"]))
    cmp = compare(r["rows"], host_reference())
    print(
        f"traces against the host float build: {cmp['ticks']} ticks, worst relative difference "
        f"{cmp['worst_rel']:.2e}, discrete mismatches {cmp['discrete_mismatches']}"
    )
    if r["bench"]:
        steps, counts = r["bench"]
        insns = counts * INSNS_PER_SYSTICK / steps
        print(
            f"runtime step on the target: {insns:.0f} instructions per step (SysTick x "
            f"{INSNS_PER_SYSTICK} under -icount shift=0, {steps} steps), "
            f"{insns / CLOCK_HZ * 1e6:.1f} us at 168 MHz and 1 instruction per cycle"
        )
    loop = closed_loop(b["node_elf"])
    fw, host = loop["firmware"], loop["host"]
    print(
        "closed loop on hallway, seed 1 (SLCAN over QEMU's UART): "
        f"firmware {fw['outcome']} in {fw['time_s']:.1f} s; "
        f"in-process C float {host['outcome']} in {host['time_s']:.1f} s; "
        f"identical controller frames {loop['same_frames']} of {loop['frames']}"
    )
    ok = r["returncode"] == 0 and cmp["worst_rel"] < 1e-4 and cmp["discrete_mismatches"] == 0
    ok = ok and loop["firmware"]["outcome"] == loop["host"]["outcome"] == "goal"
    print("firmware-test:", "PASS" if ok else f"FAIL (exit {r['returncode']})")
    return 0 if ok else 1


class FirmwareController:
    """The controller node as firmware on QEMU's MPS2-AN386: the image's UART0 speaks SLCAN on a
    loopback TCP port, and python-can's `slcan` interface bridges it to the HIL bus. Same
    interface as CanControllerNode (poll, tick, sent, mode); the fault counters come from the
    node's NAV_STATUS frames. The firmware closes its sync window at the camera's CAM_FRAME_END,
    so the bridge passes each tick's frames with that marker last."""

    def __init__(self, bus: can.BusABC, elf: Path, timeout_s: float = 30.0):
        self.bus, self.codec, self.timeout_s = bus, Codec(), timeout_s
        with socket.socket() as s:
            s.bind(("127.0.0.1", 0))
            port = s.getsockname()[1]
        cmd = [
            "qemu-system-arm",
            "-M",
            "mps2-an386",
            "-display",
            "none",
            "-monitor",
            "none",
            "-semihosting-config",
            "enable=on,target=native",
            "-serial",
            f"tcp:127.0.0.1:{port},server=on,wait=on",
            "-kernel",
            str(elf),
        ]
        self.qemu = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.link = can.Bus(
                    interface="slcan",
                    channel=f"socket://127.0.0.1:{port}",
                    bitrate=500000,
                    sleep_after_open=0,
                )
                break
            except can.CanError:
                if time.monotonic() > deadline or self.qemu.poll() is not None:
                    self.qemu.kill()
                    raise RuntimeError(f"QEMU's UART on port {port} never answered") from None
                time.sleep(0.05)
        self.pending: list[can.Message] = []
        self.sent: list[can.Message] = []
        self.status: dict = {"Mode": 0}

    def poll(self) -> int:
        n = 0
        while (msg := self.bus.recv(timeout=0)) is not None:
            self.pending.append(msg)
            n += 1
        return n

    def tick(self) -> list[can.Message]:
        frames = [m for m in self.pending if m.arbitration_id != 0x202]
        ends = [m for m in self.pending if m.arbitration_id == 0x202]
        self.pending = []
        if not ends:
            raise RuntimeError("the firmware closes its sync window at CAM_FRAME_END; none came")
        for m in frames + ends:
            self.link.send(m)
        out: list[can.Message] = []
        deadline = time.monotonic() + self.timeout_s
        while len(out) < 4:
            m = self.link.recv(timeout=0.5)
            if m is not None:
                out.append(m)
            elif time.monotonic() > deadline or self.qemu.poll() is not None:
                raise RuntimeError("the firmware did not answer the sync window")
        for m in out:
            self.bus.send(m)
        self.sent = out
        _, self.status = self.codec.decode(out[3])
        return out

    @property
    def mode(self) -> str:
        return MODES.get(int(self.status["Mode"]), str(self.status["Mode"]))

    @property
    def counters(self):
        return {k: int(v) for k, v in self.status.items() if k.startswith(("Rx", "Obs", "Feed"))}

    def close(self) -> int:
        """Close the link (the firmware then exits); returns QEMU's exit code."""
        self.link.shutdown()
        try:
            return self.qemu.wait(timeout=self.timeout_s)
        except Exception:
            self.qemu.kill()
            raise


if __name__ == "__main__":
    raise SystemExit(main())
