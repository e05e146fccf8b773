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


def import_closure(*modules: str, within: str = "fcg") -> list[str]:
    """The named modules and every module of package ``within`` they import, directly or through
    each other, lazily inside functions included: read from the sources (``ast``), not by running
    them. A bake key that hashes this closure re-runs its step when code it runs changes, and not
    when a CLI or a module it never imports does."""
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        name = todo.pop()
        if name in seen:
            continue
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise ModuleNotFoundError(name)
        seen.add(name)
        package = name if spec.submodule_search_locations else name.rpartition(".")[0]
        parts = name.split(".")
        todo += [".".join(parts[:k]) for k in range(1, len(parts))]  # importing a.b.c runs a and a.b
        for node in ast.walk(ast.parse(Path(spec.origin).read_text(), spec.origin)):
            if isinstance(node, ast.Import):
                found = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
                    base = f"{up}.{base}" if base else up
                found = [base] + [f"{base}.{alias.name}" for alias in node.names]  # names may be modules
            else:
                continue
            for candidate in found:
                if candidate.split(".")[0] == within and candidate not in seen:
                    try:
                        if importlib.util.find_spec(candidate) is not None:
                            todo.append(candidate)
                    except ModuleNotFoundError:  # ``from pkg.mod import name``: name is no module
                        pass
    return sorted(seen)


def closure_hash(*modules: str, within: str = "fcg") -> str:
    """sha256 over the source file of each module of :func:`import_closure` (a package's
    ``__init__.py`` only): the code version of a step named by its entry points."""
    digest = hashlib.sha256()
    for name in import_closure(*modules, within=within):
        digest.update(name.encode())
        digest.update(Path(importlib.util.find_spec(name).origin).read_bytes())
    return digest.hexdigest()
