"""The import arrows point one way, and the command line's start stays light.

``ddc_core`` imports nothing of ``server``, ``web`` or ``ddc_cli``; ``server`` nothing of
``web``; ``web`` nothing of ``server`` (it talks to the API over HTTP). Inside the core the
solver, ``ddc_core.mpc``, is a leaf: it imports nothing above ``config``, ``levels`` and
``plants`` (and what they import), so no controller, simulation or benchmark. Checked
twice: a static scan of every module's import statements (function bodies included) and a
runtime check of what importing the modules loads; a planted import shows the scan fails.
``import ddc_core.config`` and ``ddc --help`` must load none of the heavy libraries, so
that they answer at once.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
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


# The core modules the solver package may build on (with what they import in turn).
SOLVER = "ddc_core.mpc"
SOLVER_BASE = ("ddc_core.config", "ddc_core.levels", "ddc_core.plants")


def module_imports(package: str, root: Path = ROOT) -> dict[str, tuple[Path, set[str]]]:
    """Module name -> (its file, the names it imports) for every module of ``package``."""
    found = {}
    for path in sorted((root / package).rglob("*.py")):
        relative = path.relative_to(root).with_suffix("")
        is_package = relative.name == "__init__"
        module = ".".join(relative.parent.parts if is_package else relative.parts)
        found[module] = (path, imported_modules(path.read_text(), module, is_package))
    return found


def upward_imports(package: str, root: Path = ROOT) -> list[str]:
    """``path: module`` for every import in ``package`` that its rule forbids."""
    found = []
    for path, names in module_imports(package, root).values():
        for name in names:
            if name.split(".")[0] in FORBIDDEN[package]:
                found.append(f"{path.relative_to(root)}: {name}")
    return sorted(set(found))


def _core_module(name: str, modules) -> str | None:
    """The ``ddc_core`` module that the imported ``name`` refers to (``a.b.X``: ``a.b``)."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def below(bases: tuple[str, ...], modules) -> set[str]:
    """``bases`` and every core module they import, directly or not (a module's own
    parent packages, which ``from . import x`` names, are not followed: they have run
    before the module, whatever it imports)."""
    seen, todo = set(), list(bases)
    while todo:
        module = todo.pop()
        if module in seen:
            continue
        seen.add(module)
        for name in modules[module][1]:
            target = _core_module(name, modules)
            if target and not module.startswith(target + "."):
                todo.append(target)
    return seen


def solver_imports_above(root: Path = ROOT) -> list[str]:
    """``path: module`` for every import in ``ddc_core.mpc`` of a core module above
    ``SOLVER_BASE`` (neither the solver's own nor below the base)."""
    modules = module_imports("ddc_core", root)
    allowed = below(SOLVER_BASE, modules) | {"ddc_core"}
    found = []
    for module, (path, names) in modules.items():
        if module != SOLVER and not module.startswith(SOLVER + "."):
            continue
        for name in names:
            target = _core_module(name, modules)
            if target is None or target in allowed:
                continue
            if target != SOLVER and not target.startswith(SOLVER + "."):
                found.append(f"{path.relative_to(root)}: {target}")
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


def test_ddc_core_mpc_imports_nothing_above_config_levels_plants():
    assert solver_imports_above() == []


@pytest.mark.parametrize(
    "planted, climbs_to",
    [
        ("from ..simulation import simulate\n", "ddc_core.simulation"),
        ("def f():\n    from ddc_core.controllers import mpc\n", "ddc_core.controllers.mpc"),
        ("from .. import metrics\n", "ddc_core.metrics"),
    ],
)
def test_an_import_planted_in_the_solver_breaks_the_leaf_rule(tmp_path, planted, climbs_to):
    shutil.copytree(
        ROOT / "ddc_core", tmp_path / "ddc_core", ignore=shutil.ignore_patterns("__pycache__")
    )
    cold = tmp_path / "ddc_core" / "mpc" / "cold.py"
    cold.write_text(cold.read_text() + planted)
    found = solver_imports_above(tmp_path)
    assert f"ddc_core/mpc/cold.py: {climbs_to}" in found
    assert all(line.startswith("ddc_core/mpc/cold.py: ") for line in found)


def test_the_solver_base_is_what_the_rule_names():
    modules = module_imports("ddc_core")
    assert {"ddc_core.config", "ddc_core.levels", "ddc_core.plants"} <= below(SOLVER_BASE, modules)
    assert below(SOLVER_BASE, modules).isdisjoint({"ddc_core.simulation", "ddc_core.engine"})


def _loaded_after(code: str, full_names: bool = False) -> set[str]:
    """Run ``code`` in a fresh interpreter; the modules it loaded (top-level names, or
    every dotted name with ``full_names``)."""
    names = "sys.modules" if full_names else "{m.split('.')[0] for m in sys.modules}"
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted({names})))"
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


def test_importing_the_solver_loads_no_core_module_above_its_base():
    code = (
        "import pkgutil, importlib, ddc_core.mpc\n"
        "for m in pkgutil.walk_packages(ddc_core.mpc.__path__, 'ddc_core.mpc.'):\n"
        "    importlib.import_module(m.name)"
    )
    loaded = {m for m in _loaded_after(code, full_names=True) if m.startswith("ddc_core.")}
    assert "ddc_core.mpc.exact" in loaded  # the walk really imported the solver
    allowed = below(SOLVER_BASE, module_imports("ddc_core"))
    assert {m for m in loaded if not m.startswith(SOLVER)} <= allowed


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


def test_the_dashboard_and_the_api_load_no_reproduction_plotting_or_python_control():
    loaded = _loaded_after("import web.app, server.app")
    assert {"viser", "fastapi", "numba"} <= loaded  # both really came up
    assert loaded & {"control", "matplotlib"} == set()
