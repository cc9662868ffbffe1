"""A small script in each tab that tells its session what viser does not.

viser sends neither the page's URL, nor its width, nor what the browser renders with,
and the number box beside each slider sends every keystroke as a value. The script
(run from an HTML element of the session's own GUI, so only in that tab) fixes both:

* it reports ``{"href", "width", "height", "renderer"}`` on load and on resize,
  through a text input of the session that it hides (typing a value into a React
  input and firing ``input`` is what a user does);
* it holds back keystrokes in a slider's number box and sends the typed text once,
  on Enter or when the box loses focus, as ``{"typed": {"uuid", "text"}}``. The
  session parses, clamps and applies it (:meth:`ClientBridge.on_typed`) and the box
  is set back to what is in effect.

The style sheet keeps the control panel compact (see :data:`PANEL_CSS`).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable
from html import escape

import viser

from .viser_private import element_uuid

__all__ = ["ClientBridge", "PANEL_CSS"]

log = logging.getLogger(__name__)

PANEL_CSS = """
.mantine-Slider-root { margin-right: 0.3em; }
.mantine-NumberInput-input { width: 3.6rem !important; }
"""

_SCRIPT = r"""
(function () {
  var infoUuid = "%(uuid)s";
  window.ddcTyped = %(typed)s;
  window.ddcSliders = %(sliders)s;
  function row(uuid) {
    var label = document.querySelector('label[for="' + uuid + '"]');
    return label ? label.closest('.mantine-Flex-root') : null;
  }
  function send(payload) {
    var r = row(infoUuid);
    if (!r) { setTimeout(function () { send(payload); }, 200); return; }
    r.parentElement.style.display = 'none';
    var input = r.querySelector('input');
    var setter = Object.getOwnPropertyDescriptor(HTMLInputElement.prototype, 'value').set;
    setter.call(input, JSON.stringify(payload) + ' #' + Date.now());
    input.dispatchEvent(new Event('input', {bubbles: true}));
  }
  function renderer() {
    try {
      var gl = document.createElement('canvas').getContext('webgl');
      var ext = gl && gl.getExtension('WEBGL_debug_renderer_info');
      return ext ? String(gl.getParameter(ext.UNMASKED_RENDERER_WEBGL)) : (gl ? 'unknown' : 'none');
    } catch (e) { return 'none'; }
  }
  function info() {
    send({href: location.href, width: window.innerWidth, height: window.innerHeight,
          renderer: renderer(), key: storedKey()});
  }
  // sessionStorage can be refused (a framed page with third-party storage blocked).
  function storedKey() {
    try { return sessionStorage.getItem('ddcApiKey') || ''; } catch (e) { return ''; }
  }
  function rowLabel(el) {
    for (var p = el.parentElement; p; p = p.parentElement) {
      var label = p.querySelector('label[for]');
      if (label) return label;
    }
    return null;
  }
  function shortNumber(v) { return String(parseFloat(Number(v).toPrecision(4))); }
  // Accessible names and units: viser leaves sliders, number boxes and icon buttons
  // without a name, and a slider's value without its unit.
  function annotate() {
    document.querySelectorAll('[role="slider"]').forEach(function (thumb) {
      var label = rowLabel(thumb);
      if (!label) return;
      var spec = window.ddcSliders[label.htmlFor] || {unit: '', log: false};
      var v = parseFloat(thumb.getAttribute('aria-valuenow'));
      var text = spec.log ? (v <= spec.off + 1e-9 ? '0' : shortNumber(Math.pow(10, v)))
                          : shortNumber(v);
      thumb.setAttribute('aria-label', label.textContent);
      thumb.setAttribute('aria-valuetext', text + (spec.unit ? ' ' + spec.unit : ''));
    });
    document.querySelectorAll('input:not([type="hidden"])').forEach(function (input) {
      var label = rowLabel(input);
      if (!label || input.getAttribute('aria-label')) return;
      var box = input.closest('.mantine-NumberInput-root') ? ' (typed value)' : '';
      input.setAttribute('aria-label', label.textContent + box);
      if (label.textContent === 'API key') input.type = 'password';
    });
    document.querySelectorAll('button').forEach(function (b) {
      if (b.textContent.trim() || b.getAttribute('aria-label')) return;
      var icon = b.querySelector('svg[class*="tabler-icon-"]');
      var name = icon ? icon.getAttribute('class').match(/tabler-icon-([a-z-]+)/) : null;
      b.setAttribute('aria-label', name && name[1] !== 'x' ? name[1].replace(/-/g, ' ') : 'close');
    });
  }
  function keepKey(el) {
    var label = el && el.tagName === 'INPUT' ? rowLabel(el) : null;
    if (label && label.textContent === 'API key' && el.value.trim()) {
      try { sessionStorage.setItem('ddcApiKey', el.value.trim()); } catch (e) { /* kept not */ }
    }
  }
  function typedBox(el) {
    for (var p = el.parentElement; p; p = p.parentElement) {
      var label = p.querySelector('label[for]');
      if (label) return window.ddcTyped.indexOf(label.htmlFor) >= 0 ? label.htmlFor : null;
    }
    return null;
  }
  function sliderBox(el) {
    if (!el || el.tagName !== 'INPUT') return null;
    if (!el.closest('.mantine-NumberInput-root')) return typedBox(el);
    var p = el.parentElement;
    while (p && !p.querySelector('[role="slider"]')) p = p.parentElement;
    if (!p) return null;
    var label = null, q = p;
    while (q && !(label = q.querySelector('label[for]'))) q = q.parentElement;
    return label ? label.htmlFor : null;
  }
  function commit(el) {
    var uuid = sliderBox(el);
    if (!uuid || el.dataset.ddcBefore === undefined) return;
    var text = el.value, before = el.dataset.ddcBefore;
    delete el.dataset.ddcBefore;
    if (text === before) return;
    el.value = before;
    send({typed: {uuid: uuid, text: text}});
  }
  if (!window.ddcBridge) {
    window.ddcBridge = true;
    window.addEventListener('input', function (e) {
      var el = e.target;
      if (sliderBox(el)) {
        if (el.dataset.ddcBefore === undefined) el.dataset.ddcBefore = el.defaultValue;
        e.stopImmediatePropagation();
      }
    }, true);
    window.addEventListener('focusin', function (e) {
      if (sliderBox(e.target)) e.target.dataset.ddcBefore = e.target.value;
    }, true);
    window.addEventListener('keydown', function (e) {
      if (e.key === 'Enter') keepKey(e.target);
      if (e.key === 'Enter' && sliderBox(e.target)) { commit(e.target); e.preventDefault(); }
    }, true);
    window.addEventListener('pointerdown', function (e) {
      if (e.target.closest && e.target.closest('button') &&
          e.target.closest('button').textContent.trim() === 'Use key') {
        document.querySelectorAll('input').forEach(keepKey);
      }
    }, true);
    window.addEventListener('focusout', function (e) { commit(e.target); }, true);
    var timer = null;
    window.addEventListener('resize', function () {
      clearTimeout(timer); timer = setTimeout(info, 300);
    });
  }
  // viser's "Software WebGL rendering detected" toast covers the 3D view; the status
  // line says it in one line instead, so the toast is closed as soon as it shows.
  if (!window.ddcToastWatch) {
    var pending = null;
    window.ddcToastWatch = new MutationObserver(function () {
      document.querySelectorAll('.mantine-Notification-root').forEach(function (n) {
        if (n.textContent.indexOf('Software WebGL') < 0) return;
        var close = n.querySelector('button');
        if (close) close.click(); else n.remove();
      });
      if (!pending) pending = setTimeout(function () { pending = null; annotate(); }, 150);
    });
    window.ddcToastWatch.observe(document.body, {
      childList: true, subtree: true, attributes: true, attributeFilter: ['aria-valuenow']
    });
  }
  if (window.ddcInfoSent !== infoUuid) { window.ddcInfoSent = infoUuid; info(); }
})();
"""


class ClientBridge:
    """The per-tab script and the hidden input it reports through.

    Parameters
    ----------
    gui : viser.GuiApi
        The session's ``client.gui``.
    on_info : callable
        Called with the page's ``{"href", "width", "height", "renderer"}``.
    on_typed : callable
        Called with (uuid, typed text) when a slider's number box, or one of
        ``typed_boxes``, is committed.
    typed_boxes : tuple of str
        Uuids of text inputs whose keystrokes are held back like a number box's.
    slider_units : dict
        Slider uuid -> ``{"unit": "mm", "log": False}`` (``"off"``: the log slider's
        position that means 0), for each slider's ``aria-valuetext``.
    hidden_number_boxes : tuple of str
        Uuids of sliders whose number box is hidden (log sliders: a box beside them
        shows the value in its unit).
    """

    def __init__(
        self,
        gui: viser.GuiApi,
        on_info: Callable[[dict], None],
        on_typed: Callable[[str, str], None],
        typed_boxes: tuple[str, ...] = (),
        hidden_number_boxes: tuple[str, ...] = (),
        slider_units: dict[str, dict] | None = None,
    ):
        self._on_info = on_info
        self._on_typed = on_typed
        self.info: dict = {}
        self.box = gui.add_text("ddc client", "", hint="filled in by the page's script")
        script = escape(
            _SCRIPT
            % {
                "uuid": element_uuid(self.box),
                "typed": json.dumps(list(typed_boxes)),
                "sliders": json.dumps(slider_units or {}),
            },
            quote=True,
        )
        hidden = "".join(
            f'.mantine-Flex-root:has(> div > p > label[for="{uuid}"]) '
            ".mantine-NumberInput-root { display: none; }\n"
            for uuid in hidden_number_boxes
        )
        self.html = gui.add_html(
            f"<style>{PANEL_CSS}{hidden}</style>"
            f'<img alt="" src="data:," style="display:none" onerror="{script}">'
        )
        self.box.on_update(lambda _: self._received(self.box.value))

    def _received(self, raw: str) -> None:
        text = raw.rsplit(" #", 1)[0]
        if not text:
            return
        try:
            payload = json.loads(text)
        except ValueError:
            log.warning("client bridge: not JSON: %r", text[:200])
            return
        if not isinstance(payload, dict):
            return
        typed = payload.get("typed")
        if isinstance(typed, dict):
            self._on_typed(str(typed.get("uuid", "")), str(typed.get("text", "")))
        elif "href" in payload:
            self.info = payload
            self._on_info(payload)
