"""``plan.html``, the 3-D replay: its scene, its file, and the page in headless Chromium.

One straight step (0.25 m in 3 s, the duration given so that it plans in seconds on CasADi's
virtual machine) is planned once for the module. The browser test drives Debian's
``chromium`` over the DevTools protocol (on a pipe: no port, no websocket library), with a
proxy that leads nowhere, and records every request the page makes: only the page itself and
inline ``data:`` URLs may appear. ``.ci/run`` installs chromium; without it the test fails in
CI (``CI`` set) and is skipped, saying why, elsewhere.
"""

from __future__ import annotations

import base64
import fcntl
import io
import json
import os
import re
import select
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest

from planner.api import Planner
from planner.cli import main
from planner.kinematics.robot import ACTUATOR_NAMES
from planner.model import load
from planner.profiles.outputs import write_visuals
from planner.viewer import write_view
from planner.viewer.scene import ROOT, actuator_margins, actuator_shapes, build_scene, margin_color
from planner.viewer.threejs import triangulate

STEP = {"kind": "straight", "length": 0.25, "duration": 4.0, "id": "view-step"}


@pytest.fixture(scope="module")
def model():
    return load()


@pytest.fixture(scope="module")
def plan(model):
    return json.loads(json.dumps(Planner(model).plan_step(STEP)))  # (what a file holds)


@pytest.fixture(scope="module")
def scene(plan, model):
    return build_scene(plan, model)


def _animations(scene) -> dict[str, dict[str, dict]]:
    """path -> track name -> track of the scene's animation."""
    (anim,) = [c for c in scene.commands if c["type"] == "set_animation"]
    return {a["path"]: {t["name"]: t for t in a["clip"]["tracks"]} for a in anim["animations"]}


# ------------------------------------------------------------------------------------ the scene
def test_margins_are_fractions_of_each_limit(plan, model):
    margin, which = actuator_margins(plan, model)
    assert margin.shape == which.shape == (len(plan["t"]), 12)
    # a plan that passed its dense check keeps every actuator within its limits
    assert plan["checks"]["ok"] and margin.min() >= -1e-9 and margin.max() <= 1.0
    act = model.actuator
    vel = np.abs(np.array(plan["actuators"]["velocity"]))
    # where the speed is the nearest limit, the margin is exactly the speed left
    rows, cols = np.nonzero(which == 1)
    assert rows.size
    assert np.allclose(margin[rows, cols], 1.0 - vel[rows, cols] / act.velocity_max)
    # and no limit is nearer than the one named
    length = np.array(plan["actuators"]["length"])
    half = 0.5 * (act.length_max - act.length_min)
    left = np.minimum(length - act.length_min, act.length_max - length) / half
    assert np.all(margin <= left + 1e-12) and np.all(margin <= 1.0 - vel / act.velocity_max + 1e-12)
    colors = margin_color(np.array([0.0, 0.5, 1.0]))
    assert colors[0, 0] > 0.8 > colors[0, 1] and colors[2, 1] > colors[2, 0]  # red at a limit, green far from it


def test_actuator_bodies_are_placed_by_the_kinematics(plan, model, scene):
    tracks = _animations(scene)
    n = len(scene.times)
    assert np.isclose(scene.times[-1], plan["t"][-1]) and np.all(np.diff(scene.times) > 0)
    rows = [int(round(t * plan["rate_hz"])) for t in scene.times]
    hip_p = np.array(plan["platforms"]["hip"]["p"])[rows]
    hip_q = np.array(plan["platforms"]["hip"]["q"])[rows]
    from scipy.spatial.transform import Rotation

    joints = np.vstack([leg.hip_joints_in_hip for leg in model.legs])
    for a, name in enumerate(ACTUATOR_NAMES):
        sleeve = tracks[f"{ROOT}/robot/sleeves/{name}"]
        p = np.array(sleeve[".position"]["values"]).reshape(n, 3)
        # a sleeve's frame sits at its Cardan centre: the hip pose applied to the model's joint
        expected = hip_p + Rotation.from_quat(hip_q).apply(joints[a])
        assert np.abs(p - expected).max() < 2e-5, name
        q = np.array(sleeve[".quaternion"]["values"]).reshape(n, 4)
        assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-4)
        assert len(tracks[f"{ROOT}/robot/sleeves/{name}/<object>"][".material.color"]["values"]) == 3 * n
        # the shaft's frame sits at the DCJ centre, one actuator length away along the sleeve's axis
        shaft = np.array(tracks[f"{ROOT}/robot/shafts/{name}"][".position"]["values"]).reshape(n, 3)
        length = np.array(plan["actuators"]["length"])[rows, a]
        assert np.abs(np.linalg.norm(shaft - p, axis=1) - length).max() < 1e-4
    shapes = actuator_shapes(model)
    act = model.actuator
    # drawn sleeve and shaft overlap at full extension and fit at full retraction
    assert shapes["sleeve_length"] + shapes["shaft_length"] > act.length_max
    assert max(shapes["sleeve_length"], shapes["shaft_length"]) < act.length_min
    assert shapes["shaft_radius"] < shapes["sleeve_radius"]


def test_support_polygons_shown_while_they_support(plan, scene):
    tracks = _animations(scene)
    polygons = {p: t[".visible"] for p, t in tracks.items() if p.startswith(f"{ROOT}/support/")}
    assert len(polygons) >= 3  # double support, then each foot alone (and double again)
    t = np.array(plan["t"])
    single = [ph for ph in plan["phases"] if len(ph["support"]) == 1]
    for ph in single:
        mid = 0.5 * (ph["t0"] + ph["t1"])
        shown = []
        for track in polygons.values():
            k = np.searchsorted(track["times"], mid, side="right") - 1
            shown.append(track["values"][k])
        assert sum(shown) == 1, ph["name"]  # exactly one polygon at a time
    assert t[-1] == pytest.approx(scene.duration)


def test_terrain_patches_are_drawn(plan, model):
    stepped = json.loads(json.dumps(plan))
    stepped["request"]["terrain"] = {"patches": [
        {"polygon": [[0.3, -0.5], [0.8, -0.5], [0.8, 0.5], [0.55, 0.1], [0.3, 0.5]], "z": 0.05},
        {"polygon": [[-0.5, -0.5], [-0.2, -0.5], [-0.2, 0.5]], "z": 0.0, "normal": [0.1, 0.0, 1.0]}]}
    scene = build_scene(stepped, model)
    assert scene.info["terrain_patches"] == 2
    objects = {c["path"]: c["object"] for c in scene.commands if c["type"] == "set_object"}
    patch = objects[f"{ROOT}/terrain/patch0"]["geometries"][0]["data"]
    z = np.array(patch["attributes"]["position"]["array"]).reshape(-1, 3)[:, 2]
    assert np.allclose(z, 0.05 - 0.002)  # level patch, drawn just below its plane
    tilted = np.array(objects[f"{ROOT}/terrain/patch1"]["geometries"][0]["data"]["attributes"]["position"]["array"])
    tilted = tilted.reshape(-1, 3)
    assert tilted[1, 2] < tilted[0, 2]  # the normal leans towards +x: the plane falls along x
    assert build_scene(plan, model).info["terrain_patches"] == 0


def test_triangulation_covers_concave_polygons():
    poly = np.array([[0, 0], [2, 0], [2, 2], [1, 0.5], [0, 2]], float)  # concave (an arrowhead)
    for p in (poly, poly[::-1]):
        tris = triangulate(p)
        assert len(tris) == len(p) - 2
        area = 0.0
        for a, b, c in tris:
            cross = (p[b, 0] - p[a, 0]) * (p[c, 1] - p[a, 1]) - (p[b, 1] - p[a, 1]) * (p[c, 0] - p[a, 0])
            assert cross > 0  # counter-clockwise, inside the outline
            area += 0.5 * cross
        assert area == pytest.approx(2.5)  # the polygon's area: 4 less the notch (1.5)


# ------------------------------------------------------------------------------------- the file
def test_page_is_self_contained(plan, model, tmp_path):
    path = write_view(plan, model, tmp_path / "plan.html")
    text = path.read_text(encoding="utf-8")
    assert text.startswith("<!DOCTYPE html>") and "MeshCat.Viewer" in text
    # nothing to fetch: no external script, style sheet, image or frame, and a policy that forbids one
    assert not re.search(r"<(script|img|iframe|link|audio|video|source)\b[^>]*\b(src|href)\s*=", text, re.I)
    assert "default-src 'none'" in text
    scene = json.loads(re.search(r'<script type="application/json" id="cb-scene">(.*?)</script>', text, re.S)[1])
    assert scene["duration"] == pytest.approx(plan["t"][-1]) and scene["info"]["id"] == "view-step"


def test_missing_extras_are_named(plan, model, tmp_path, monkeypatch, capsys):
    import importlib.util
    import sys

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "meshcat" else real(name, *a))
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # (import matplotlib now fails)
    warnings: list[str] = []
    files = write_visuals(plan, model, tmp_path, warn=warnings.append)
    assert files == [] and not (tmp_path / "plan.html").exists()
    assert len(warnings) == 2
    assert "matplotlib" in warnings[0] and "pip install 'centaurob-planner[plots]'" in warnings[0]
    assert "meshcat" in warnings[1] and "pip install 'centaurob-planner[view]'" in warnings[1]
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    assert main(["view", str(tmp_path / "plan.json")]) == 2
    assert "centaurob-planner[view]" in capsys.readouterr().err


def test_view_command(plan, tmp_path, capsys):
    (tmp_path / "plan.json").write_text(json.dumps(plan))
    assert main(["view", str(tmp_path / "plan.json"), "--out", str(tmp_path / "replay.html"), "--fps", "20"]) == 0
    assert (tmp_path / "replay.html").stat().st_size > 500_000  # the viewer bundle is inline
    assert "wrote" in capsys.readouterr().out
    (tmp_path / "broken.json").write_text("{")
    assert main(["view", str(tmp_path / "broken.json")]) == 2
    assert "not valid JSON" in capsys.readouterr().err


# ---------------------------------------------------------------------------------- the browser
class Chromium:
    """Headless Chromium driven over the DevTools protocol on ``--remote-debugging-pipe``
    (messages are JSON, each ended by a NUL byte, read from fd 4 and written to fd 3)."""

    def __init__(self, exe: str, width: int = 1100, height: int = 750) -> None:
        self.profile = tempfile.mkdtemp(prefix="centaurob-chromium-")
        to_browser_r, self.to_browser = os.pipe()
        self.from_browser, from_browser_w = os.pipe()
        # (fds 3 and 4 must be the pipes in the child: keep ours clear of those numbers)
        child_r = fcntl.fcntl(to_browser_r, fcntl.F_DUPFD, 10)
        child_w = fcntl.fcntl(from_browser_w, fcntl.F_DUPFD, 10)
        os.close(to_browser_r)
        os.close(from_browser_w)

        def in_child() -> None:
            os.dup2(child_r, 3)
            os.dup2(child_w, 4)

        args = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
                "--disable-sync", "--disable-extensions", "--proxy-server=127.0.0.1:9",
                f"--user-data-dir={self.profile}", f"--window-size={width},{height}",
                "--remote-debugging-pipe", "about:blank"]
        self.proc = subprocess.Popen(args, preexec_fn=in_child, pass_fds=(3, 4), stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(child_r)
        os.close(child_w)
        self.buffer = b""
        self.last_id = 0
        self.events: list[dict] = []
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        self.session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
        for domain in ("Network", "Page", "Runtime"):
            self.send(f"{domain}.enable", page=True)
        self.send("Emulation.setDeviceMetricsOverride", {"width": width, "height": height, "deviceScaleFactor": 1,
                                                         "mobile": False}, page=True)

    def _message(self, deadline: float) -> dict:
        while b"\0" not in self.buffer:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self.from_browser], [], [], left)[0]:
                raise TimeoutError("chromium did not answer")
            chunk = os.read(self.from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed its pipe")
            self.buffer += chunk
        message, self.buffer = self.buffer.split(b"\0", 1)
        return json.loads(message)

    def send(self, method: str, params: dict | None = None, page: bool = False, timeout: float = 60.0) -> dict:
        self.last_id += 1
        message = {"id": self.last_id, "method": method, "params": params or {}}
        if page:
            message["sessionId"] = self.session
        os.write(self.to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._message(deadline)
            if reply.get("id") == self.last_id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def evaluate(self, expression: str) -> object:
        result = self.send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                                "awaitPromise": True}, page=True)
        if "exceptionDetails" in result:
            raise RuntimeError(f"{expression}: {result['exceptionDetails']}")
        return result["result"].get("value")

    def open(self, url: str, ready: str, timeout: float = 60.0) -> None:
        """Navigate to ``url`` and wait until the expression ``ready`` is true."""
        self.send("Page.navigate", {"url": url}, page=True)
        end = time.monotonic() + timeout
        while not self.evaluate(ready):
            if time.monotonic() > end:
                raise TimeoutError(f"{url}: not ready within {timeout} s")
            time.sleep(0.1)

    def screenshot(self) -> np.ndarray:
        from PIL import Image

        data = base64.b64decode(self.send("Page.captureScreenshot", {"format": "png"}, page=True)["data"])
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB")).astype(int)

    def requests(self, since: int = 0) -> list[str]:
        """URLs the page asked for, from event ``since`` on."""
        return [e["params"]["request"]["url"] for e in self.events[since:]
                if e.get("method") == "Network.requestWillBeSent"]

    def errors(self) -> list[dict]:
        return [e["params"] for e in self.events if e.get("method") == "Runtime.exceptionThrown"]

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(10)
        for fd in (self.to_browser, self.from_browser):
            os.close(fd)
        shutil.rmtree(self.profile, ignore_errors=True)


@pytest.fixture(scope="module")
def chromium():
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        message = "Debian's chromium is not installed (apt-get install chromium; .ci/run installs it)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    browser = Chromium(exe)
    yield browser
    browser.close()


def _next_frame(browser: Chromium) -> None:
    browser.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(() => r(true))))")


def test_the_detector_sees_network_requests(chromium, tmp_path):
    """The request log is what the replay test trusts: a page that fetches is caught."""
    page = tmp_path / "fetches.html"
    page.write_text('<!DOCTYPE html><img src="http://127.0.0.1:9/x.png"><script>document.title = "ok"</script>')
    before = len(chromium.events)
    chromium.open(page.as_uri(), "document.readyState === 'complete'")
    urls = [u for u in chromium.requests(before) if not u.startswith("file:")]
    assert "http://127.0.0.1:9/x.png" in urls


def test_replay_in_a_browser(chromium, plan, model, tmp_path):
    path = write_view(plan, model, tmp_path / "plan.html")
    chromium.events.clear()
    chromium.open(path.as_uri() + "#t=0", "Boolean(window.centaurob && window.centaurob.ready)")
    assert chromium.evaluate("centaurob.duration") == pytest.approx(plan["t"][-1])
    assert chromium.evaluate("centaurob.playing") is False  # (#t= opens paused)
    # only the 3-D pane in the comparisons: the text of the controls changes with time too
    chromium.evaluate("document.getElementById('cb-panel').style.display = 'none';"
                      "document.getElementById('cb-title').style.display = 'none'; true")
    shots = {}
    for t in (0.6, 2.0):  # foot 1 in the air, then foot 2
        assert chromium.evaluate(f"centaurob.seek({t}); centaurob.time") == pytest.approx(t)
        _next_frame(chromium)
        shots[t] = chromium.screenshot()
    hide = "viewer.scene_tree.find(['centaurob', 'robot']).object.visible = {}; viewer.set_dirty(); true"
    chromium.evaluate(hide.format("false"))
    _next_frame(chromium)
    empty = chromium.screenshot()
    chromium.evaluate(hide.format("true"))
    chromium.evaluate("document.getElementById('cb-panel').style.display = '';"
                      "document.getElementById('cb-title').style.display = ''; true")
    _next_frame(chromium)
    (tmp_path / "replay-2.0s.png").write_bytes(base64.b64decode(
        chromium.send("Page.captureScreenshot", {"format": "png"}, page=True)["data"]))

    def changed(a: np.ndarray, b: np.ndarray) -> float:
        return float(np.mean(np.abs(a - b).max(axis=2) > 40))

    pixels = shots[0.6].shape[0] * shots[0.6].shape[1]
    assert pixels > 500_000
    robot = changed(shots[0.6], empty)
    assert robot > 0.015, f"the robot covers {robot:.1%} of the view"  # it is drawn, and big enough to see
    assert changed(shots[0.6], shots[2.0]) > 0.005  # and it moved
    # the sleeves are drawn in the margin colours: saturated yellow-green-red, not the grey of the rest
    rgb = shots[0.6]
    saturated = (rgb.max(axis=2) - rgb.min(axis=2) > 120) & (rgb[..., 2] < 90)
    assert saturated.mean() > 0.005
    # no request but the page itself and inline data
    page_url = path.as_uri()
    others = [u for u in chromium.requests() if not (u.split("#")[0] == page_url or u.startswith("data:"))]
    assert others == []
    assert chromium.requests()[0].split("#")[0] == page_url
    assert chromium.errors() == []
    # playing advances the clock at the chosen speed
    chromium.evaluate("centaurob.seek(0); centaurob.speed = 1; centaurob.play(); true")
    time.sleep(0.6)
    played = chromium.evaluate("centaurob.pause(); centaurob.time")
    assert 0.2 < played < 2.5
