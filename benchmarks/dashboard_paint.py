"""What a student's browser paints: the dashboard in headless chromium (SwiftShader).

Used by ``benchmarks/dashboard.py`` (``--browser``). Three measurements, each in the
page itself (``performance.now()``, a ``MutationObserver`` on the readouts and
``requestAnimationFrame``, so a number counts only what reached a painted frame):

* paint rate: animation frames per second in which the readout text changed, in one
  tab in low-graphics mode (``?graphics=low``), over ``seconds``;
* slider latency: from a W4 slider keydown to the first painted frame whose readout
  shows the new W4 in effect (the server applies it at the next controller step);
* three tabs opened together: seconds from opening them until each paints a live
  readout (the first animation frame after its clock has advanced), noted by each
  page itself.
"""

from __future__ import annotations

import time

import numpy as np

from tests.support.dashboard_probe import launch_chromium

__all__ = ["paint_rate", "slider_latency", "tabs_to_live", "measure_browser"]

PAINT_JS = """
async (seconds) => await new Promise((resolve) => {
  const readout = [...document.querySelectorAll('p, div')].find(
      (e) => e.children.length < 30 && (e.textContent || '').startsWith('t ')
              && (e.textContent || '').includes('e_rms'));
  let changed = false, painted = 0;
  const obs = new MutationObserver(() => { changed = true; });
  obs.observe(document.body, {subtree: true, childList: true, characterData: true});
  const t0 = performance.now();
  const tick = () => {
    if (changed) { painted += 1; changed = false; }
    if (performance.now() - t0 < seconds * 1000) requestAnimationFrame(tick);
    else { obs.disconnect(); resolve([painted, (performance.now() - t0) / 1000,
                                      readout ? 1 : 0]); }
  };
  requestAnimationFrame(tick);
})
"""

SLIDER_JS = """
async ([target]) => {
  const thumb = document.querySelector('[role="slider"][aria-valuemin="-1"][aria-valuemax="4"]');
  thumb.focus();
  return await new Promise((resolve) => {
    let t0 = 0;
    const obs = new MutationObserver(() => {
      if ((document.body.textContent || '').includes(target)) {
        obs.disconnect();
        requestAnimationFrame(() => resolve(performance.now() - t0));
      }
    });
    obs.observe(document.body, {subtree: true, childList: true, characterData: true});
    t0 = performance.now();
    thumb.dispatchEvent(new KeyboardEvent("keydown", {key: "ArrowRight", bubbles: true}));
    setTimeout(() => resolve(-1), 10000);
  });
}
"""

# Run in every page before its own scripts: notes (epoch ms) the first animation frame
# after the readout's clock has advanced past the first value the page showed.
LIVE_JS = """
window.ddcLiveAt = null;
document.addEventListener('DOMContentLoaded', () => {
  let first = null;
  const obs = new MutationObserver(() => {
    const m = (document.body.textContent || '').match(/t\\s+([0-9.]+) s/);
    if (!m) return;
    const clock = parseFloat(m[1]);
    if (first === null) { first = clock; return; }
    if (clock > first) {
      obs.disconnect();
      requestAnimationFrame(() => {
        window.ddcLiveAt = performance.timeOrigin + performance.now();
      });
    }
  });
  obs.observe(document.body, {subtree: true, childList: true, characterData: true});
});
"""


def _open(browser, url: str, viewport=(1366, 768)):
    page = browser.new_page(viewport={"width": viewport[0], "height": viewport[1]})
    page.goto(url)
    page.get_by_text("in effect:").first.wait_for(timeout=120000)
    return page


def paint_rate(browser, url: str, seconds: float) -> dict:
    """Painted readout updates per second in one low-graphics tab."""
    page = _open(browser, url + "/?graphics=low")
    try:
        time.sleep(2.0)
        painted, elapsed, _ = page.evaluate(PAINT_JS, seconds)
    finally:
        page.close()
    return {"painted": int(painted), "seconds": float(elapsed), "per_s": float(painted / elapsed)}


def slider_latency(browser, url: str, changes: int) -> list[float]:
    """Keydown on the W4 slider to the painted readout, seconds, ``changes`` times."""
    from web.controls import W4_SLIDER, format_weight

    page = _open(browser, url + "/?graphics=low")
    out = []
    try:
        time.sleep(2.0)
        position = W4_SLIDER.off_exponent
        for _ in range(changes):
            position = round(position + W4_SLIDER.step, 1)
            ms = page.evaluate(SLIDER_JS, [f"W4 {format_weight(W4_SLIDER.value(position))} N/J"])
            if ms >= 0:
                out.append(ms / 1e3)
            time.sleep(0.3)
    finally:
        page.close()
    return out


def tabs_to_live(browser, url: str, tabs: int, timeout_s: float = 120.0) -> list[float]:
    """Open ``tabs`` tabs together; seconds until each paints an advancing clock.

    Each page notes the time itself (:data:`LIVE_JS`), so how often this process
    asks does not enter the figure."""
    context = browser.new_context(viewport={"width": 1366, "height": 768})
    context.add_init_script(LIVE_JS)
    pages = [context.new_page() for _ in range(tabs)]
    t0 = time.time()
    for page in pages:
        page.goto(url, wait_until="commit")
    live: list[float | None] = [None] * tabs
    try:
        while None in live and time.time() - t0 < timeout_s:
            time.sleep(0.5)
            for i, page in enumerate(pages):
                if live[i] is None:
                    at = page.evaluate("window.ddcLiveAt")
                    live[i] = None if at is None else at / 1e3 - t0
    finally:
        context.close()
    return [v if v is not None else float("inf") for v in live]


def measure_browser(url: str, seconds: float, changes: int) -> dict:
    """All three measurements against the dashboard at ``url``, with their verdicts."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = launch_chromium(p)
        try:
            rate = paint_rate(browser, url, seconds)
            latency = slider_latency(browser, url, changes)
            three = tabs_to_live(browser, url, 3)
        finally:
            browser.close()
    median = float(np.median(latency)) if latency else float("inf")
    return {
        "paint_low_graphics": {**rate, "target_per_s": 20.0, "met": rate["per_s"] >= 20.0},
        "slider_to_paint_s": {
            "n": len(latency),
            "median": median,
            "all": [round(v, 4) for v in latency],
            "target_median": 0.3,
            "met": median <= 0.3,
        },
        "three_tabs_live_s": {"each": three, "target": 5.0, "met": max(three) <= 5.0},
    }
