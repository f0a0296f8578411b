"""numba's cache keyed on every source a kernel compiles in, not only its own file.

numba keys a cached kernel on its own source file (path, mtime, size). A kernel that calls
other jitted functions compiles them into its own machine code, and the module-level
constants it reads are frozen into it: after an edit of one of those modules numba still
loads the old machine code of the caller (``control/law.py`` inlines ``faults/kernels.py``
and the model's kernels). :func:`drop_stale` keys each module that holds cached kernels on
the sources of every module of the package it imports, directly or not: it keeps a hash of
them beside the module's cache index and, when the hash differs, empties the module's cache
first, so that its kernels compile again.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any, Final

from numba.core.caching import NullCache
from numba.core.dispatcher import Dispatcher

#: The package whose modules count as a kernel's sources.
PACKAGE: Final = 'llrr_sim'
#: Suffix of the file, beside a module's cache index, that holds its sources' hash.
STAMP_SUFFIX: Final = '.kernel-sources'


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # the parent is a module, not a package: a name inside it
        return False


def _origin(name: str) -> Path:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ModuleNotFoundError(f'no source for module {name}')
    return Path(spec.origin)


def imported(name: str, package: str = PACKAGE) -> frozenset[str]:
    """Return the modules of ``package`` that module ``name`` imports at its top level.

    Imports inside functions are left out: they run when called, from Python, and a kernel
    cannot reach them. ``from pkg import name`` counts ``pkg`` and, if it is a module,
    ``pkg.name``.
    """
    path = _origin(name)
    stat = path.stat()
    return _imports_in(str(path), stat.st_mtime_ns, stat.st_size, package)


@functools.lru_cache(maxsize=1024)
def _imports_in(path: str, mtime_ns: int, size: int, package: str) -> frozenset[str]:
    """:func:`imported` of one version of a file (a plant checks the same files again)."""
    found: set[str] = set()
    for node in ast.parse(Path(path).read_bytes()).body:
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module, *(f'{node.module}.{alias.name}' for alias in node.names)]
        else:
            continue
        found.update(n for n in names if n.split('.')[0] == package and _is_module(n))
    return frozenset(found)


def sources(name: str, package: str = PACKAGE) -> list[str]:
    """Return module ``name`` and every module of ``package`` it imports, directly or not."""
    seen, todo = {name}, [name]
    while todo:
        for child in imported(todo.pop(), package) - seen:
            seen.add(child)
            todo.append(child)
    return sorted(seen)


def sources_hash(name: str, package: str = PACKAGE) -> str:
    """Return a hash of the sources of :func:`sources` (names and contents)."""
    digest = hashlib.sha256()
    for module in sources(name, package):
        digest.update(module.encode() + b'\0' + _origin(module).read_bytes() + b'\0')
    return digest.hexdigest()


def _cached_kernels(module: ModuleType) -> Iterator[Any]:
    """Yield the dispatchers defined in ``module`` with ``cache=True``."""
    for value in vars(module).values():
        # A dispatcher's cache: numba's FunctionCache with cache=True, else a NullCache.
        cache = getattr(value, '_cache', None)
        if isinstance(value, Dispatcher) and value.py_func.__module__ == module.__name__ \
                and cache is not None and not isinstance(cache, NullCache):
            yield value


def drop_stale(modules: Iterable[ModuleType], package: str = PACKAGE) -> list[str]:
    """Empty the cache of each module whose kernels' sources changed since it was cached.

    Call it before the kernels are first called in the process (numba loads a cache then).
    A module without a hash yet (a cache of before this check) counts as changed.

    :return: the names of the modules whose cache was emptied.
    """
    dropped = []
    for module in modules:
        kernels = list(_cached_kernels(module))
        if not kernels:
            continue
        stamp = Path(kernels[0]._cache._cache_path) / (
            Path(str(module.__file__)).stem + STAMP_SUFFIX)
        key = sources_hash(module.__name__, package)
        if stamp.is_file() and stamp.read_text() == key:
            continue
        for kernel in kernels:
            kernel._cache.flush()
        stamp.parent.mkdir(parents=True, exist_ok=True)
        stamp.write_text(key)
        dropped.append(module.__name__)
    return dropped


def loaded_kernel_modules(package: str = PACKAGE) -> list[ModuleType]:
    """Return the modules of ``package`` imported so far that define cached kernels."""
    return [module for name, module in sorted(sys.modules.items())
            if name.split('.')[0] == package and module is not None
            and any(True for _ in _cached_kernels(module))]
