"""Build steps pyproject.toml cannot declare (everything else is there).

- ``wbc_dmp.dmp._goal``, the hand-written compiled module (the tracker front-end's kernels), and the
  ``PURE_MODE`` modules (the DMP step ``wbc_dmp.dmp.core``, the controller's per-tick arithmetic, the
  plant's per-step arithmetic, the loop's command). All are optional: without a C compiler the install
  still succeeds and their ``.py`` runs as Python (``wbc_dmp.control.tsid.ACCELERATED``,
  ``wbc_dmp.robot.plant.ACCELERATED`` and ``wbc_dmp.dmp.compiled.ACCELERATED`` say which is in use).
- The shipped data. The top-level ``models/`` and ``controllers/`` are the single source of the
  robot, controller and demonstration files; ``build_py`` copies them into ``wbc_dmp/_data/`` of
  the *build* directory, so a wheel carries them and the source tree never holds a second copy.
  An editable install skips the copy: ``wbc_dmp._resources`` then reads the checkout's folders.
"""
import os
import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
DATA_FOLDERS = ("models", "controllers")  # = wbc_dmp._resources.FOLDERS (tests/test_packaging.py)


class build_py_with_data(build_py):
    """``build_py`` that also puts ``models/`` and ``controllers/`` under ``wbc_dmp/_data/``."""

    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        target = Path(self.build_lib) / "wbc_dmp" / "_data"
        shutil.rmtree(target, ignore_errors=True)  # no stale file from an earlier build
        for folder in DATA_FOLDERS:
            src = ROOT / folder
            if not src.is_dir():
                raise FileNotFoundError(f"{src}: the shipped {folder}/ folder is missing; a wheel would lack it")
            shutil.copytree(src, target / folder, ignore=shutil.ignore_patterns("__pycache__", ".*"))


#: the compiled modules, each from its one C file (beside its numpy / Python reference), all optional
COMPILED = ("wbc_dmp.dmp._goal",)


def compiled_module(name):
    return Extension(name, [name.replace(".", "/") + ".c"], extra_compile_args=["-O2", "-std=c99"],
                     depends=["wbc_dmp/_avx.h", "wbc_dmp/_float64.h"], optional=True)


#: modules written once, in Cython's pure-Python mode: the ``.py`` is the only statement of its equations; it is
#: compiled when Cython and a C compiler are there (and WBC_DMP_NO_COMPILE is unset), and runs as plain Python
#: otherwise (or under WBC_DMP_PURE_PYTHON=1: ``wbc_dmp._compiled.load``)
PURE_MODE = (
    "wbc_dmp.dmp.core",
    "wbc_dmp.robot.plant_step",
    "wbc_dmp.control.tick_step",
    "wbc_dmp.sim.loop_command",
)

#: Cython directives for PURE_MODE: the modules check their own indices and divisors where it matters
CYTHON_DIRECTIVES = {"language_level": 3, "boundscheck": False, "wraparound": False, "cdivision": True,
                     "initializedcheck": False, "nonecheck": False, "embedsignature": True}


def pure_mode_modules():
    if not PURE_MODE or os.environ.get("WBC_DMP_NO_COMPILE", "0") not in ("", "0"):
        return []
    try:
        from Cython.Build import cythonize
    except ImportError:  # no Cython: the modules run as Python
        return []
    exts = [Extension(n, [n.replace(".", "/") + ".py"], extra_compile_args=["-O2"], optional=True) for n in PURE_MODE]
    return cythonize(exts, compiler_directives=CYTHON_DIRECTIVES, quiet=True)


def ext_modules():
    if os.environ.get("WBC_DMP_NO_COMPILE", "0") not in ("", "0"):
        return []
    return [compiled_module(n) for n in COMPILED] + pure_mode_modules()


setup(cmdclass={"build_py": build_py_with_data}, ext_modules=ext_modules())
