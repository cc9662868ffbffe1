"""Every numba cache internal that ddc_core.numba_cache reads, against the installed numba.

Each test compiles a kernel of a throw-away module in a temporary folder (its cache lands
beside it), so the project's own cache is never touched. Were a numba release to rename
one of the internals, the adapter would fall back to "unknown" and these tests would fail.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numba
import pytest

from ddc_core import numba_cache

ROOT = Path(__file__).resolve().parents[2]
SOURCE = "import numba\n\n\n@numba.njit(cache=True)\ndef twice(x):\n    return 2 * x\n"


@pytest.fixture
def kernels(tmp_path, monkeypatch):
    """A fresh module ``probe_<n>`` with one caching kernel ``twice``, cached in tmp_path."""
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)  # numba read it at import
    name = f"probe_{os.getpid()}_{len(list(tmp_path.iterdir()))}"
    path = tmp_path / f"{name}.py"
    path.write_text(SOURCE)
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    yield module
    del sys.modules[name]


def test_a_compiled_kernel_has_its_index_in_its_cache_folder(kernels):
    if numba.config.CACHE_DIR:
        pytest.skip("this process caches under NUMBA_CACHE_DIR (the next test covers it)")
    source = Path(kernels.__file__)
    assert not numba_cache.is_cached(kernels.twice)
    assert numba_cache.index_present(source, "twice") is False
    assert kernels.twice(3) == 6
    folder, index = numba_cache.cache_folder(kernels.twice), numba_cache.index_path(kernels.twice)
    assert Path(folder) == numba_cache.expected_folder(source) == source.parent / "__pycache__"
    assert Path(index).parent == Path(folder) and Path(index).is_file()
    assert numba_cache.is_cached(kernels.twice)
    assert numba_cache.index_present(source, "twice") is True


def test_the_cache_folder_under_numba_cache_dir_is_predicted(kernels, tmp_path, monkeypatch):
    root = tmp_path / "numba-cache"
    probe = (
        "import importlib.util, sys\n"
        "from ddc_core import numba_cache\n"
        f"spec = importlib.util.spec_from_file_location('probe', {kernels.__file__!r})\n"
        "module = importlib.util.module_from_spec(spec)\n"
        "spec.loader.exec_module(module)\n"
        "module.twice(1)\n"
        "print(numba_cache.cache_folder(module.twice))"
    )
    env = {**os.environ, "NUMBA_CACHE_DIR": str(root), "PYTHONPATH": str(ROOT)}
    done = subprocess.run(
        [sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(root))
    expected = numba_cache.expected_folder(Path(kernels.__file__))
    assert Path(done.stdout.split()[-1]) == expected
    assert numba_cache.index_present(Path(kernels.__file__), "twice") is True


def test_a_newer_source_module_empties_a_kernels_cache(kernels, tmp_path):
    kernels.twice(3)
    assert numba_cache.is_cached(kernels.twice)
    assert numba_cache.kernels_of(kernels) == [kernels.twice]
    callee = tmp_path / "callee.py"
    callee.write_text("")
    index_time = os.path.getmtime(numba_cache.index_path(kernels.twice))
    os.utime(callee, (index_time - 10, index_time - 10))
    older = type(sys)("callee")
    older.__file__ = str(callee)
    numba_cache.drop_stale([kernels.twice], [older])
    assert numba_cache.is_cached(kernels.twice)  # an older source: kept
    os.utime(callee, (index_time + 10, index_time + 10))
    numba_cache.drop_stale([kernels.twice], [older])
    assert not numba_cache.is_cached(kernels.twice)


def test_what_is_not_a_caching_kernel_reads_as_cached_and_unknown():
    assert numba_cache.is_cached(object())
    assert numba_cache.cache_folder(object()) is None
    assert numba_cache.index_path(print) is None
