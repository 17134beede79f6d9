"""The one compiled part: the FMUs' FMI 2.0 export library (fmus/export/vskwalk_fmi2.c).

Built as a shared library beside the fmus package (named like an extension module so that
setuptools builds and installs it; Python never imports it: FMI hosts load it).
Everything else is declared in pyproject.toml.
"""
from setuptools import Extension, setup

setup(ext_modules=[Extension(
    "fmus.vskwalk_fmi2", sources=["fmus/export/vskwalk_fmi2.c"],
    extra_compile_args=["-fvisibility=hidden", "-std=c11", "-Wall", "-Wextra"],
)])
