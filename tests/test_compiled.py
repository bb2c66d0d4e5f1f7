"""Compiled functions: the disk cache's key and policy, the planner's compile modes, and the
service's background build (with stand-in commands: the real build takes minutes)."""

from __future__ import annotations

import json
import sys
import time

import casadi as ca
import numpy as np
import pytest

from planner import api
from planner.api import Planner
from planner.casadi_tools import COMPILE_RECORDS, NotCompiled, cached_only, compile_function
from planner.compile_mode import compile_mode, compiler_path
from planner.optimization import compiled
from service.compiling import BackgroundCompile
from service.logs import JsonLog

needs_compiler = pytest.mark.skipif(compiler_path() is None, reason="no C compiler on this machine")


def _function(name: str, scale: float = 1.0) -> ca.Function:
    x = ca.SX.sym("x", 3)
    y = ca.vertcat(ca.sin(x[0]) * x[1] ** 2, scale * ca.exp(-x[2]) + x[0] * x[1])
    return ca.Function(name, [x], [y, ca.jacobian(y, x)])


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("CENTAUROB_CACHE", str(tmp_path))
    return tmp_path


@needs_compiler
def test_compiled_function_matches_and_is_found_again_without_building(cache):
    fn = _function("centaurob_test_fn")
    first = compile_function(fn, cse=True)
    libs = sorted(cache.glob("centaurob_test_fn_*.so"))
    assert len(libs) == 1 and "compile_s" in COMPILE_RECORDS["centaurob_test_fn"]
    x = np.array([0.3, -1.2, 0.7])
    for a, b in zip(first(x), fn(x)):
        np.testing.assert_allclose(np.array(a), np.array(b), rtol=1e-13, atol=1e-14)
    stamp = libs[0].stat().st_mtime_ns
    with cached_only():  # the same expression graph: found by its key, nothing compiled
        again = compile_function(_function("centaurob_test_fn"), cse=True)
    assert sorted(cache.glob("centaurob_test_fn_*.so")) == libs and libs[0].stat().st_mtime_ns == stamp
    np.testing.assert_allclose(np.array(again(x)[0]), np.array(fn(x)[0]), rtol=1e-13)


@needs_compiler
def test_another_expression_or_flags_is_another_library_and_cached_only_builds_none(cache):
    compile_function(_function("centaurob_test_fn"))
    with cached_only():
        with pytest.raises(NotCompiled, match="centaurob_test_fn"):
            compile_function(_function("centaurob_test_fn", scale=2.0))
        with pytest.raises(NotCompiled):
            compile_function(_function("centaurob_test_fn"), flags=("-O1",))
    assert len(list(cache.glob("centaurob_test_fn_*.so"))) == 1
    compile_function(_function("centaurob_test_fn", scale=2.0))  # outside: built
    assert len(list(cache.glob("centaurob_test_fn_*.so"))) == 2


def test_compile_modes(monkeypatch):
    assert compile_mode(True) == "build" and compile_mode(False) == "off"
    for env, mode in (("1", "build"), ("0", "off"), ("cached", "cached"), ("", "cached")):
        monkeypatch.setenv("CENTAUROB_COMPILED", env)
        assert compile_mode() == mode
    monkeypatch.delenv("CENTAUROB_COMPILED")
    assert compile_mode() == "cached"
    monkeypatch.setenv("CENTAUROB_COMPILED", "yes")
    with pytest.raises(ValueError, match="CENTAUROB_COMPILED"):
        compile_mode()


@needs_compiler
def test_a_planner_without_the_compiled_functions_plans_on_the_vm_until_they_exist(model, cache, monkeypatch):
    """With an empty cache a 'cached' planner runs on the VM (nothing compiled: a missing
    library is found at once); it looks again only when a build has touched the stamp."""
    monkeypatch.setenv("CENTAUROB_COMPILED", "cached")
    t0 = time.perf_counter()
    assert compiled.cached_step_planner(model) is None
    assert time.perf_counter() - t0 < 30.0 and not list(cache.glob("*.so"))
    planner = Planner(model)
    assert planner.compile_mode == "cached" and not planner.compiled
    calls = []
    monkeypatch.setattr(api, "cached_step_planner", lambda m: calls.append(m))
    assert planner.refresh_compiled() is False and calls == []  # no build since: not even a look
    compiled.stamp_path().touch()
    planner._stamp_seen = compiled.stamp_time() - 1.0
    assert planner.refresh_compiled() is False and calls == [model]  # looked: still missing
    assert not planner.compiled
    assert planner.refresh_compiled() is False and calls == [model]  # the same stamp: no second look


def test_a_planner_switches_when_the_compiled_functions_load(model, monkeypatch):
    """The switch itself: the loaded planner replaces the VM one (kinematics and dynamics
    with it), not before the build has settled for ``settle_s``, and the VM's shared
    functions are released."""
    from types import SimpleNamespace

    from planner.optimization import planner as step_planner

    monkeypatch.setenv("CENTAUROB_COMPILED", "cached")
    monkeypatch.setattr(api, "cached_step_planner", lambda m: None)
    planner = Planner(model)
    assert not planner.compiled and step_planner.shared_key(model, False) in step_planner._SHARED
    loaded = SimpleNamespace(knots=SimpleNamespace(compiled=True), kin="compiled kin", idm="compiled idm", check=None)
    monkeypatch.setattr(api, "cached_step_planner", lambda m: loaded)
    monkeypatch.setattr(api, "stamp_time", lambda: time.time() - 5.0)  # a build finished 5 s ago
    assert planner.refresh_compiled(settle_s=20.0) is False and not planner.compiled
    assert planner.refresh_compiled(settle_s=2.0) is True
    assert planner.compiled and planner.steps is loaded and (planner.kin, planner.idm) == ("compiled kin", "compiled idm")
    # the new step planner is handed a dense check of its own model
    assert planner.check is loaded.check and (planner.check.kin, planner.check.idm) == ("compiled kin", "compiled idm")
    assert step_planner.shared_key(model, False) not in step_planner._SHARED
    assert planner.refresh_compiled() is False  # once


def test_compiled_true_without_a_compiler_plans_on_the_vm(model, monkeypatch):
    monkeypatch.setattr(api, "compiler_path", lambda: None)
    monkeypatch.setattr(api, "built_step_planner", lambda *a, **k: pytest.fail("no compiler: nothing to build"))
    planner = Planner(model, compiled=True)
    assert planner.compile_mode == "build" and not planner.compiled


def _events(path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if '"compile"' in line]


@pytest.mark.parametrize("code, state", [("print('done')", "finished"),
                                         ("import sys; print('no compiler'); sys.exit(3)", "failed")])
def test_background_compile_reports_how_it_ended(tmp_path, code, state):
    log = JsonLog(str(tmp_path / "log"))
    job = BackgroundCompile(None, log, command=[sys.executable, "-c", code])
    job.start()
    assert job.finished.wait(30.0)
    log.close()
    events = _events(tmp_path / "log")
    assert [e["state"] for e in events] == ["started", state]
    if state == "failed":
        assert events[-1]["returncode"] == 3 and events[-1]["output"] == ["no compiler"]


@needs_compiler
def test_stopping_the_service_stops_the_background_compile_and_its_compiler(tmp_path, monkeypatch):
    """The real ``centaurob compile --background`` on an empty cache, stopped while it compiles:
    logged as stopped, its whole process group gone, no half-built library left."""
    import os

    monkeypatch.setenv("CENTAUROB_CACHE", str(tmp_path / "cache"))
    log = JsonLog(str(tmp_path / "log"))
    job = BackgroundCompile(None, log)
    job.start()
    deadline = time.monotonic() + 60.0
    while not list((tmp_path / "cache").glob("tmp*")) and time.monotonic() < deadline:
        time.sleep(0.2)  # until it is compiling its first library
    assert job.proc.poll() is None, "the build ended before it was stopped"
    t0 = time.monotonic()
    job.stop()
    assert time.monotonic() - t0 < 10.0 and job.proc.poll() is not None
    log.close()
    assert [e["state"] for e in _events(tmp_path / "log")] == ["started", "stopped"]
    gone = False  # nothing of its group (the compiler) is left, once the signal has landed
    for _ in range(50):
        try:
            os.killpg(job.proc.pid, 0)
        except ProcessLookupError:
            gone = True
            break
        time.sleep(0.1)
    assert gone
    assert not list((tmp_path / "cache").glob("tmp*"))


def test_the_record_reuses_a_dense_check_only_on_identical_samples():
    """A one-segment timeline whose segment passed a check on exactly these samples: reused;
    other coordinates, a failed check, or two segments: checked again (None)."""
    from types import SimpleNamespace

    from planner.api import _earlier_check

    def samples(shift=0.0):
        t = np.linspace(0.0, 1.0, 5)
        return SimpleNamespace(t=t, coords=np.outer(t, np.ones(54)) + shift,
                               support=np.array(["both"] * 5), phase=np.zeros(5, int))

    ok = SimpleNamespace(ok=True)
    seg = SimpleNamespace(checked=(samples(), ok))
    assert _earlier_check(SimpleNamespace(segments=[seg]), samples()) is ok
    assert _earlier_check(SimpleNamespace(segments=[seg]), samples(1e-12)) is None
    assert _earlier_check(SimpleNamespace(segments=[seg, seg]), samples()) is None
    failed = SimpleNamespace(checked=(samples(), SimpleNamespace(ok=False)))
    assert _earlier_check(SimpleNamespace(segments=[failed]), samples()) is None
    assert _earlier_check(SimpleNamespace(segments=[SimpleNamespace(checked=None)]), samples()) is None


@needs_compiler
def test_the_service_builds_in_the_background_only_when_a_worker_is_on_the_vm(tmp_path, monkeypatch):
    """Workers on compiled functions: no build; one on the VM (cached mode): a build starts
    (stopped again here); a fake planner or CENTAUROB_COMPILED=0: none."""
    from service.config import ServiceConfig
    from service.server import PlannerService

    monkeypatch.setenv("CENTAUROB_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("CENTAUROB_COMPILED", "cached")

    def service(compiled: bool, **config) -> PlannerService:
        svc = PlannerService(ServiceConfig(log_file=str(tmp_path / "log"), **config))
        svc.state = "ok"
        for slot in svc.pool.slots:
            slot.ready, slot.info = True, {"compiled": compiled}
        return svc

    svc = service(True)
    svc._start_compile()
    assert svc._compile is None
    svc = service(False)
    svc._start_compile()
    try:
        assert svc._compile is not None and svc._compile.proc.poll() is None
    finally:
        svc._compile.stop()
    fake = service(False, planner_factory="service.testing:FakePlanner")
    fake._start_compile()
    assert fake._compile is None
    monkeypatch.setenv("CENTAUROB_COMPILED", "0")
    off = service(False)
    off._start_compile()
    assert off._compile is None
