"""One session's runs panel: its user's API key, "Submit run" and the recent-runs table.

The key lives only in this session (never in the dashboard's configuration): the user
types it, it is checked against the API once (``GET /v1/runs``: 200 or 401), then the
box is cleared and every list and submit of this session sends it.
"""

from __future__ import annotations

from collections.abc import Callable

import httpx
import viser

from ddc_core.config import SimulationConfig

from .runs import KeyRefused, RunsClient, RunsPoller, format_runs_markdown

__all__ = ["RunsPanel"]


class RunsPanel:
    """Key entry, submit button and runs table of one session.

    Parameters
    ----------
    gui : viser.GuiApi
        The session's ``client.gui``.
    client, poller : RunsClient, RunsPoller or None
        The job API, or None when the dashboard has none.
    current_config : callable
        The settings a submit sends (the session's requested config).
    on_input : callable
        Called on every user action here (keeps the session from idling out).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        client: RunsClient | None,
        poller: RunsPoller | None,
        current_config: Callable[[], SimulationConfig],
        on_input: Callable[[], None] = lambda: None,
    ):
        self.client = client
        self.poller = poller
        self.key: str | None = None
        self._current_config = current_config
        self._on_input = on_input
        connected = client is not None
        with gui.add_folder("Runs (job API)"):
            with gui.add_form(None) as self.key_form:
                self.key_box = gui.add_text(
                    "API key", "", visible=False, hint="your job API key; Enter or 'Use key'"
                )
                self.use_key = gui.add_button("Use key", visible=False)
            self.submit = gui.add_button("Submit run", icon=viser.Icon.SEND, disabled=not connected)
            self.status = gui.add_markdown(
                ""
                if connected
                else "**Job API not connected**: start the dashboard "
                "with `ddc serve` or `ddc dashboard --api-url URL` to submit runs."
            )
            self.table = gui.add_markdown("" if not connected else "_loading..._")
        self.submit.on_click(lambda _: self.submit_run())
        self.use_key.on_click(lambda _: self.enter_key(self.key_box.value))
        self.key_form.on_submit(lambda _: self.enter_key(self.key_box.value))
        self.shown_version = -1
        if poller is not None:
            poller.subscribe(None)

    @property
    def keys_required(self) -> bool:
        """Whether the API wants a key (as far as the poller knows)."""
        return self.poller is not None and self.poller.keys_required is True

    def enter_key(self, typed: str) -> None:
        """Check ``typed`` against the API and use it from now on if it is accepted."""
        self._on_input()
        if self.client is None or self.poller is None:
            return
        key = typed.strip() or None
        if key is not None:
            try:
                self.client.recent(1, key)
            except KeyRefused:
                self.status.content = "**key refused**: the job API does not know this key"
                return
            except (httpx.HTTPError, RuntimeError) as exc:
                self.status.content = f"**job API not reachable:** {exc}"
                return
        self.poller.subscribe(key)
        self.poller.unsubscribe(self.key)
        self.key = key
        self.key_box.value = ""  # type: ignore[misc]  # viser's stubs: read-only
        self.shown_version = -1
        self.status.content = (
            f"key accepted (ending `{key[-4:]}`): runs are listed and submitted with it"
            if key
            else "no key in use"
        )

    def submit_run(self) -> None:
        """POST the session's settings as a run with this session's key."""
        self._on_input()
        if self.client is None:
            return
        if self.keys_required and self.key is None:
            self.status.content = (
                "**not submitted:** the job API needs a key; enter yours under 'API key'"
            )
            return
        config = self._current_config()
        try:
            answer = self.client.submit(config, self.key)
        except KeyRefused as exc:
            self.status.content = f"**not submitted:** {exc}"
            return
        except Exception as exc:  # network and API errors alike are shown, not raised
            self.status.content = f"**submit failed:** {exc}"
            return
        self.status.content = (
            f"submitted run `{answer.get('id', '?')}` "
            f"({answer.get('status', '?')}): "
            f"{config.controller.kind.upper()}, "
            f"{config.plant.kind} plant"
        )
        if self.poller is not None:
            self.poller.refresh_soon()

    def refresh(self) -> None:
        """Show the poller's list for this session's key, if it changed since last shown."""
        if self.poller is None or self.client is None:
            return
        show_key = self.keys_required
        if self.key_box.visible != show_key:
            self.key_box.visible = self.use_key.visible = show_key
        view = self.poller.view(self.key)
        if view.version == self.shown_version:
            return
        self.shown_version = view.version
        if self.keys_required and self.key is None:
            self.table.content = "_enter your API key to list and submit runs_"
            return
        self.table.content = format_runs_markdown(view.runs, self.client.api_url) + (
            f"\n\n_{view.error}_" if view.error else ""
        )

    def close(self) -> None:
        """Stop listing for this session."""
        if self.poller is not None:
            self.poller.unsubscribe(self.key)
