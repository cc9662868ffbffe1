"""The lab notebooks of docs/labs: committed without outputs, and they run from a fresh kernel.

Each notebook starts its own ``ddc serve`` (``DDC_API_URL`` is removed from the
environment), studies its controller through the library and through the REST API, and
prints the study's table twice (library, then API) and its figures. The numbers in each
lab sheet's table must be the ones its notebook prints, and the lecturer's dashboard
addresses must open with the settings the sheets ask for.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parents[2]
LABS = ROOT / "docs" / "labs"
# Each notebook's table header (its first columns).
HEADERS = {
    "lab1-pid-fsa-w4.ipynb": "| W4 N/J | e_rms mm | e_max mm | e_mse mm^2 | P_used kW |",
    "lab2-mpc1-w1.ipynb": "| W1     | e_rms mm | e_max mm | e_mse mm^2 | P_used kW |",
    "lab3-mpc2-delta-ts.ipynb": "| delta mm | T_s s | e_max mm | e_max at samples mm |",
}
# How many leading columns of each table name the study's settings.
KEY_COLUMNS = {"lab1-pid-fsa-w4.ipynb": 1, "lab2-mpc1-w1.ipynb": 1, "lab3-mpc2-delta-ts.ipynb": 2}


def test_every_lab_notebook_is_listed():
    assert sorted(p.name for p in LABS.glob("*.ipynb")) == sorted(HEADERS)


@pytest.mark.parametrize("name", sorted(HEADERS))
def test_notebook_is_committed_without_outputs(name):
    notebook = nbformat.read(LABS / name, as_version=4)
    code = [cell for cell in notebook.cells if cell.cell_type == "code"]
    assert code
    assert all(not cell.outputs and cell.execution_count is None for cell in code)


# The settings each lab's dashboard address in docs/labs/README.md must put in effect.
DASHBOARD_SETTINGS = {
    "1": {"controller": "PID+FSA", "w4": 75.0, "plant": "hydraulic"},
    "2": {
        "controller": "MPC1",
        "w1": 1e-5,
        "sample_time_s": 0.1,
        "horizon_s": 0.5,
        "plant": "hydraulic",
    },
    "3": {
        "controller": "MPC2",
        "delta_mm": 3.0,
        "sample_time_s": 0.1,
        "horizon_s": 0.5,
        "plant": "hydraulic",
    },
    "3, task A.3": {
        "controller": "MPC2",
        "delta_mm": 3.0,
        "sample_time_s": 0.5,
        "plant": "hydraulic",
    },
}


def test_lab_dashboard_addresses_open_with_the_sheets_settings():
    from web.lab import settings_from_url

    rows = re.findall(
        r"^  \| ([^|]+?) \| `(http://LAB-HOST:8080/\?[^`]+)` \|$",
        (LABS / "README.md").read_text(),
        flags=re.M,
    )
    assert sorted(label for label, _ in rows) == sorted(DASHBOARD_SETTINGS)
    for label, url in rows:
        settings = settings_from_url(url)
        assert settings.notes == (), (url, settings.notes)
        assert settings.values is not None
        for field, value in DASHBOARD_SETTINGS[label].items():
            assert getattr(settings.values, field) == value, (url, field)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(HEADERS))
def test_notebook_runs_and_prints_its_table(name, monkeypatch):
    monkeypatch.delenv("DDC_API_URL", raising=False)
    monkeypatch.delenv("DDC_API_KEY", raising=False)
    monkeypatch.setenv(
        "PYTHONPATH", os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH")) if p)
    )
    notebook = nbformat.read(LABS / name, as_version=4)
    NotebookClient(
        notebook,
        timeout=240,
        startup_timeout=120,
        kernel_name="python3",
        resources={"metadata": {"path": str(LABS)}},
    ).execute()

    outputs = [out for cell in notebook.cells if cell.cell_type == "code" for out in cell.outputs]
    text = "".join(out.get("text", "") for out in outputs if out.output_type == "stream")
    images = [out for out in outputs if "image/png" in out.get("data", {})]
    assert not [out for out in outputs if out.output_type == "error"]
    assert text.count(HEADERS[name]) == 2, text  # the library's table and the API's
    assert "(library)" in text and "(REST API, sweep swp_" in text
    # The API runs the library's code: results agree up to the float32 time series storage.
    gaps = [float(g) for g in re.findall(r"largest difference[^:\n]*: ([-0-9.e+]+)", text)]
    assert gaps and max(gaps) < 1e-3, gaps
    assert "private ddc serve stopped" in text
    assert len(images) >= 2
    _check_sheet_matches(name, text)


def _markdown_tables(text: str) -> list[tuple[list[str], list[list[str]]]]:
    """(header, rows) of every Markdown table in ``text``."""
    tables, lines = [], []
    for line in [*text.splitlines(), ""]:
        if line.startswith("|"):
            lines.append([cell.strip() for cell in line.strip().strip("|").split("|")])
        elif lines:
            tables.append((lines[0], lines[2:]))
            lines = []
    return tables


def _number(cell: str) -> float | None:
    try:
        return float(cell)
    except ValueError:
        return None


def _check_sheet_matches(name: str, text: str) -> None:
    """Every number of the sheet's table equals the notebook's library table, as printed."""
    header, rows = _markdown_tables(text)[0]
    sheet = (LABS / name).with_suffix(".md").read_text()
    [(sheet_header, sheet_rows)] = [t for t in _markdown_tables(sheet) if t[0][0] == header[0]]
    keys = KEY_COLUMNS[name]
    printed = {tuple(_number(c) for c in row[:keys]): row for row in rows}
    compared = 0
    for sheet_row in sheet_rows:
        key = tuple(_number(c) for c in sheet_row[:keys])
        if None in key:
            continue  # a row of another controller, for comparison
        assert key in printed, (sheet_row, sorted(printed))
        for column, cell in zip(sheet_header[keys:], sheet_row[keys:], strict=True):
            if column in header:
                value = printed[key][header.index(column)]
                assert _number(cell) == _number(value), (name, key, column, cell, value)
                compared += 1
    assert compared >= len(rows)
