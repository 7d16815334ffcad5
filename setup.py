"""Build of the one compiled module, ``wbc_dmp.control._glue`` (everything else is in pyproject.toml).

It is optional: without a C compiler the install still succeeds and the controller uses its
numpy implementation (``wbc_dmp.control.tsid.ACCELERATED`` says which one is in use).
"""
from setuptools import Extension, setup

setup(ext_modules=[Extension("wbc_dmp.control._glue", ["wbc_dmp/control/_glue.c"],
                             extra_compile_args=["-O2", "-std=c99"], optional=True)])
