"""The dashboard's side of the job API: submit a run, list the recent ones.

Contract (the ``server`` package implements it): ``POST {api_url}/v1/runs`` with a
SimulationConfig JSON body answers 202 with ``{"id", "status", ...}``;
``GET {api_url}/v1/runs?limit=10`` answers ``{"data": [...], "count": n}``, each run
with ``id``, ``status``, ``progress`` and, when done, ``metrics``.

One :class:`RunsPoller` per dashboard fetches the list every few seconds in its own
thread, so no session waits on the network while it draws.
"""

from __future__ import annotations

import threading
import time

import httpx

from ddc_core.config import SimulationConfig

__all__ = ["RunsClient", "RunsPoller", "format_runs_markdown"]


class RunsClient:
    """A small synchronous client of the job API at ``api_url``.

    Parameters
    ----------
    api_url : str
        Base URL, e.g. ``http://127.0.0.1:8000``.
    timeout_s : float
        Per-request timeout.
    api_key : str or None
        Sent as ``Authorization: Bearer`` when the API has keys.
    """

    def __init__(self, api_url: str, timeout_s: float = 3.0, api_key: str | None = None):
        self.api_url = api_url.rstrip("/")
        self.timeout_s = timeout_s
        self.headers = {"Authorization": f"Bearer {api_key}"} if api_key else {}

    def submit(self, config: SimulationConfig) -> dict:
        """POST ``config`` as a new run; returns the API's answer (id, status...)."""
        response = httpx.post(f"{self.api_url}/v1/runs", json=config.model_dump(mode="json"),
                              headers=self.headers, timeout=self.timeout_s)
        if response.status_code not in (200, 201, 202):
            raise RuntimeError(f"POST /v1/runs answered {response.status_code}: "
                               f"{response.text[:300]}")
        return response.json()

    def recent(self, limit: int = 10) -> list[dict]:
        """The ``limit`` most recent runs, newest first as the API orders them."""
        response = httpx.get(f"{self.api_url}/v1/runs", params={"limit": limit},
                             headers=self.headers, timeout=self.timeout_s)
        response.raise_for_status()
        return list(response.json().get("data", []))


class RunsPoller:
    """Keeps the recent-runs list fresh in a background thread.

    Attributes
    ----------
    runs : list of dict
        The last list fetched.
    error : str
        Why the last fetch failed ("" after a success).
    version : int
        Grows on every fetch whose result differs from the previous one.
    """

    def __init__(self, client: RunsClient, period_s: float = 3.0, limit: int = 10):
        self.client = client
        self.period_s = period_s
        self.limit = limit
        self.runs: list[dict] = []
        self.error = ""
        self.version = 0
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="ddc-runs-poller", daemon=True)
        self._thread.start()

    def refresh_soon(self) -> None:
        """Fetch now instead of at the end of the period (after a submit)."""
        self._wake.set()

    def stop(self) -> None:
        """End the thread."""
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=5)

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                runs, error = self.client.recent(self.limit), ""
            except (httpx.HTTPError, ValueError) as exc:
                runs, error = self.runs, f"job API not reachable: {exc}"
            if runs != self.runs or error != self.error:
                self.runs, self.error = runs, error
                self.version += 1
            self._wake.wait(self.period_s)
            self._wake.clear()
            time.sleep(0.05)


def _metric(run: dict, key: str, fmt: str) -> str:
    value = (run.get("metrics") or {}).get(key)
    return format(value, fmt) if isinstance(value, (int, float)) else "-"


def format_runs_markdown(runs: list[dict]) -> str:
    """A Markdown table of ``runs``: id, status, progress and the main metrics."""
    if not runs:
        return "_no runs yet_"
    lines = ["| run | status | % | e_rms mm | e_max mm | P_used kW | N_shift |",
             "|---|---|---|---|---|---|---|"]
    for run in runs:
        progress = run.get("progress")
        pct = f"{100 * progress:.0f}" if isinstance(progress, (int, float)) else "-"
        lines.append(
            f"| {str(run.get('id', '?'))[:12]} | {run.get('status', '?')} | {pct} | "
            f"{_metric(run, 'e_rms_mm', '.2f')} | {_metric(run, 'e_max_mm', '.2f')} | "
            f"{_metric(run, 'p_used_kw', '.2f')} | {_metric(run, 'n_shift', 'd')} |")
    return "\n".join(lines)
