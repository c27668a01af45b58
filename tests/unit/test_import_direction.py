"""The import direction ``device -> pipeline -> hal``, read from the source with ``ast``.

``hal`` never imports ``device`` or ``pipeline``, and imports the simulator (``sim``) only in its
thin adapters ``hal/*/sim.py``; ``sim`` never imports ``device`` or ``pipeline``; ``pipeline``
never imports ``device``, nor ``sim`` outside ``pipeline/eval/`` (the evaluation code may read the
simulator's truth).
Every import counts: module level or inside functions, ``import x``, ``from x import y``,
relative imports (resolved against the file's package) and ``importlib.import_module("x")``
with a literal name.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def imported_modules(source: str, module: str) -> list[tuple[int, str]]:
    """``(line, absolute module name)`` of every import in ``source`` (of module ``module``)."""
    package = module.split(".")
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # from . import x / from ..a import b: relative to the package
                base = package[: len(package) - node.level]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            # "from hal import sim" imports sim: count the names too
            out.append((node.lineno, name))
            out += [(node.lineno, f"{name}.{alias.name}") for alias in node.names]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute | ast.Name)
            and (node.func.attr if isinstance(node.func, ast.Attribute) else node.func.id)
            == "import_module"
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            out.append((node.lineno, node.args[0].value))
    return out


def _under(name: str, package: str) -> bool:
    return name == package or name.startswith(package + ".")


def violations(top: str, root: Path = ROOT) -> list[str]:
    """Imports against the direction in the package ``top`` (``hal``, ``sim`` or ``pipeline``)."""
    found = []
    for path in sorted((root / top).rglob("*.py")):
        rel = path.relative_to(root)
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        else:
            parts = parts[:-1] + [parts[-1]]
        module = ".".join(parts)
        # a module's own package for relative imports: __init__ is its package itself
        pkg_module = module + ".__init__" if path.name == "__init__.py" else module
        in_eval = _under(module, "pipeline.eval")
        sim_adapter = top == "hal" and path.name == "sim.py"
        reported: set[int] = set()
        for line, name in imported_modules(path.read_text(encoding="utf-8"), pkg_module):
            if line in reported:
                continue
            bad = _under(name, "device") or (top in ("hal", "sim") and _under(name, "pipeline"))
            bad |= top == "hal" and _under(name, "sim") and not sim_adapter
            bad |= top == "pipeline" and _under(name, "sim") and not in_eval
            if bad:
                found.append(f"{rel}:{line}: imports {name}")
                reported.add(line)
    return found


@pytest.mark.parametrize("top", ["hal", "sim", "pipeline"])
def test_imports_go_device_to_pipeline_to_hal(top):
    assert (ROOT / top / "__init__.py").is_file()
    assert violations(top) == []


def test_the_checker_sees_every_kind_of_import():
    src = """
import device.cli
from pipeline import odometry
import sim
from ..device import x
def f():
    import sim.world
    importlib.import_module("device.commands.record")
"""
    names = [name for _, name in imported_modules(src, "hal.camera.file")]
    assert "device.cli" in names and "pipeline" in names and "sim" in names
    assert "hal.device" in names  # from ..device: relative, hal.device, not device
    assert "sim.world" in names and "device.commands.record" in names
    assert not any(_under(n, "device") for n in names if n.startswith("hal."))


def test_the_checker_reports_a_wrong_import_with_its_place(tmp_path):
    for name, text in {
        "hal/__init__.py": "",
        "hal/ok.py": "from hal.device import Device\n",
        "hal/camera/sim.py": "from sim.session import SimSource\n",
        "hal/stream.py": "from sim.session import SimSource\n",
        "hal/bad.py": "import os\n\n\ndef f():\n    from device.cli import main\n",
        "pipeline/__init__.py": "from . import odometry\n",
        "pipeline/odometry.py": "from sim.session import SimSession\n",
        "pipeline/eval/metrics.py": "from sim.session import SimSession\n",
    }.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    assert violations("hal", tmp_path) == [
        "hal/bad.py:5: imports device.cli",
        "hal/stream.py:1: imports sim.session",
    ]
    assert violations("pipeline", tmp_path) == ["pipeline/odometry.py:1: imports sim.session"]
