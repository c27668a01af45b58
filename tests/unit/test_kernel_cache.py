"""Every cached numba kernel compiles only from its own file, so that numba's cache, which is
stamped per source file, never loads a kernel built from another file's old code.

numba documents the limit (its caching notes: the cache is not invalidated by changes in symbols
defined in another file): a kernel that calls a function or reads a constant of another file
keeps them as they were when it was compiled, and its cache entry still loads after that file
changed (a ``git pull`` on the helmet, under the service's persistent ``NUMBA_CACHE_DIR``). The
check reads each kernel's bytecode: every global it loads must be bound in the kernel's own file
(defined there, or imported from outside the project: numpy, math), and a kernel it calls must
be defined there.
"""

from __future__ import annotations

import ast
import dis
import importlib
import inspect
import sys
import types
from functools import cache
from pathlib import Path

from numba.core.dispatcher import Dispatcher

from device.kernel_cache import KERNEL_PACKAGES, kernel_modules, kernels


@cache
def _origins(path: str) -> dict[str, str]:
    """Top-level names of the file ``path`` that come from another module: name -> that module
    (``from m import x``: ``m``; ``import m.n as y``: ``m.n``; ``X = 2 * x``: ``x``'s)."""
    out: dict[str, str] = {}
    for node in ast.parse(Path(path).read_text(encoding="utf-8")).body:
        if isinstance(node, ast.ImportFrom):
            for a in node.names:
                out[a.asname or a.name] = node.module or ""
        elif isinstance(node, ast.Import):
            for a in node.names:
                out[a.asname or a.name.split(".")[0]] = a.name
        elif isinstance(node, (ast.Assign, ast.AnnAssign)) and node.value is not None:
            used = [n.id for n in ast.walk(node.value) if isinstance(n, ast.Name) and n.id in out]
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                for n in ast.walk(target):
                    if isinstance(n, ast.Name):
                        if used:
                            out[n.id] = out[used[0]]
                        else:
                            out.pop(n.id, None)  # bound here again
    return out


def _codes(code: types.CodeType):
    yield code
    for c in code.co_consts:
        if isinstance(c, types.CodeType):
            yield from _codes(c)


def foreign_globals(kernel: Dispatcher, packages: tuple[str, ...]) -> list[str]:
    """The globals that ``kernel`` compiles in from another file of ``packages``: a name its
    file imports from one of them (or computes from one), or a kernel defined elsewhere; []
    when none."""
    func = kernel.py_func
    home = func.__code__.co_filename
    imported = _origins(home)
    found = []
    for code in _codes(func.__code__):
        for ins in dis.get_instructions(code):
            if ins.opname != "LOAD_GLOBAL":
                continue
            name = ins.argval
            source = imported.get(name, "")
            value = func.__globals__.get(name)
            if source.split(".")[0] in packages:
                found.append(f"{name} (from {source})")
            elif isinstance(value, Dispatcher) and value.py_func.__code__.co_filename != home:
                found.append(f"{name} (a kernel of {value.py_func.__module__})")
    return sorted(set(found))


def test_every_cached_kernel_reads_only_the_globals_of_its_own_file():
    found = kernels()
    assert len(found) > 100  # every package's kernels were found (131 when written)
    bad = {
        name: foreign
        for name, kernel in found.items()
        if (foreign := foreign_globals(kernel, KERNEL_PACKAGES))
    }
    assert not bad, (
        "cached kernels compiled from other files (numba's cache would keep their old code; "
        f"define them in the kernel's file): {bad}"
    )


def test_the_check_finds_a_function_and_a_constant_of_another_file(tmp_path, monkeypatch):
    (tmp_path / "kc_a.py").write_text(
        "from numba import njit\nK = 1\n\n@njit(cache=True)\ndef helper():\n    return 1\n"
    )
    (tmp_path / "kc_b.py").write_text(
        "import math\nfrom numba import njit\nfrom kc_a import K, helper\nOWN = 2\nK2 = 2 * K\n\n"
        "@njit(cache=True)\ndef kern():\n    return helper() * 10 + K2\n\n"
        "@njit(cache=True)\ndef twice(x):\n    return 2 * x\n\n"
        "@njit(cache=True)\ndef own(x):\n    return twice(x) + OWN + math.floor(x)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        b = importlib.import_module("kc_b")
        assert foreign_globals(b.kern, ("kc_a",)) == [
            "K2 (from kc_a)",
            "helper (from kc_a)",
        ]
        # its own kernel and constant, and math's function, are not another file's
        assert foreign_globals(b.own, ("kc_a", "kc_b")) == []
    finally:
        for m in ("kc_a", "kc_b"):
            sys.modules.pop(m, None)


def test_every_module_with_cached_kernels_is_found_from_its_source():
    found = set(kernel_modules())
    folder = Path(inspect.getfile(importlib.import_module("pipeline.kernels"))).parent
    for path in sorted(folder.glob("*.py")):
        if path.stem != "__init__":
            assert f"pipeline.kernels.{path.stem}" in found
    assert {"hal.camera_kernels", "sim.kernels", "sim.lines"} <= found
    modules = {name.rsplit(".", 1)[0] for name in kernels()}
    assert {"pipeline.kernels.lis", "pipeline.kernels.layout_fusion"} <= modules
