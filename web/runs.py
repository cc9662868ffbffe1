"""The dashboard's side of the job API: submit a run, list the recent ones, per key.

Contract (the ``server`` package implements it): ``POST {api_url}/v1/runs`` with a
SimulationConfig JSON body answers 202 with ``{"id", "status", ...}``;
``GET {api_url}/v1/runs?limit=10`` answers ``{"data": [...], "count": n}``, each run
with ``id``, ``status``, ``progress`` and, when done, ``metrics``. With API keys
configured both answer 401 without a known ``Authorization: Bearer KEY``; each key
sees only its own runs.

The dashboard holds no key of its own: each session sends the key its user typed.
One :class:`RunsPoller` per dashboard fetches the list in its own thread, once per
period for each distinct key in use (sessions that share a key share the fetch; a
keyless API is fetched once per period whatever the number of sessions), so no
session waits on the network while it draws.
"""

from __future__ import annotations

import threading
from collections import Counter
from dataclasses import dataclass

import httpx

from ddc_core.config import SimulationConfig

from .poller import Poller

__all__ = ["KeyRefused", "RunsClient", "RunsPoller", "RunsView", "format_runs_markdown"]


class KeyRefused(RuntimeError):
    """The API answered 401: no key, or a key it does not know."""


class RunsClient:
    """A small synchronous client of the job API at ``api_url``.

    Parameters
    ----------
    api_url : str
        Base URL, e.g. ``http://127.0.0.1:8000``.
    timeout_s : float
        Per-request timeout.
    """

    def __init__(self, api_url: str, timeout_s: float = 3.0):
        self.api_url = api_url.rstrip("/")
        self.timeout_s = timeout_s
        # One connection pool for every thread of the dashboard: a client per request
        # would build a TLS context each time, tens of milliseconds of CPU.
        self._http = httpx.Client(base_url=self.api_url, timeout=timeout_s)

    def request(self, method: str, path: str, key: str | None = None, **kwargs) -> httpx.Response:
        """One call of the API, as ``key`` (None: without a key); any thread may call."""
        headers = {"Authorization": f"Bearer {key}"} if key else {}
        return self._http.request(method, path, headers=headers, **kwargs)

    def close(self) -> None:
        """Close the connections."""
        self._http.close()

    @staticmethod
    def _check(response: httpx.Response, what: str) -> None:
        if response.status_code == 401:
            raise KeyRefused(
                "key refused"
                if "authorization" in {k.lower() for k in response.request.headers}
                else "an API key is needed"
            )
        if response.status_code >= 400:
            raise RuntimeError(f"{what} answered {response.status_code}: {response.text[:300]}")

    def submit(self, config: SimulationConfig, key: str | None = None) -> dict:
        """POST ``config`` as a new run with ``key``; returns the API's answer (id, status...).

        Raises :class:`KeyRefused` on 401, RuntimeError on another error answer.
        """
        response = self.request("POST", "/v1/runs", key, json=config.model_dump(mode="json"))
        self._check(response, "POST /v1/runs")
        return response.json()

    def recent(self, limit: int = 10, key: str | None = None) -> list[dict]:
        """The ``limit`` most recent runs of ``key``, newest first as the API orders them."""
        response = self.request("GET", "/v1/runs", key, params={"limit": limit})
        self._check(response, "GET /v1/runs")
        return list(response.json().get("data", []))


@dataclass(frozen=True)
class RunsView:
    """What the poller last saw for one key: the runs, or why not, and a change counter."""

    runs: tuple[dict, ...] = ()
    error: str = ""
    version: int = 0


class RunsPoller(Poller):
    """Keeps each key's recent-runs list fresh in one background thread.

    Parameters
    ----------
    client : RunsClient
        The API.
    period_s : float
        Time between two rounds of fetches (each round fetches every key in use once).
    limit : int
        Runs listed.

    Attributes
    ----------
    keys_required : bool or None
        Whether the API refuses a request without a key (None until it has answered).
    requests : int
        List requests sent so far (for tests and the benchmark).
    """

    def __init__(self, client: RunsClient, period_s: float = 3.0, limit: int = 10):
        if period_s <= 0:
            raise ValueError(f"runs_period_s: must be > 0, got {period_s}")
        super().__init__(period_s, "ddc-runs-poller", min_gap_s=0.05)
        self.client = client
        self.limit = limit
        self.keys_required: bool | None = None
        self.requests = 0
        self._users: Counter[str | None] = Counter()
        self._views: dict[str | None, RunsView] = {}
        self._lock = threading.Lock()
        self.start_polling()

    def subscribe(self, key: str | None) -> None:
        """A session lists with ``key`` (None: without a key) from now on."""
        with self._lock:
            self._users[key] += 1
        self._wake.set()

    def unsubscribe(self, key: str | None) -> None:
        """A session no longer lists with ``key``."""
        with self._lock:
            self._users[key] -= 1
            if self._users[key] <= 0:
                del self._users[key]
                self._views.pop(key, None)

    def view(self, key: str | None) -> RunsView:
        """The last list fetched for ``key``."""
        with self._lock:
            return self._views.get(key, RunsView())

    def _fetch(self, key: str | None) -> tuple[tuple[dict, ...] | None, str]:
        self.requests += 1
        try:
            runs = tuple(self.client.recent(self.limit, key))
        except KeyRefused as exc:
            if key is None:
                self.keys_required = True
            return (), str(exc)
        except (httpx.HTTPError, RuntimeError, ValueError) as exc:
            return None, f"job API not reachable: {exc}"
        if key is None:
            self.keys_required = False
        return runs, ""

    def poll(self) -> None:
        """Fetch every key in use once (and no key, until the API said whether it wants
        keys); a view changes only when its list or error did."""
        with self._lock:
            keys = list(self._users)
        if self.keys_required is None and None not in keys:
            keys.append(None)  # learn whether the API wants keys
        for key in keys:
            runs, error = self._fetch(key)
            with self._lock:
                old = self._views.get(key, RunsView())
                runs = old.runs if runs is None else runs
                if (runs, error) != (old.runs, old.error) and (key in self._users or key is None):
                    self._views[key] = RunsView(runs, error, old.version + 1)


def _metric(run: dict, key: str, fmt: str) -> str:
    value = (run.get("metrics") or {}).get(key)
    return format(value, fmt) if isinstance(value, (int, float)) else "-"


def format_runs_markdown(runs: list[dict] | tuple[dict, ...], api_url: str = "") -> str:
    """A Markdown table of ``runs``: full id, status, progress, the main metrics, and
    links to each run (status and metrics, JSON) and its time series (CSV)."""
    if not runs:
        return "_no runs yet_"
    lines = [
        "| run | status | % | e_rms mm | e_max mm | P_used kW | N_shift | results |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for run in runs:
        progress = run.get("progress")
        pct = f"{100 * progress:.0f}" if isinstance(progress, (int, float)) else "-"
        run_id = str(run.get("id", "?"))
        base = f"{api_url}/v1/runs/{run_id}"
        links = (
            f"[metrics]({base}) [CSV]({base}/timeseries?format=csv)"
            if run.get("status") == "succeeded"
            else f"[status]({base})"
        )
        lines.append(
            f"| `{run_id}` | {run.get('status', '?')} | {pct} | "
            f"{_metric(run, 'e_rms_mm', '.2f')} | {_metric(run, 'e_max_mm', '.2f')} | "
            f"{_metric(run, 'p_used_kw', '.2f')} | {_metric(run, 'n_shift', 'd')} | {links} |"
        )
    return "\n".join(lines)
