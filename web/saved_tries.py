"""A session's tries kept by the job API, so that a reload, a new tab or an idle
timeout loses none of them.

Contract (the ``server`` package implements it): ``POST {api_url}/v1/tries`` with one
try (``settings`` as the controls show them, its span and figures) answers 201;
``GET {api_url}/v1/tries`` answers this key's tries, oldest first. Tries are kept only
when the API wants keys and the session has one, so each user sees only their own.

The network is used only from this object's thread: the session thread hands it the
finished tries and gets the saved ones back in :meth:`SavedTries.sync`.
"""

from __future__ import annotations

import logging
import queue
import threading
from dataclasses import asdict, fields

import httpx

from .controls import ControlValues
from .runs import RunsClient
from .trials import Trial, TrialTracker

__all__ = ["SavedTries", "try_body", "trial_from_body"]

log = logging.getLogger(__name__)
_SETTINGS = tuple(f.name for f in fields(ControlValues))


def try_body(trial: Trial) -> dict:
    """The API's body for ``trial``."""
    return {
        "settings": asdict(trial.values),
        "start_s": trial.start_s,
        "end_s": trial.end_s,
        "e_rms_mm": trial.e_rms_mm,
        "e_max_mm": trial.e_max_mm,
        "p_used_kw": trial.p_used_kw,
        "n_shift": trial.n_shift,
        "whole_loop": trial.whole,
    }


def trial_from_body(number: int, body: dict) -> Trial:
    """The try numbered ``number`` from the API's record of it."""
    settings = body["settings"]
    return Trial(
        number=number,
        values=ControlValues(**{k: settings[k] for k in _SETTINGS if k in settings}),
        start_s=body["start_s"],
        end_s=body["end_s"],
        e_rms_mm=body["e_rms_mm"],
        e_max_mm=body["e_max_mm"],
        p_used_kw=body["p_used_kw"],
        n_shift=body["n_shift"],
        whole=body["whole_loop"],
    )


class SavedTries:
    """Sends one session's finished tries to the API and loads its saved ones.

    Parameters
    ----------
    api : RunsClient
        The job API (the dashboard's client, shared by its sessions).
    """

    def __init__(self, api: RunsClient):
        self.api = api
        self.key: str | None = None
        self.error = ""
        self._jobs: queue.Queue[tuple[str, str, object] | None] = queue.Queue()
        self._loaded: queue.Queue[list[dict]] = queue.Queue()
        self._thread = threading.Thread(target=self._loop, daemon=True, name="ddc-saved-tries")
        self._thread.start()

    def use_key(self, key: str, unsaved: list[Trial]) -> None:
        """Keep tries with ``key`` from now on: load its saved ones, then send ``unsaved``
        (this session's tries from before the key)."""
        self.key = key
        self._jobs.put((key, "load", None))
        for trial in unsaved:
            self.send(trial)

    def send(self, trial: Trial) -> None:
        """Keep ``trial`` (nothing without a key)."""
        if self.key is not None:
            self._jobs.put((self.key, "send", try_body(trial)))

    def sync(self, key: str | None, tracker: TrialTracker, n_before: int) -> bool:
        """Keep the tries ``tracker`` finished since it held ``n_before`` with ``key``
        (None: keep nothing); once this key's saved tries are loaded, put them first.
        Call from the session thread; returns whether saved tries were put in."""
        if key is not None and key != self.key:
            earlier = self.key  # another key's tries are kept under it, not this one
            if earlier:
                tracker.trials = []
            self.use_key(key, tracker.trials)
        elif key is not None:
            for trial in tracker.trials[n_before:]:
                self.send(trial)
        try:
            loaded = self._loaded.get_nowait()
        except queue.Empty:
            return False
        tracker.prepend([trial_from_body(0, body) for body in loaded])
        return True

    def close(self) -> None:
        """End the thread once the tries handed over are sent."""
        self._jobs.put(None)
        self._thread.join(timeout=self.api.timeout_s * 2)

    def _loop(self) -> None:
        while (job := self._jobs.get()) is not None:
            key, what, body = job
            try:
                if what == "load":
                    answer = self.api.request("GET", "/v1/tries", key)
                    answer.raise_for_status()
                    self._loaded.put(list(answer.json()))
                else:
                    self.api.request("POST", "/v1/tries", key, json=body).raise_for_status()
                self.error = ""
            except (httpx.HTTPError, ValueError) as exc:
                self.error = f"tries not kept by the job API: {exc}"
                log.warning(self.error)
