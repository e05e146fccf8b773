"""fcg: functional categorical grasping.

This folder is the ``fcg`` package (``setup.py`` maps it). Its folder name, fixed by the user,
is also the name of a standard-library module: when Python runs from the repository root,
``import platform`` would find this folder first. The block below hands such an import the
standard library's module instead, so jax, numpy and the rest keep working from any folder.
"""

if __name__ == "platform":  # imported under the stdlib's name, not as fcg
    import importlib.util as _util
    import os as _os
    import sys as _sys
    import sysconfig as _sysconfig

    _spec = _util.spec_from_file_location(
        "platform", _os.path.join(_sysconfig.get_paths()["stdlib"], "platform.py")
    )
    _module = _util.module_from_spec(_spec)
    _sys.modules["platform"] = _module
    _spec.loader.exec_module(_module)
else:
    import os as _os
    from importlib.metadata import PackageNotFoundError, version

    # XLA's CPU fusion emitters (jaxlib 0.10.2) run MJX kinematics with a traced model about
    # 30,000x slower than without them: 85 s against 3 ms per call on the robot scene, measured
    # 13 Dec 2026 (docs/performance.md). The flag only concerns the CPU backend, and must be in
    # the environment before JAX starts its backend, hence here, at the package's first import.
    # jaxlib 0.11 (the GPU machine) no longer knows the flag and aborts on unknown XLA flags,
    # so it is set for jaxlib 0.10 only (the CPU pin, pyproject.toml).
    _CPU_FLAG = "--xla_cpu_use_fusion_emitters=false"
    try:
        _jaxlib = version("jaxlib")
    except PackageNotFoundError:
        _jaxlib = ""
    if _jaxlib.startswith("0.10.") and "xla_cpu_use_fusion_emitters" not in _os.environ.get("XLA_FLAGS", ""):
        _os.environ["XLA_FLAGS"] = f"{_os.environ.get('XLA_FLAGS', '')} {_CPU_FLAG}".strip()
    # jaxlib 0.10's CPU LAPACK kernels (batched Cholesky of MJX's mass matrix and Newton solver)
    # split a batch over XLA's intra-op pool and block a pool thread until the pieces finish; two
    # such kernels running at once on a 2-thread pool wait on each other for ever (3 of 6 smoke
    # trainings froze in their first update, docs/performance.md). The pool's size is read from
    # NPROC when the CPU client starts; with one thread the kernels never split. jaxlib >= 0.11.1
    # no longer splits them at all, so the GPU machine is left alone.
    if _jaxlib.startswith("0.10."):
        _os.environ.setdefault("NPROC", "1")

    try:
        __version__ = version("fcg")
    except PackageNotFoundError:  # running from a source tree that was never installed
        __version__ = "0.0.0+source"
