"""Builds the native force-law callbacks (rlv_mujoco/native/laws.c); metadata is in pyproject.toml."""

from setuptools import Extension, setup

# libm linked explicitly: its symbols are then bound to their current versions (pow@GLIBC_2.29),
# not to the oldest ones an unversioned reference gets (pow@GLIBC_2.2.5, a compatibility wrapper
# around the same pow that costs a fifth more per call); the values are the same.
setup(ext_modules=[Extension("rlv_mujoco._laws", ["rlv_mujoco/native/laws.c"], extra_compile_args=["-O3", "-fno-math-errno"],
                             libraries=["m"])])
