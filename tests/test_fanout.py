"""Gait fan-out (issue 23): the windows of a gait (cut at the states the request fixes), the
service planning them on several workers and joining them (fake planner: mechanics), and the
real planner's joined plan against its sequential plan of the same gait."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest

from planner.model import load
from planner.requests import normalize_gait
from service.fanout import end_state, join_windows, plan_window, windows
from service.testing import ServiceProcess

FAKE = ("--planner", "service.testing:FakePlanner")


@pytest.fixture(scope="module")
def model():
    return load()


def _start(model, gait):
    from planner.trajectory.poses import state_from_request

    return state_from_request(normalize_gait(gait, model)["steps"][0]["start"]).c


def test_windows_are_cut_where_the_request_fixes_the_state(model):
    target = {"foot": 1, "pose": {"p": [0.1, -0.211, 0.07], "q": [0, 0, 0, 1]}}
    gait = normalize_gait({"steps": [{"kind": "straight", "length": 0.3}, {"kind": "side", "length": 0.2},
                                     {"kind": "walk", "distance": 0.8}, {"kind": "turn", "angle": 0.4},
                                     {"kind": "swing", "target": target}, {"kind": "straight", "length": 0.2},
                                     {"kind": "side", "length": 0.1}]}, model)
    parts = windows(gait, model)
    # the swing's end (its hip) is the optimizer's: every later step starts from a state known
    # only once the one before it is planned, and stays in the swing's window
    assert [(w.first, w.last) for w in parts] == [(0, 0), (1, 1), (2, 2), (3, 3), (4, 6)]
    assert parts[0].start is None
    c0 = _start(model, {"steps": [{"kind": "straight", "length": 0.3}]})
    d = parts[1].start - c0
    assert np.allclose(d[[0, 6, 12]], 0.3) and np.allclose(np.delete(d, [0, 6, 12]), 0.0, atol=1e-12)
    d = parts[2].start - parts[1].start  # after the side step: 0.2 m along y
    assert np.allclose(d[[1, 7, 13]], 0.2) and np.allclose(np.delete(d, [1, 7, 13]), 0.0, atol=1e-12)
    # a turn ends yawed by its angle, the feet turned about the hip
    d = parts[3].start - parts[2].start  # after the walk: 0.8 m along x
    assert np.allclose(d[[0, 6, 12]], 0.8) and np.allclose(np.delete(d, [0, 6, 12]), 0.0, atol=1e-12)
    end = end_state(gait["steps"][3], parts[3].start, model)
    assert end[5] - parts[3].start[5] == pytest.approx(0.4)
    assert np.hypot(*(end[6:8] - end[0:2])) == pytest.approx(np.hypot(*(parts[3].start[6:8] - parts[3].start[0:2])))
    assert parts[4].start[5] == pytest.approx(0.4)
    # a gait starting with rates: the stop comes first, its end is the planner's
    moving = normalize_gait({"start": {**normalize_gait({"steps": [{"kind": "stand", "target": {
        "hip": {"p": [0, 0, 1.07], "q": [0, 0, 0, 1]}}}]}, model)["steps"][0]["start"], "hip_v": [0.05, 0, 0, 0, 0, 0]},
        "steps": [{"kind": "straight", "length": 0.2}, {"kind": "straight", "length": 0.2}]}, model)
    assert [(w.first, w.last) for w in windows(moving, model)] == [(0, 1)]


def _log(svc, event):
    return [ln for ln in svc.log_lines() if ln.get("event") == event]


def test_a_gait_is_planned_on_both_workers_and_joined(tmp_path):
    """Fake planner, 2 workers: a 4-step gait of 0.6 s steps is planned as 4 windows on both
    workers (about half the sequential time), joined by one, answered once; an infeasible
    step is answered with its own index; ``--no-fanout`` plans the gait as one job."""
    svc = ServiceProcess(*FAKE, "--workers", "2", log=tmp_path / "svc.log")
    seq = ServiceProcess(*FAKE, "--workers", "2", "--no-fanout", log=tmp_path / "seq.log")
    try:
        svc.wait_until("ok", timeout=60)
        seq.wait_until("ok", timeout=60)
        steps = [{"kind": "side", "length": 0.1 + 0.01 * i, "duration": 0.6} for i in range(4)]
        with svc.client() as client:
            t = time.monotonic()
            plan = client.gait({"steps": steps, "id": "g1"}, timeout=30)
            wall = time.monotonic() - t
            assert plan["id"] == "g1" and plan["status"] == "ok"
            sent = plan["solver"]["windows"]
            assert [[seg["step"] for seg in w] for w in sent] == [[0], [1], [2], [3]]
            assert len({seg["pid"] for w in sent for seg in w}) == 2  # both workers planned
            assert sent[0][0]["start"] is None and len(sent[1][0]["start"]) == 18
            # (sequential: 2.4 s, in parallel about 1.2 s plus the join; 1.81 s was measured with
            # three other processes on the two cores, so the bound leaves room for a loaded machine)
            assert wall < 0.9 * 4 * 0.6, wall
            bad = [*steps[:2], {"kind": "straight", "length": 3.0}, steps[3]]
            from service.client import ServiceError

            with pytest.raises(ServiceError) as err:
                client.gait({"steps": bad, "id": "g2"}, timeout=30)
            assert err.value.code == "infeasible" and err.value.details["step"] == 2
        fan = _log(svc, "fanout")
        assert [ln["state"] for ln in fan] == ["joined", "failed"]
        assert fan[0]["windows"] == [[0, 0], [1, 1], [2, 2], [3, 3]]
        requests = _log(svc, "request")
        assert [(ln["id"], ln["status"]) for ln in requests] == [("g1", "ok"), ("g2", "infeasible")]
        with svc.client() as client:  # the admission was given back: nothing in flight
            health = client.health(timeout=5)
        assert health["in_flight"] == 0 and health["queued"] == 0 and health["status"] == "ok"
        with seq.client() as client:
            plan = client.gait({"steps": steps, "id": "g3"}, timeout=30)
        assert "windows" not in plan["solver"] and not _log(seq, "fanout")
    finally:
        svc.stop()
        seq.stop()


def test_the_joined_plan_is_the_sequential_plan(monkeypatch):
    """The real planner: a 3-step gait (straight, shift, stand) planned whole, one step after
    the other, and as three windows, each by a planner of its own (no warm start from the
    others, as in separate workers) from the state the request fixes, then joined and checked
    whole. The two plans agree to the solver's tolerance. (On the compiled functions when
    this machine's cache has them all: some 10 s; else on CasADi's VM, about 3x that.)"""
    from planner.api import Planner
    from service.wire import decode_windows, encode_windows

    monkeypatch.setenv("CENTAUROB_COMPILED", "cached")
    model = load()
    planner = Planner(model)
    gait = {"rate_hz": 100, "steps": [{"kind": "straight", "length": 0.15},
                                      {"kind": "shift", "target": {"hip": {"p": [0.17, 0.03, 1.06], "q": [0, 0, 0, 1]}}},
                                      {"kind": "stand", "target": {"hip": {"p": [0.15, 0.0, 1.04], "q": [0, 0, 0, 1]}}}]}
    g = normalize_gait(gait, model)
    parts = windows(g, model)
    assert [(w.first, w.last) for w in parts] == [(0, 0), (1, 1), (2, 2)]
    seq = planner.plan_gait(gait)
    planned = [plan_window(Planner(model), w.payload(g)) for w in parts]  # (own warm starts)
    blobs = [encode_windows(p) for p in planned]
    for window, blob in zip(planned, blobs):  # the wire format rebuilds every segment exactly
        for (i, segments), (j, rebuilt) in zip(window, decode_windows(blob)):
            assert i == j and len(segments) == len(rebuilt)
            for a, b in zip(segments, rebuilt):
                t = np.linspace(-0.1, a.duration + 0.1, 997)
                assert type(a) is type(b) and np.array_equal(a.coords(t), b.coords(t))
                assert [vars(p) for p in a.phases] == [vars(p) for p in b.phases]
    joined = join_windows(planner, {"gait": g, "windows": blobs})
    assert joined["checks"]["ok"] and joined["request"] == seq["request"]
    assert [p["name"] for p in joined["phases"]] == [p["name"] for p in seq["phases"]]
    assert [p["name"].split(".")[0] for p in joined["phases"]][::-1][0] == "step3"
    assert len(joined["t"]) == len(seq["t"]) and joined["t"][-1] == pytest.approx(seq["t"][-1], abs=1e-9)
    _close(seq, joined)


def _close(seq: dict, joined: dict) -> None:
    """Every numeric series of the two plans (lengths, rates, forces, poses) agrees to the
    solver's tolerance: 1e-3 relative to the series' range, and 1 mm / 1 N at most."""
    worst = []

    def walk(x, y, path):
        if isinstance(x, dict):
            for k in x:
                if k in ("solver", "request", "id", "checks", "support_polygon", "fri_local", "phases"):
                    continue
                walk(x[k], y[k], f"{path}.{k}")
        elif isinstance(x, list) and x and isinstance(x[0], (list, float, int)) and not isinstance(x[0], bool):
            a, b = np.asarray(x, float), np.asarray(y, float)
            assert a.shape == b.shape, path
            # (null entries, e.g. the margins of a foot in the air, must be null in both)
            assert np.array_equal(np.isnan(a), np.isnan(b)), path
            diff = np.where(np.isnan(a), 0.0, np.abs(a - b))
            scale = max(1.0, float(np.nanmax(a) - np.nanmin(a))) if np.isfinite(a).any() else 1.0
            worst.append((float(np.max(diff)) / scale if a.size else 0.0, path))
    walk(seq, joined, "plan")
    worst.sort(reverse=True)
    print("largest differences (relative to the range):", worst[:3])
    assert worst and worst[0][0] < 1e-3, worst[:5]
