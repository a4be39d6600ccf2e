"""A Linux guest with SocketCAN, for the CAN tests this build machine's kernel cannot run.

The host kernel has no AF_CAN. This tool boots Debian's own kernel (package linux-image-amd64)
under qemu-system-x86_64 (plain emulation, no KVM) with a small initramfs built here from
busybox-static and the kernel's modules: it loads can, can-raw, can-dev and vcan, brings up one
vcan per CPU (vcan0, vcan1, …: one for each pytest-xdist worker), mounts the host's root file
system read-only over 9p (virtio), and runs a job in a chroot of it. So the guest runs the
host's own Python, virtual environment and repository at the same paths, and writes only into a
tmpfs (TMPDIR=/dev/shm) and build/guest/out/ (a second, writable 9p share): the job's log and
its exit code. Nothing needs a network or a root file system image.

    python -m tools.guest run -- COMMAND...    # run COMMAND in /work/main inside the guest
    python -m tools.guest check                 # what is missing on this host

The initramfs is cached under build/guest/ by the hash of what goes into it. Every step has a
time limit: the boot and the job together get --timeout seconds (default 900), after which QEMU
is killed and the run fails.
"""

import argparse
import gzip
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

__all__ = ["MODULES", "initramfs", "kernel", "missing", "run"]

ROOT = Path(__file__).resolve().parent.parent
GUEST = ROOT / "build" / "guest"
OUT = GUEST / "out"
APT = ("qemu-system-x86", "linux-image-amd64", "busybox-static")
MODULES = (  # in load order: a module after those it depends on (modules.dep)
    "kernel/drivers/virtio/virtio_ring.ko",
    "kernel/drivers/virtio/virtio.ko",
    "kernel/drivers/virtio/virtio_pci_legacy_dev.ko",
    "kernel/drivers/virtio/virtio_pci_modern_dev.ko",
    "kernel/drivers/virtio/virtio_pci.ko",
    "kernel/fs/netfs/netfs.ko",
    "kernel/fs/fscache/fscache.ko",
    "kernel/net/9p/9pnet.ko",
    "kernel/net/9p/9pnet_virtio.ko",
    "kernel/fs/9p/9p.ko",
    "kernel/net/can/can.ko",
    "kernel/net/can/can-raw.ko",
    "kernel/drivers/net/can/dev/can-dev.ko",
    "kernel/drivers/net/can/vcan.ko",
)

INIT = r"""#!/bin/busybox sh
/bin/busybox --install -s /bin
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /modules.txt); do insmod "/$m" || echo "guest: insmod $m failed"; done
ip link set up lo
i=0; n=$(nproc)  # a vcan per CPU: vcanN for pytest-xdist's worker gwN
while [ $i -lt $n ]; do
  ip link add dev vcan$i type vcan && ip link set up vcan$i || echo "guest: no vcan$i"
  i=$((i + 1))
done
out=$(sed -n 's/.*blurnav.out=\([^ ]*\).*/\1/p' /proc/cmdline)
mkdir -p /host
if mount -t 9p -o trans=virtio,version=9p2000.L,ro,cache=loose,msize=524288 root /host &&
   mount -t 9p -o trans=virtio,version=9p2000.L,msize=262144 out "/host$out"; then
  mount -t proc proc /host/proc
  mount -t sysfs sys /host/sys
  mount -t devtmpfs dev /host/dev
  mkdir -p /host/dev/pts /host/dev/shm
  mount -t devpts devpts /host/dev/pts
  mount -t tmpfs shm /host/dev/shm
  echo "guest: up, running the job"
  chroot /host /bin/sh "$out/job.sh"
  echo $? > "/host$out/exit"
  sync
else
  echo "guest: cannot mount the host's shares"
fi
poweroff -f
"""


def kernel() -> tuple[Path, Path]:
    """Debian's kernel image and its modules folder (the newest installed)."""
    images = sorted(Path("/boot").glob("vmlinuz-*"))
    if not images:
        raise SystemExit("no kernel in /boot: apt-get install linux-image-amd64")
    image = images[-1]
    version = image.name.removeprefix("vmlinuz-")
    return image, Path("/lib/modules") / version


def missing() -> list[str]:
    """What this host lacks for a guest run, as apt package names (empty: nothing)."""
    out = []
    if shutil.which("qemu-system-x86_64") is None:
        out.append("qemu-system-x86")
    if not list(Path("/boot").glob("vmlinuz-*")):
        out.append("linux-image-amd64")
    if shutil.which("busybox") is None:
        out.append("busybox-static")
    return out


def _cpio_newc(entries: list[tuple[str, int, bytes]]) -> bytes:
    """A newc cpio archive of (path, mode, data) entries; directories have mode 0o40755."""
    out = bytearray()
    for ino, (name, mode, data) in enumerate([*entries, ("TRAILER!!!", 0, b"")], start=1):
        nb = name.encode() + b"\0"
        fields = (ino, mode, 0, 0, 1, 0, len(data), 0, 0, 0, 0, len(nb), 0)
        out += b"070701" + b"".join(b"%08X" % f for f in fields) + nb
        out += b"\0" * (-(110 + len(nb)) % 4) + data + b"\0" * (-len(data) % 4)
    return bytes(out)


def initramfs() -> Path:
    """The guest's initramfs (busybox, the modules, /init), built once per set of inputs."""
    image, moddir = kernel()
    busybox = Path(shutil.which("busybox") or "/bin/busybox").read_bytes()
    mods = [(m, (moddir / m).read_bytes()) for m in MODULES]
    h = hashlib.sha256(INIT.encode() + busybox + image.name.encode())
    for m, data in mods:
        h.update(m.encode() + data)
    path = GUEST / f"initramfs-{h.hexdigest()[:12]}.cpio.gz"
    if path.exists():
        return path
    entries: list[tuple[str, int, bytes]] = [
        (d, 0o40755, b"") for d in ("bin", "dev", "proc", "sys", "host", "tmp")
    ]
    dirs = sorted({str(Path(m).parent) for m, _ in mods})
    for d in dirs:
        parts = Path(d).parts
        entries += [("/".join(parts[: i + 1]), 0o40755, b"") for i in range(len(parts))]
    entries = list(dict.fromkeys(entries))
    entries += [("bin/busybox", 0o100755, busybox), ("init", 0o100755, INIT.encode())]
    entries += [(m, 0o100644, data) for m, data in mods]
    entries.append(("modules.txt", 0o100644, "\n".join(MODULES).encode() + b"\n"))
    GUEST.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_bytes(gzip.compress(_cpio_newc(entries), mtime=0))
    tmp.replace(path)
    return path


def run(command: list[str], timeout_s: float = 900.0, memory_mb: int = 2048) -> int:
    """Run `command` in the repository folder inside the guest; returns its exit code (the
    guest's log streams to this process's stdout). 124 if the time limit was hit."""
    if lacking := missing():
        raise SystemExit(f"the guest needs: apt-get install {' '.join(lacking)}")
    image, _ = kernel()
    rd = initramfs()
    if OUT.exists():
        shutil.rmtree(OUT)
    OUT.mkdir(parents=True)
    # POSIX sh has no PIPESTATUS: keep the command's own exit code through a file
    log = OUT / "job.log"
    (OUT / "job.sh").write_text(
        # the guest's only writable places: a tmpfs (TMPDIR; /tmp stays the host's, read-only,
        # since the repository may live under it) and the out share
        "export TMPDIR=/dev/shm HOME=/dev/shm PATH=/usr/local/bin:/usr/bin:/bin\n"
        "export PYTHONDONTWRITEBYTECODE=1\n"
        f"cd {shlex.quote(str(ROOT))} || exit 97\n"
        f"{{ {shlex.join(command)}; echo $? > $TMPDIR/.rc; }} 2>&1 | tee {shlex.quote(str(log))}\n"
        "exit $(cat $TMPDIR/.rc)\n"
    )
    cmd = [
        "qemu-system-x86_64",
        "-machine", "q35",
        "-accel", "tcg,thread=multi",
        "-cpu", "max",
        "-smp", str(os.cpu_count() or 1),
        "-m", str(memory_mb),
        "-kernel", str(image),
        "-initrd", str(rd),
        "-append", f"console=ttyS0 quiet panic=-1 rdinit=/init blurnav.out={OUT}",
        "-nographic", "-monitor", "none", "-no-reboot",
        "-virtfs", "local,path=/,mount_tag=root,security_model=none,readonly=on,multidevs=remap",
        "-virtfs", f"local,path={OUT},mount_tag=out,security_model=none",
    ]  # fmt: skip
    t0 = time.monotonic()
    try:
        subprocess.run(cmd, timeout=timeout_s, stdin=subprocess.DEVNULL, check=False)
    except subprocess.TimeoutExpired:
        print(f"guest: time limit of {timeout_s:.0f} s hit; QEMU killed", file=sys.stderr)
        return 124
    wall = time.monotonic() - t0
    rc_file = OUT / "exit"
    if not rc_file.exists():
        print(f"guest: the job did not finish (no exit code) after {wall:.0f} s", file=sys.stderr)
        return 125
    rc = int(rc_file.read_text().strip() or 1)
    print(f"guest: job exited {rc}; boot, job and power-off took {wall:.1f} s", file=sys.stderr)
    return rc


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m tools.guest",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a command in the guest")
    r.add_argument("--timeout", type=float, default=900.0, help="s, boot and job together")
    r.add_argument("command", nargs=argparse.REMAINDER)
    sub.add_parser("check", help="say what this host lacks for a guest run")
    args = ap.parse_args(argv)
    if args.cmd == "check":
        lacking = missing()
        print("ready" if not lacking else f"apt-get install {' '.join(lacking)}")
        return 1 if lacking else 0
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        ap.error("run needs a command")
    return run(command, args.timeout)


if __name__ == "__main__":
    sys.exit(main())
