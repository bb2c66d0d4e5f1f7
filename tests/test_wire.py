"""The wire format of a fanned-out gait's windows (service/wire.py): every segment type it
carries is rebuilt bit for bit, what it does not carry is refused when encoded, and anything
malformed is refused when decoded, naming the field; it is JSON, never a pickle."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest

from planner.optimization.segment import OptimizedSegment
from planner.timing.jerk_law import CubicLaw
from planner.timing.timelaw import EndRampedLaw, HermiteLaw, PiecewiseLaw
from planner.trajectory.segments import PhaseSpan, RetimedSegment, SampledSegment
from service.wire import UnsupportedSegment, WireError, decode_windows, encode_windows


def _optimized(rng: np.random.Generator, n: int = 12) -> OptimizedSegment:
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.05, 0.2, n))])
    phases = [PhaseSpan("shift", "both", ["hip"], 0.0, times[n // 2]),
              PhaseSpan("swing", "foot2", ["hip", "foot1"], times[n // 2], times[-1])]
    solver = {"name": "ipopt", "status": "Solve_Succeeded", "iterations": 31, "solve_time_s": 0.5,
              "objective": 1.25}
    return OptimizedSegment(times, rng.normal(size=(n + 1, 54)), rng.normal(size=(n, 18)), phases, solver)


def _laws(duration: float) -> list:
    t = np.array([0.0, 0.4, 1.1, 1.5])
    s = duration * np.array([0.0, 0.2, 0.8, 1.0])
    sd = np.array([0.0, 0.9, 0.7, 0.0])
    piecewise = PiecewiseLaw(t, s, sd, np.diff(sd) / np.diff(t))
    hermite = HermiteLaw(t, s, sd, np.array([0.0, 0.3, -0.4, 0.0]))
    cubic = CubicLaw(t, s, sd, np.array([0.0, 0.3, -0.4, 0.0]), np.array([1.0, -2.0, 3.0]))
    return [piecewise, hermite, cubic, EndRampedLaw(hermite, 0.1)]


def test_every_carried_segment_is_rebuilt_exactly():
    rng = np.random.default_rng(3)
    path = _optimized(rng)
    segments = [path, *[RetimedSegment(path, law) for law in _laws(path.duration)],
                RetimedSegment(path, EndRampedLaw(_laws(path.duration)[0], 0.2), solver={"name": "toppra"})]
    windows = [(0, segments[:3]), (4, segments[3:]), (5, [{"step": 5, "pid": 7}])]
    blob = encode_windows(windows)
    json.loads(blob)  # plain JSON
    rebuilt = decode_windows(blob)
    assert [i for i, _ in rebuilt] == [0, 4, 5] and rebuilt[2][1] == [{"step": 5, "pid": 7}]
    for (_, a_list), (_, b_list) in zip(windows[:2], rebuilt[:2]):
        for a, b in zip(a_list, b_list):
            t = np.linspace(-0.2, a.duration + 0.2, 1501)
            assert type(a) is type(b) and a.duration == b.duration
            assert np.array_equal(a.coords(t), b.coords(t))  # bit for bit
            assert [vars(p) for p in a.phases] == [vars(p) for p in b.phases] and a.solver == b.solver
    assert encode_windows(rebuilt) == blob


def test_what_it_does_not_carry_is_refused_when_encoded():
    fn = SampledSegment(lambda t: np.zeros((len(t), 54)), 1.0, [PhaseSpan("stop", "both", ["hip"], 0.0, 1.0)], {})
    with pytest.raises(UnsupportedSegment, match="SampledSegment"):
        encode_windows([(0, [fn])])
    path = _optimized(np.random.default_rng(0))

    class OtherLaw(PiecewiseLaw):
        pass

    law = _laws(path.duration)[0]
    with pytest.raises(UnsupportedSegment, match="OtherLaw"):
        encode_windows([(0, [RetimedSegment(path, OtherLaw(law.t, law.s, law.sd, law.sdd))])])
    with pytest.raises(UnsupportedSegment):
        encode_windows([(0, [{"not json": object()}])])


def _mutated(blob: bytes, edit) -> bytes:
    body = json.loads(blob)
    edit(body)
    return json.dumps(body).encode()


def test_malformed_windows_are_refused_naming_the_field():
    rng = np.random.default_rng(1)
    path = _optimized(rng)
    blob = encode_windows([(2, [path, RetimedSegment(path, _laws(path.duration)[3])])])
    seg = "windows[0][1][0]"

    def x_of(body):
        return body["windows"][0][1][0]["x"]

    cases = [
        (b"\x80not json", "windows"),
        (b"[1, 2]", "windows"),
        (_mutated(blob, lambda b: b.update(format="centaurob.windows/0")), "format"),
        (_mutated(blob, lambda b: b["windows"][0].__setitem__(0, "2")), "windows[0]"),
        (_mutated(blob, lambda b: b["windows"][0][1][0].update(type="pickle")), f"{seg}.type"),
        (_mutated(blob, lambda b: x_of(b).update(shape=[13, 53])), f"{seg}.x.f8"),
        (_mutated(blob, lambda b: x_of(b).update(shape=[13])), f"{seg}.x.shape"),
        (_mutated(blob, lambda b: x_of(b).update(f8="@@@")), f"{seg}.x.f8"),
        (_mutated(blob, lambda b: b["windows"][0][1][0].pop("jerk")), seg),
        (_mutated(blob, lambda b: b["windows"][0][1][0]["phases"][0].update(support="air")),
         f"{seg}.phases[0].support"),
        (_mutated(blob, lambda b: b["windows"][0][1][1]["law"].update(ramp_s=-1)), "windows[0][1][1].law.ramp_s"),
        (_mutated(blob, lambda b: b["windows"][0][1][1]["law"]["law"].update(type="spline")),
         "windows[0][1][1].law.law.type"),
    ]
    nan = np.frombuffer(base64.b64decode(json.loads(blob)["windows"][0][1][0]["times"]["f8"]), "<f8").copy()
    nan[3] = np.nan
    cases.append((_mutated(blob, lambda b: b["windows"][0][1][0]["times"].update(
        f8=base64.b64encode(nan.tobytes()).decode())), f"{seg}.times"))
    wrong = x_of(json.loads(blob))  # a state array of the wrong size for its knots
    short = np.frombuffer(base64.b64decode(wrong["f8"]), "<f8")[:54 * 12]
    cases.append((_mutated(blob, lambda b: x_of(b).update(shape=[12, 54], f8=base64.b64encode(short.tobytes())
                                                          .decode())), f"{seg}.x"))
    for raw, field in cases:
        with pytest.raises(WireError) as err:
            decode_windows(raw)
        assert err.value.field == field, (field, str(err.value))
