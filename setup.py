"""pip builds the C runtime of runtime_c (with the CAN codec cantools generates from
protocol/blurnav.dbc) into two cffi extension modules (double for parity, float
as on the target), and the simulator's per-tick C (sim/csrc) into a third; metadata lives in
pyproject.toml. Our C gets the strict warning flags, cffi's generated wrapper the compiler's
defaults."""

import importlib.util
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext


def _load(name: str, path: str):
    spec = importlib.util.spec_from_file_location(name, Path(__file__).resolve().parent / path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


cbuild = _load("_blurnav_cbuild", "runtime_py/cbuild.py")
sim_cbuild = _load("_blurnav_sim_cbuild", "sim/cbuild.py")


class StrictBuildExt(build_ext):
    """Compile runtime_c with the strict flags first, then link those objects into the module."""

    def build_extension(self, ext):
        out = Path(self.build_temp) / ext.name
        out.mkdir(parents=True, exist_ok=True)
        if ext.name == sim_cbuild.MODULE:
            objs = cbuild.compile_objects(sim_cbuild.SOURCES, out, includes=[sim_cbuild.CSRC])
        else:
            double = cbuild.CORE_MODULES[ext.name]
            objs = cbuild.compile_objects(
                cbuild.core_sources(),
                out,
                cbuild.real_defines(double),
                includes=cbuild.core_includes(),
            )
        ext.extra_objects = [str(o) for o in objs]
        super().build_extension(ext)


setup(
    cmdclass={"build_ext": StrictBuildExt},
    cffi_modules=[
        "runtime_py/cbuild.py:core_ffi_double",
        "runtime_py/cbuild.py:core_ffi_float",
        "sim/cbuild.py:world_ffi",
    ],
)
