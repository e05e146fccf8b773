"""Code versions for cache keys: a hash of the source a computation runs, so that editing that
code invalidates what it produced (the bake's steps, the MJX grip check) and editing anything
else does not."""

from __future__ import annotations

import ast
import hashlib
import importlib.util
from pathlib import Path


def source_hash(*modules: str) -> str:
    """sha256 over the source files of the named modules (a package: every .py file under it).
    This is the "code version" in the bake keys: editing a step re-runs that step."""
    digest = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ModuleNotFoundError(name)
        origin = Path(spec.origin)
        files = sorted(origin.parent.rglob("*.py")) if spec.submodule_search_locations else [origin]
        for path in files:
            digest.update(str(path.relative_to(origin.parent)).encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _spec_origin(name: str) -> Path | None:
    """The source file of module ``name`` (a package's ``__init__.py``); None if there is none, as
    for ``from pkg.mod import name`` where ``pkg.mod.name`` is no module."""
    try:
        spec = importlib.util.find_spec(name)
    except ModuleNotFoundError:
        return None
    return None if spec is None or spec.origin is None else Path(spec.origin)


def _closure_origins(modules: tuple[str, ...], within: str) -> dict[str, Path]:
    """Each module of :func:`import_closure` and its source file, each looked up once."""
    origins: dict[str, Path] = {}
    todo = []
    for name in modules:
        origin = _spec_origin(name)
        if origin is None:
            raise ModuleNotFoundError(name)
        todo.append((name, origin))
    while todo:
        name, origin = todo.pop()
        if name in origins:
            continue
        origins[name] = origin
        package = name if origin.name == "__init__.py" else name.rpartition(".")[0]
        parts = name.split(".")
        found = [".".join(parts[:k]) for k in range(1, len(parts))]  # importing a.b.c runs a and a.b
        for node in ast.walk(ast.parse(origin.read_text(), str(origin))):
            if isinstance(node, ast.Import):
                found += [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    base = f"{up}.{base}" if base else up
                found += [base] + [f"{base}.{alias.name}" for alias in node.names]  # names may be modules
        for candidate in dict.fromkeys(found):
            if candidate.split(".")[0] == within and candidate not in origins:
                candidate_origin = _spec_origin(candidate)
                if candidate_origin is not None:
                    todo.append((candidate, candidate_origin))
    return origins


def import_closure(*modules: str, within: str = "fcg") -> list[str]:
    """The named modules and every module of package ``within`` they import, directly or through
    each other, lazily inside functions included: read from the sources (``ast``), not by running
    them. A bake key that hashes this closure re-runs its step when code it runs changes, and not
    when a CLI or a module it never imports does."""
    return sorted(_closure_origins(modules, within))


def closure_hash(*modules: str, within: str = "fcg") -> str:
    """sha256 over the source file of each module of :func:`import_closure` (a package's
    ``__init__.py`` only): the code version of a step named by its entry points."""
    digest = hashlib.sha256()
    for name, origin in sorted(_closure_origins(modules, within).items()):
        digest.update(name.encode())
        digest.update(origin.read_bytes())
    return digest.hexdigest()
