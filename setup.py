"""pip builds the C runtime of runtime_c (with the CAN codec cantools generates from
protocol/blurnav.dbc) into two cffi extension modules (double for parity, float
as on the target); metadata lives in pyproject.toml. Our C gets the strict warning flags, cffi's
generated wrapper the compiler's defaults."""

import importlib.util
from pathlib import Path

from setuptools import setup
from setuptools.command.build_ext import build_ext

_spec = importlib.util.spec_from_file_location(
    "_blurnav_cbuild", Path(__file__).resolve().parent / "runtime_py" / "cbuild.py"
)
cbuild = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(cbuild)


class StrictBuildExt(build_ext):
    """Compile runtime_c with the strict flags first, then link those objects into the module."""

    def build_extension(self, ext):
        double = cbuild.CORE_MODULES[ext.name]
        out = Path(self.build_temp) / ext.name
        out.mkdir(parents=True, exist_ok=True)
        objs = cbuild.compile_objects(
            cbuild.core_sources(), out, cbuild.real_defines(double), includes=cbuild.core_includes()
        )
        ext.extra_objects = [str(o) for o in objs]
        super().build_extension(ext)


setup(
    cmdclass={"build_ext": StrictBuildExt},
    cffi_modules=[
        "runtime_py/cbuild.py:core_ffi_double",
        "runtime_py/cbuild.py:core_ffi_float",
    ],
)
