"""The node firmware for an STM32F405/407 board: built by runtime_c/Makefile's `firmware`
target with the parameters of a config (and a drive file), its memory report (flash and RAM
per runtime object and per part of the linked image, the worst-case stack from GCC's call
graph, the policy data), and its programming through an ST-LINK with OpenOCD. `blurnav
firmware build|flash` (= `make firmware|flash BOARD=stm32f405`) runs them; the emulated boards'
tests are tools/firmware.py's."""

import hashlib
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

from blurnav.runtime_py.cbuild import C_DIR, ROOT, STRICT, can_codec
from blurnav.trainer.cgen import params_header
from blurnav.trainer.config import load_config

__all__ = [
    "FIXTURE_H",
    "MAIN_POLICY_H",
    "build_stm32",
    "cross_toolchain",
    "image_breakdown",
    "image_size",
    "memory_report",
    "policy_rodata",
    "print_report",
    "report_runtime",
    "stm32",
]

OUT = ROOT / "build" / "firmware"
FIXTURE_H = C_DIR / "fixtures" / "nav_policy_data.h"
"""The kept policy header of the tests (POLICY=fixture)."""
CPU = ["-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16"]
# the host build's strict flags (runtime_py.cbuild.STRICT) optimized for size, as a flash part
# wants (runtime_c/Makefile's FW_CFLAGS), without -fPIC, with dead-code sections
CFLAGS = [f for f in STRICT if f not in ("-fPIC", "-O2")]
CFLAGS += ["-Os", "-ffunction-sections", "-fdata-sections"]
CROSS_HINT = "apt-get install gcc-arm-none-eabi libnewlib-arm-none-eabi (.ci/run installs them)"


def cross_toolchain() -> str | None:
    """None when the cross compiler is there, else what is missing and how to install it."""
    missing = [t for t in ("arm-none-eabi-gcc", "arm-none-eabi-size") if shutil.which(t) is None]
    return f"missing {', '.join(missing)}: {CROSS_HINT}" if missing else None


def _run(cmd, **kw):
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    if p.returncode != 0:
        raise RuntimeError(f"{cmd[0]} failed ({p.returncode}):\n{p.stderr}{p.stdout}")
    return p


def _runtime_sources(codec: Path) -> list[Path]:
    return sorted((C_DIR / "src").glob("*.c")) + [codec / "nav_can.c"]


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


OPENOCD = [
    "openocd", "-f", "interface/stlink.cfg", "-f", "target/stm32f4x.cfg", "-c",
]  # fmt: skip
"""ST-LINK (the STM32F4DISCOVERY's on-board probe, or a separate one) to an STM32F4 target."""


MAIN_POLICY_H = ROOT / "runtime_c" / "generated" / "nav_policy_data.h"
"""The main policy's header, written by `make compress`."""


def build_stm32(cfg=None, qemu: bool = False, drives=None, policy_h: Path | None = None) -> dict:
    """The node firmware for an STM32F405/407 board, built by runtime_c/Makefile's `firmware`
    target (the product's one recipe: the runtime objects with strict flags and stack usage, the
    board layer, linked for its flash and RAM) with the parameters of `cfg` (and `drives`, a
    Cia402Params: the CiA 402 master compiled in) and the main policy's header when `make
    compress` has written it (else the kept fixture), or the policy header `policy_h`. `qemu`
    builds the image that QEMU's netduinoplus2 runs: its boot report, then an exit."""
    cfg = cfg or load_config()
    name = "stm32f405" + ("_cia402" if drives is not None else "") + ("_qemu" if qemu else "")
    out = OUT / name
    out.mkdir(parents=True, exist_ok=True)
    (out / "nav_params.h").write_text(params_header(cfg, drives))
    if policy_h is None:
        policy_h = MAIN_POLICY_H if MAIN_POLICY_H.exists() else FIXTURE_H
    _run(
        ["make", "-s", "-C", C_DIR, "firmware", "BOARD=stm32f405", f"BUILD={OUT}",
         f"PARAMS={out / 'nav_params.h'}", f"POLICY={policy_h}",
         f"CIA402={int(drives is not None)}", *(["FW_QEMU=1"] if qemu else [])]
    )  # fmt: skip
    objs = [out / (src.stem + ".o") for src in _runtime_sources(can_codec())]
    board = [out / f"b_{n}.o" for n in ("startup", "fw_main", "nav_bxcan")]
    elf = out / "blurnav_node.elf"
    return {
        "objects": objs, "board_objects": board, "elf": elf, "bin": elf.with_suffix(".bin"),
        "policy": policy_h,
    }  # fmt: skip


_MAP_ONE = re.compile(r"^ (\.\S+|COMMON)\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)$")
_MAP_TAIL = re.compile(r"^\s+0x([0-9a-f]+)\s+0x([0-9a-f]+)\s+(\S+)$")


def image_breakdown(map_file: Path) -> dict[str, dict[str, int]]:
    """What the linked image's bytes are for, from the linker's map: flash (.vectors, .text,
    .rodata, the .data image) and static RAM (.data, .bss) per contributor: each runtime or board
    object by name, each library (libc_nano, libm, libgcc) as a whole; what no input section
    holds (the stack reservation, alignment fill) is `linker`."""
    flash: dict[str, int] = {}
    ram: dict[str, int] = {}
    lines = map_file.read_text().split("Linker script and memory map", 1)[1].splitlines()
    pending = None
    for line in lines:
        m = _MAP_ONE.match(line)
        if m is None and pending is not None and (t := _MAP_TAIL.match(line)):
            m_sec, (addr, size, src) = pending, t.groups()
        elif m is not None:
            m_sec, addr, size, src = m.groups()
        else:
            pending = line.strip() if re.match(r"^ (\.\S+|COMMON)$", line) else None
            continue
        pending = None
        size_b = int(size, 16)
        if (
            int(addr, 16) == 0
            or size_b == 0
            or m_sec.startswith((".debug", ".comment", ".ARM.attr"))
        ):
            continue
        lib = re.search(r"/(lib\w+)\.a\(", src)
        who = lib.group(1) if lib else Path(src).stem.removeprefix("b_")
        if m_sec.startswith((".vectors", ".text", ".rodata", ".ARM.ex", ".init", ".fini")):
            flash[who] = flash.get(who, 0) + size_b
        elif m_sec.startswith(".data"):
            flash[who] = flash.get(who, 0) + size_b
            ram[who] = ram.get(who, 0) + size_b
        elif m_sec.startswith((".bss", "COMMON")):
            ram[who] = ram.get(who, 0) + size_b
    return {"flash": flash, "ram": ram}


def image_size(elf: Path) -> dict[str, int]:
    """Flash (text + data) and static RAM (data + bss) of a whole linked image."""
    p = _run(["arm-none-eabi-size", "-B", elf])
    text, data, bss = (int(x) for x in p.stdout.splitlines()[1].split()[:3])
    return {"flash": text + data, "ram": data + bss}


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


def report_runtime(rep: dict, policy: str = "fixture header", header: bool = True) -> None:
    fl, ra = sum(rep["flash"].values()), sum(rep["ram"].values())
    if header:
        print("runtime objects alone (no libc, startup or test harness):")
    print(
        f"  flash (.text + .rodata): {fl} B (target <= 16384): "
        + ", ".join(f"{k} {v}" for k, v in sorted(rep["flash"].items(), key=lambda x: -x[1]))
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


def _shown(path: Path) -> str:
    """A path relative to the checkout where it lies in it, else as given."""
    try:
        return str(Path(path).resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def stm32(what: str, drives=None, policy_h: Path | None = None, cfg=None) -> int:
    """`blurnav firmware WHAT` ('build' or 'flash'): build the image with `policy_h` (a header,
    'fixture', or by default make compress's, which an image for a robot requires) and print
    its memory report; 'flash' then programs it. 0 when done, 2 when something it needs is
    missing (said on stderr, nothing built or flashed), 1 when OpenOCD failed."""
    if what not in ("build", "flash"):
        raise ValueError(f"firmware: {what!r} is not build or flash")
    if (why := cross_toolchain()) is not None:
        print(f"firmware: {why}", file=sys.stderr)
        return 2
    if str(policy_h) == "fixture":
        policy_h = FIXTURE_H
    policy_h = Path(policy_h) if policy_h is not None else MAIN_POLICY_H
    if not policy_h.is_file():  # an image for a robot carries a policy someone chose
        print(
            f"{what}: no policy header at {policy_h}: run `make compress` first, or name "
            "one (make POLICY=H, --policy-header H; POLICY=fixture for the test fixture's); "
            "nothing built",
            file=sys.stderr,
        )
        return 2
    b = build_stm32(cfg, drives=drives, policy_h=policy_h)
    print_report(b, cfg)
    if what == "build":
        return 0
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


def print_report(b: dict, cfg=None) -> None:
    """The memory report of an image build_stm32 returned: the runtime objects (flash, RAM,
    worst-case stack, the policy data), the board layer, the whole image and each part's
    bytes of it."""
    robot = f"; parameters of {cfg.source}" if cfg is not None else ""
    print(f"firmware {b['elf'].relative_to(ROOT)} (STM32F405/407, Cortex-M4F, -Os, float; "
          f"policy {_shown(b['policy'])}{robot})")  # fmt: skip
    shipped = "the main policy" if b["policy"] != FIXTURE_H else "fixture header"
    report_runtime(memory_report(b["objects"], b["policy"]), shipped)
    board = {o.stem.removeprefix("b_"): sum(v for k, v in _sections(o).items()
                                             if k.startswith((".text", ".rodata")))
             for o in b["board_objects"]}  # fmt: skip
    print("board layer: " + ", ".join(f"{k} {v} B" for k, v in board.items()))
    size = image_size(b["elf"])
    print(f"whole image: flash {size['flash']} B (target <= 24576) of 1 MiB, static RAM "
          f"{size['ram']} B (target <= 8192) of 128 KiB")  # fmt: skip
    parts = image_breakdown(b["elf"].with_suffix(".map"))
    for kind, total in (("flash", size["flash"]), ("ram", size["ram"])):
        got = dict(sorted(parts[kind].items(), key=lambda x: -x[1]))
        got["linker"] = total - sum(got.values())  # the stack reservation, alignment fill
        print(f"  {kind} by part: " + ", ".join(f"{k} {v}" for k, v in got.items() if v))
