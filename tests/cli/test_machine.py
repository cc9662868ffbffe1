"""The machine line of generated reports comes from the platform, not from a constant."""

from __future__ import annotations

import os
import platform

from ddc_core.machine import cpu_model, describe_machine


def test_cpu_model_reads_cpuinfo_and_falls_back_to_platform(tmp_path):
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nmodel name\t: Example CPU 9000 @ 3.0GHz\n")
    assert cpu_model(info) == "Example CPU 9000 @ 3.0GHz"
    fallback = platform.processor() or platform.machine() or "unknown CPU"
    assert cpu_model(tmp_path / "missing") == fallback


def test_describe_machine_states_cores_cpu_and_system():
    line = describe_machine()
    assert line.startswith(f"{os.cpu_count()} core")
    assert cpu_model() in line and platform.python_version() in line


def test_the_reproduction_report_header_names_this_machine():
    from types import SimpleNamespace

    from ddc_core.reproduce.report import _header

    header = "\n".join(_header(SimpleNamespace(quick=True, elapsed_s=1.0)))
    assert f"on {describe_machine()} (load average" in header
    assert "this project's" not in header
