"""Which numba kernels are in the cache for this source, read as numba reads its cache, without
compiling; and the record of what ``omnihelm warm-up`` cached.

numba keeps, per ``@njit(cache=True)`` function, an index ``<func>-<line>.pyXY.nbi`` (in
``NUMBA_CACHE_DIR``, else beside the source in ``__pycache__``, else a user folder) naming one
data file per compiled signature. ``IndexDataCacheFile._load_index`` gives nothing when the index
was written by another numba version or for another stamp of the source file (numba 0.68: the
hash of the file's content; a file edited and put back is fresh again); an entry is then loaded
when its key is the one computed here for its signature (the CPU's magic tuple, the hashes of
the function's bytecode and closure). :func:`cached_entries`
counts the entries that pass both, by numba's own code.

The stamp is of one file: a kernel compiled from a function or a constant of another file keeps
their old code when only that file changes, and its entry still loads (numba's documented
limit). So every cached kernel reads only the globals of its own file (a code other modules
share is defined in the kernels' file and imported from there; ``tests/unit/test_kernel_cache.py``
checks each kernel's bytecode), and an entry that loads is then the current source's.

Not every kernel gets an entry: a kernel called only from other kernels is compiled into them,
and which ones run depends on the configuration (the camera model, the matcher). So
``omnihelm warm-up`` records the kernels that have an entry after it ran (:func:`write_record`,
the file ``warm-up-<key>.json`` in the omnihelm cache folder, one per numba cache location and
source tree), and ``omnihelm doctor`` checks that each still has one (:func:`cold_kernels`): a
source changed since (a ``git pull``), another numba, an emptied cache folder, or a warm-up that
never ran for this ``NUMBA_CACHE_DIR`` all show.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

#: the packages whose numba kernels the daemon and the simulator run
KERNEL_PACKAGES = ("hal", "pipeline", "sim")


def kernel_modules(packages: tuple[str, ...] = KERNEL_PACKAGES) -> tuple[str, ...]:
    """The modules of ``packages`` whose source asks numba to cache (``cache=True``), sorted;
    found from the files, without importing them (a module added later is found too)."""
    out = []
    for package in packages:
        spec = importlib.util.find_spec(package)
        for root in spec.submodule_search_locations or ():
            for path in Path(root).rglob("*.py"):
                if "cache=True" in path.read_text(encoding="utf-8"):
                    parts = path.relative_to(root).with_suffix("").parts
                    if parts[-1] == "__init__":
                        parts = parts[:-1]
                    out.append(".".join((package, *parts)))
    return tuple(sorted(out))


def kernels(modules: tuple[str, ...] | None = None) -> dict[str, Any]:
    """``module.name`` -> dispatcher of every ``cache=True`` numba kernel defined in ``modules``
    (imported; nothing compiled; default :func:`kernel_modules`)."""
    from numba.core.caching import FunctionCache
    from numba.core.registry import CPUDispatcher

    out = {}
    for name in kernel_modules() if modules is None else modules:
        module = importlib.import_module(name)
        for attr, value in sorted(vars(module).items()):
            if (
                isinstance(value, CPUDispatcher)
                and value.py_func.__module__ == name
                and isinstance(value._cache, FunctionCache)
            ):
                out[f"{name}.{attr}"] = value
    return out


def cached_entries(dispatcher: Any) -> int:
    """How many compiled signatures of ``dispatcher`` numba would load from its cache now (the
    module docstring); 0 for a kernel never cached, or cached for another source or numba."""
    cache = dispatcher._cache
    overloads = cache._cache_file._load_index()
    if not overloads:
        return 0
    codegen = dispatcher.targetctx.codegen()
    return sum(1 for key in overloads if cache._index_key(key[0], codegen) == key)


def cache_location(env: Mapping[str, str]) -> str:
    """Where numba caches for ``env``: ``NUMBA_CACHE_DIR``, or beside this source tree."""
    if env.get("NUMBA_CACHE_DIR"):
        return str(Path(env["NUMBA_CACHE_DIR"]).resolve())
    return f"beside the sources in {Path(__file__).resolve().parent.parent}"


def record_path(env: Mapping[str, str]) -> Path:
    """The warm-up record of the numba cache of ``env`` (in the omnihelm cache folder)."""
    from device.place_model import cache_dir

    where = cache_location(env)
    source = str(Path(__file__).resolve().parent.parent)
    key = hashlib.sha256(f"{where}\n{source}".encode()).hexdigest()[:12]
    return cache_dir(dict(env)) / f"warm-up-{key}.json"


def write_record(env: Mapping[str, str] | None = None) -> tuple[Path, list[str]]:
    """Record the kernels that have a cache entry now (after ``omnihelm warm-up``); returns the
    file and the kernels. A folder that cannot be written is an ``OSError``."""
    env = os.environ if env is None else env
    import numba

    cached = sorted(name for name, d in kernels().items() if cached_entries(d) > 0)
    path = record_path(env)
    path.parent.mkdir(parents=True, exist_ok=True)
    doc = {"numba_cache": cache_location(env), "numba": numba.__version__, "kernels": cached}
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(doc, indent=1) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path, cached


def cold_kernels(env: Mapping[str, str] | None = None) -> tuple[list[str] | None, list[str]]:
    """(the kernels warm-up recorded, or None when it never ran for this cache; those of them
    numba would compile now)."""
    env = os.environ if env is None else env
    try:
        doc = json.loads(record_path(env).read_text(encoding="utf-8"))
        recorded = [str(k) for k in doc["kernels"]]
    except (OSError, ValueError, KeyError, TypeError):
        return None, []
    found = kernels()
    # a kernel renamed or removed since: not one the daemon can need
    cold = [k for k in recorded if k in found and cached_entries(found[k]) == 0]
    return recorded, cold


__all__ = [
    "KERNEL_PACKAGES",
    "cache_location",
    "cached_entries",
    "cold_kernels",
    "kernel_modules",
    "kernels",
    "record_path",
    "write_record",
]
