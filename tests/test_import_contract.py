"""The import arrows point one way, and the command line's start stays light.

``ddc_core`` imports nothing of ``server``, ``web`` or ``ddc_cli``; ``server`` nothing of
``web``; ``web`` nothing of ``server`` (it talks to the API over HTTP). Checked twice: a
static scan of every module's import statements (function bodies included) and a runtime
check of what importing every ``ddc_core`` module loads. ``import ddc_core.config`` and
``ddc --help`` must load none of the heavy libraries, so that they answer at once.
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Package -> the top-level packages it must not import.
FORBIDDEN = {
    "ddc_core": {"server", "web", "ddc_cli"},
    "server": {"web", "ddc_cli"},
    "web": {"server", "ddc_cli"},
}
HEAVY = [
    "numba",
    "scipy",
    "viser",
    "dask",
    "distributed",
    "fastapi",
    "uvicorn",
    "matplotlib",
    "numpy",
]


def imported_modules(source: str, module: str, is_package: bool = False) -> set[str]:
    """Absolute names of every module ``source`` (the text of ``module``) imports."""
    package = module if is_package else module.rpartition(".")[0]
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            names.add(stem)
            names.update(f"{stem}.{alias.name}" for alias in node.names)
    return names


def upward_imports(package: str) -> list[str]:
    """``path: module`` for every import in ``package`` that its rule forbids."""
    found = []
    for path in sorted((ROOT / package).rglob("*.py")):
        relative = path.relative_to(ROOT).with_suffix("")
        is_package = relative.name == "__init__"
        module = ".".join(relative.parent.parts if is_package else relative.parts)
        for name in imported_modules(path.read_text(), module, is_package):
            if name.split(".")[0] in FORBIDDEN[package]:
                found.append(f"{path.relative_to(ROOT)}: {name}")
    return sorted(set(found))


def test_the_scan_resolves_relative_imports_and_sees_function_bodies():
    source = "from ..web import app\ndef f():\n    import ddc_cli.serve\nfrom . import store\n"
    names = imported_modules(source, "server.routes")
    assert {"web", "web.app", "ddc_cli.serve", "server", "server.store"} <= names
    assert imported_modules("from .config import X", "ddc_core", is_package=True) >= {
        "ddc_core.config",
        "ddc_core.config.X",
    }


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_no_import_points_upwards(package):
    assert upward_imports(package) == []


def _loaded_after(code: str) -> dict:
    """Run ``code`` in a fresh interpreter; the heavy and upward modules it loaded."""
    probe = (
        f"{code}\nimport json, sys\n"
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", probe],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return set(json.loads(done.stdout.splitlines()[-1]))


def test_importing_every_core_module_loads_no_server_web_or_cli():
    code = (
        "import pkgutil, importlib, ddc_core\n"
        "for m in pkgutil.walk_packages(ddc_core.__path__, 'ddc_core.'):\n"
        "    importlib.import_module(m.name)"
    )
    loaded = _loaded_after(code)
    assert "numba" in loaded  # the walk really imported the kernels
    assert loaded & {"server", "web", "ddc_cli"} == set()


def test_importing_the_config_loads_nothing_heavy():
    loaded = _loaded_after("import ddc_core.config")
    assert "pydantic" in loaded
    assert loaded & set(HEAVY) == set()


@pytest.mark.parametrize(
    "argv",
    [
        [],
        ["simulate"],
        ["reproduce"],
        ["calibrate"],
        ["bench"],
        ["warmup"],
        ["serve"],
        ["dashboard"],
    ],
)
def test_help_loads_nothing_heavy(argv):
    code = (
        "import contextlib, io, ddc_cli\n"
        "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
        "    try:\n"
        f"        ddc_cli.main({argv + ['--help']!r})\n"
        "    except SystemExit as exit:\n"
        "        assert exit.code == 0, exit.code\n"
        "assert 'usage: ddc' in out.getvalue()"
    )
    loaded = _loaded_after(code)
    assert "ddc_cli" in loaded
    assert loaded & set(HEAVY) == set()
