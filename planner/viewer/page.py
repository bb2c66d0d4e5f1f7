"""``plan.html``: one self-contained page that replays a plan in 3-D.

The page inlines meshcat's viewer bundle (three.js, its orbit controls and meshcat's scene
tree, from the ``meshcat`` package: the ``view`` extra) and the scene of
:func:`planner.viewer.scene.build_scene` as JSON, and adds its own small controls (play,
pause, a time slider, the playback speed with 1x = real time, the phase and the actuator
nearest a limit). It loads nothing: no network, no server, no other file; its
Content-Security-Policy forbids any fetch, so a browser refuses one should a script try.

In the page, ``window.centaurob`` exposes ``seek(t)``, ``play()``, ``pause()``, ``time``,
``duration`` and ``ready``; ``plan.html#t=1.5`` opens paused at 1.5 s (``#t=1.5&play``
plays from there), a bare ``plan.html`` plays from the start.
"""

from __future__ import annotations

import html
import importlib.util
import json
from pathlib import Path
from typing import Any

from planner.profiles.extras import MissingExtra
from planner.viewer.scene import ViewerScene

__all__ = ["viewer_bundle", "render_page", "BUNDLE_PATH"]

#: the viewer bundle inside the ``meshcat`` package
BUNDLE_PATH = ("viewer", "dist", "main.min.js")


def viewer_bundle() -> tuple[str, str]:
    """The JavaScript of meshcat's viewer and its licence notice.

    Only the file is read: the ``meshcat`` Python package is not imported (its import starts
    a ZeroMQ client the page has no use for).

    Raises
    ------
    MissingExtra
        ``meshcat`` is not installed (``pip install 'centaurob-planner[view]'``).
    """
    spec = importlib.util.find_spec("meshcat")
    folders = list(spec.submodule_search_locations or []) if spec is not None else []
    for folder in folders:
        path = Path(folder).joinpath(*BUNDLE_PATH)
        if path.is_file():
            notice = path.with_name(path.name + ".LICENSE.txt")
            licence = notice.read_text(encoding="utf-8") if notice.is_file() else ""
            # (a closing tag inside the script would end it early; "<\/" is the same text to JS)
            bundle = path.read_text(encoding="utf-8").replace("</script", "<\\/script")
            return bundle, licence
    raise MissingExtra("plan.html (the 3-D replay)", "meshcat", "view")


def _script_json(obj: Any) -> str:
    """JSON that is safe inside a ``<script>`` element (no ``<``, ``>`` or ``&`` in it)."""
    text = json.dumps(obj, separators=(",", ":"), allow_nan=False)
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


_STYLE = """
body { margin: 0; font: 13px/1.35 system-ui, sans-serif; }
#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }
#cb-panel { position: absolute; left: 10px; bottom: 10px; background: rgba(255,255,255,0.88);
  padding: 8px 10px; border-radius: 6px; min-width: 460px; box-shadow: 0 1px 4px rgba(0,0,0,0.3); }
#cb-panel .row { display: flex; align-items: center; gap: 8px; margin: 2px 0; }
#cb-time { flex: 1; }
#cb-play { width: 64px; }
#cb-clock { font-variant-numeric: tabular-nums; min-width: 110px; text-align: right; }
#cb-title { position: absolute; left: 10px; top: 8px; background: rgba(255,255,255,0.8); padding: 4px 8px;
  border-radius: 4px; }
.cb-bar { display: inline-block; width: 120px; height: 10px; vertical-align: middle; }
.cb-dot { display: inline-block; width: 9px; height: 9px; border-radius: 50%; vertical-align: middle; }
.cb-line { display: inline-block; width: 16px; height: 2px; vertical-align: middle; }
"""

_SCRIPT = """
(function () {
  "use strict";
  const scene = JSON.parse(document.getElementById("cb-scene").textContent);
  const info = scene.info, T = scene.duration;
  const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  scene.commands.forEach(function (c) { viewer.handle_command(c); });
  const anim = viewer.animator;
  // meshcat's actions only move while "running": run them all, paused, and set their time here
  anim.actions.forEach(function (a) { a.play(); a.paused = true; });
  // meshcat's camera sits in a frame turned so that y is up: world (x, y, z) is (x, z, -y) there
  const tg = info.camera.target, d = info.camera.distance;
  viewer.camera.position.set(tg[0] + 0.35 * d, tg[2] + 0.5 * d, -(tg[1] - 0.8 * d));
  viewer.controls.target.set(tg[0], tg[2], -tg[1]);
  viewer.controls.update();
  const $ = function (id) { return document.getElementById(id); };
  const slider = $("cb-time"), clock = $("cb-clock"), button = $("cb-play");
  slider.max = T;
  const C = window.centaurob = { duration: T, time: 0, playing: false, speed: 1, ready: false, info: info };
  function sampleAt(t) {
    const ts = info.times;
    let lo = 0, hi = ts.length - 1;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (ts[mid] <= t + 1e-9) lo = mid; else hi = mid - 1; }
    return lo;
  }
  function phaseAt(t) {
    let k = 0;
    info.phases.forEach(function (ph, i) { if (ph.t0 <= t + 1e-9) k = i; });
    return k;
  }
  C.seek = function (t) {
    t = Math.min(Math.max(+t || 0, 0), T);
    C.time = t;
    anim.seek(t);
    slider.value = t;
    clock.textContent = t.toFixed(2) + " / " + T.toFixed(2) + " s";
    if (info.phases.length) {
      const k = phaseAt(t), ph = info.phases[k];
      $("cb-phase").textContent = "phase " + (k + 1) + "/" + info.phases.length + ": " + ph.name +
        " (support " + (ph.support || []).join(" + ") + ")";
    }
    const i = sampleAt(t), w = info.worst;
    $("cb-worst").textContent = "nearest a limit: actuator " + w.actuator[i] + ", " +
      Math.round(100 * w.margin[i]) + " % of its " + w.limit[i] + " margin left";
    viewer.set_dirty();
  };
  let last = null;
  C.play = function () {
    if (C.time >= T) C.seek(0);
    C.playing = true; last = null; button.textContent = "Pause";
  };
  C.pause = function () { C.playing = false; button.textContent = "Play"; };
  function tick(now) {
    if (C.playing) {
      if (last !== null) {
        C.seek(C.time + (now - last) / 1000 * C.speed);
        if (C.time >= T) C.pause();
      }
      last = now;
    }
    requestAnimationFrame(tick);
  }
  button.addEventListener("click", function () { if (C.playing) C.pause(); else C.play(); });
  slider.addEventListener("input", function () { C.pause(); C.seek(parseFloat(slider.value)); });
  $("cb-speed").addEventListener("change", function (e) { C.speed = parseFloat(e.target.value); });
  document.addEventListener("keydown", function (e) {
    if (e.code === "Space" && e.target.tagName !== "SELECT") { e.preventDefault(); button.click(); }
  });
  const start = location.hash.match(/t=([0-9.]+)/);
  C.seek(start ? parseFloat(start[1]) : 0);
  if (!start || /play/.test(location.hash)) C.play();
  requestAnimationFrame(tick);
  C.ready = true;
})();
"""


def _legend(info: dict[str, Any]) -> str:
    stops = ", ".join(f"rgb({int(255 * c[0])},{int(255 * c[1])},{int(255 * c[2])}) {100 * s:.0f}%"
                      for s, c in info["margin_stops"])
    return (f'<span>sleeve colour: margin to the nearest actuator limit, 0 '
            f'<span class="cb-bar" style="background: linear-gradient(to right, {stops})"></span> 100 %</span>'
            ' &nbsp; <span class="cb-dot" style="background:#d91a1a"></span> FRI'
            ' &nbsp; <span class="cb-dot" style="background:#1a9933"></span> GCoM'
            ' &nbsp; <span class="cb-line" style="background:#1a40d9"></span> support polygon')


def render_page(scene: ViewerScene, title: str) -> str:
    """The HTML of the replay (module docstring).

    Raises
    ------
    MissingExtra
        meshcat's viewer bundle is not installed.
    """
    bundle, licence = viewer_bundle()
    info = scene.info
    status = "dense check passed" if info.get("checks_ok") else "dense check FAILED"
    heading = (f"{html.escape(title)} &middot; model {html.escape(str(info.get('model')))} &middot; "
               f"{scene.duration:.2f} s, {info['samples']} samples at {info.get('rate_hz')} Hz &middot; {status}")
    speeds = "".join(f'<option value="{v}"{" selected" if v == 1 else ""}>{label}</option>'
                     for v, label in ((0.1, "0.1x"), (0.25, "0.25x"), (0.5, "0.5x"), (1, "1x (real time)"),
                                      (2, "2x"), (4, "4x")))
    payload = _script_json({"commands": scene.commands, "duration": scene.duration, "info": info})
    licence_comment = licence.replace("*/", "* /")
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta http-equiv="Content-Security-Policy"
      content="default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data: blob:">
<title>{html.escape(title)}</title>
<style>{_STYLE}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="cb-title">{heading}</div>
<div id="cb-panel">
  <div class="row"><button id="cb-play">Play</button><input id="cb-time" type="range" min="0" step="0.005"
    value="0"><span id="cb-clock"></span></div>
  <div class="row"><label>speed <select id="cb-speed">{speeds}</select></label><span id="cb-phase"></span></div>
  <div class="row" id="cb-worst"></div>
  <div class="row">{_legend(info)}</div>
</div>
<script type="application/json" id="cb-scene">{payload}</script>
<!-- meshcat viewer bundle (MIT licence), https://github.com/meshcat-dev/meshcat -->
<script>/*{licence_comment}*/
{bundle}
</script>
<script>{_SCRIPT}</script>
</body>
</html>
"""
