"""Builds flightsim's compiled kernel (flightsim/kernel.py): every flightsim module with a
``.pxd`` beside it, compiled by Cython from its Python source. Each extension is
optional, so that without a C compiler the install still succeeds and runs the Python source.
The build records the digest of what it compiled in ``flightsim/kernel.json``.
Each extension's name is its module's (``flightsim.physics.airframe``), found by
``kernel.module_names``, so a module moved to another folder takes its ``.pxd`` along.
"""

import importlib.util
import json
import os
from pathlib import Path

import Cython
from Cython.Build import cythonize
from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

HERE = Path(__file__).resolve().parent
# The kernel's own helpers, loaded by path: importing the package would choose a kernel.
_spec = importlib.util.spec_from_file_location("_kernel", HERE / "flightsim" / "kernel.py")
kernel = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(kernel)

# annotation_typing off: the modules' hints (tuple[float, float], ...) stay hints, and only
# the .pxd files give C types.
DIRECTIVES = {"language_level": 3, "annotation_typing": False}


class BuildKernel(build_ext):
    def finalize_options(self) -> None:
        """One compiler per core: the modules build at once (``-j`` still chooses)."""
        super().finalize_options()
        if not self.parallel:
            self.parallel = os.cpu_count() or 1

    def run(self) -> None:
        self.failed: set[str] = set()
        super().run()
        built = {
            ext.name: kernel.source_digest(ext.name)
            for ext in self.extensions
            if ext.name not in self.failed and Path(self.get_ext_fullpath(ext.name)).is_file()
        }
        if built:
            first = self.extensions[0].name  # flightsim.world.world: the package is two up
            folder = Path(self.get_ext_fullpath(first)).parents[first.count(".") - 1]
            folder.mkdir(parents=True, exist_ok=True)
            record = {"cython": Cython.__version__, "modules": built}
            (folder / kernel.RECORD.name).write_text(json.dumps(record, indent=1) + "\n")

    def build_extension(self, ext: Extension) -> None:
        """An optional extension that fails is left out of the record, even where an older
        build of it remains."""
        try:
            super().build_extension(ext)
        except Exception:
            self.failed.add(ext.name)
            raise


extensions = [
    Extension(name, [str(kernel.module_path(name, ".py").relative_to(HERE))], optional=True)
    for name in kernel.module_names()
]
setup(
    ext_modules=cythonize(
        extensions, compiler_directives=DIRECTIVES, quiet=True, nthreads=os.cpu_count() or 1
    ),
    cmdclass={"build_ext": BuildKernel},
)
