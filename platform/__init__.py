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
    from importlib.metadata import PackageNotFoundError, version

    try:
        __version__ = version("fcg")
    except PackageNotFoundError:  # running from a source tree that was never installed
        __version__ = "0.0.0+source"
