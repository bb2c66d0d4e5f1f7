"""``centaurob gait`` and ``centaurob check`` end to end, and the problem-file loader.

The issue asks for ``problems/straight_walk.toml``: the suite plans the whole walk (four 0.7
m steps, about 40 s on the CasADi VM: each step after the first starts from the one before,
moved along). ``CENTAUROB_WALK_STEPS=N`` plans only its first N steps.
"""

from __future__ import annotations

import json
import os
import shutil
import struct
import subprocess
import sys
import tomllib
import zlib
from pathlib import Path

import numpy as np
import pytest

from planner.cli import main
from planner.profiles.problem import ProblemError, load_problem
from planner.profiles.writers import summary
from planner.requests import InvalidRequest, normalize_gait
from planner.model import load

ROOT = Path(__file__).resolve().parent.parent
WALK = ROOT / "problems" / "straight_walk.toml"
SOURCE_SPEED = 0.28  # m/s, source 7.5 (700 mm in 1 s of swing and 1.5 s of hip motion)


def _walk_problem(tmp: Path) -> Path:
    """straight_walk.toml (its first CENTAUROB_WALK_STEPS steps if set), with the model path
    made absolute (the copy lives elsewhere)."""
    text = WALK.read_text()
    head, *steps = text.split("[[steps]]")
    if os.environ.get("CENTAUROB_WALK_STEPS"):
        steps = steps[: int(os.environ["CENTAUROB_WALK_STEPS"])]
    model = tomllib.loads(text)["model"]
    head = head.replace(f'model = "{model}"', f'model = "{(WALK.parent / model).resolve()}"')
    out = tmp / "straight_walk.toml"
    out.write_text(head + "".join("[[steps]]" + s for s in steps))
    return out


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("walk")
    problem = _walk_problem(tmp)
    out = tmp / "out"
    code = main(["gait", str(problem), "--out", str(out)])
    steps = tomllib.loads(problem.read_text())["steps"]
    return {"code": code, "out": out, "problem": problem, "n_steps": len(steps),
            "lengths": [float(st["length"]) for st in steps]}


def _png_pixels(path: Path) -> tuple[int, int, np.ndarray]:
    """Width, height and decoded pixels (rows x bytes, filter bytes stripped) of a PNG."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path.name} is not a PNG"
    pos, idat, width, height, channels = 8, b"", 0, 0, 0
    while pos < len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + length]
        assert zlib.crc32(kind + body) == struct.unpack(">I", data[pos + 8 + length : pos + 12 + length])[0]
        if kind == b"IHDR":
            width, height, depth, color = struct.unpack(">IIBB", body[:10])
            assert depth == 8
            channels = {2: 3, 6: 4, 0: 1, 4: 2}[color]
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = np.frombuffer(zlib.decompress(idat), np.uint8).reshape(height, 1 + width * channels)
    return width, height, raw[:, 1:]


def test_gait_writes_every_file(walk):
    assert walk["code"] == 0
    out = walk["out"]
    for name in ("plan.json", "actuators.csv", "report.md", "fri.png", "lengths.png", "velocities.png",
                 "forces.png", "paths.png", "plan.html"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0, name
    assert f'"duration":{json.loads((out / "plan.json").read_text())["t"][-1]}' in (out / "plan.html").read_text()
    plan = json.loads((out / "plan.json").read_text())
    assert plan["schema"] == "centaurob.plan/1" and plan["status"] == "ok" and plan["checks"]["ok"]
    assert plan["id"] == "straight-walk"
    assert len(plan["request"]["steps"]) == walk["n_steps"]
    # the CSV: t, then length_cmd, velocity, force_friction per actuator
    lines = (out / "actuators.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header[:4] == ["t", "1A_length_cmd", "1A_velocity", "1A_force_friction"] and len(header) == 37
    assert len(lines) == 1 + len(plan["t"])
    row = np.array(lines[10].split(","), float)
    assert row[1] == pytest.approx(plan["actuators"]["length_cmd"][9][0], abs=1e-8)
    assert row[36] == pytest.approx(plan["actuators"]["force_friction"][9][11], abs=1e-5)
    report = (out / "report.md").read_text()
    for text in ("duration", "distance", "mean speed", "max force (with friction)", "solver iterations",
                 "velocity", "acceleration", "singularity indicator", "FRI in support polygon", "flare angle",
                 "hip acceleration"):
        assert text in report, text


def test_plots_are_valid_and_not_blank(walk):
    for name in ("fri.png", "lengths.png", "velocities.png", "forces.png", "paths.png"):
        width, height, pixels = _png_pixels(walk["out"] / name)
        assert width >= 400 and height >= 300, name
        # drawn: many distinct byte values and a good share of non-background pixels
        assert len(np.unique(pixels)) > 20, name
        assert np.mean(pixels < 250) > 0.02, name


def test_straight_walk_speed(walk):
    plan = json.loads((walk["out"] / "plan.json").read_text())
    s = summary(plan)
    print(f"straight walk (steps of {walk['lengths']} m): {s['distance_m']:.3f} m in {s['duration_s']:.2f} s, "
          f"mean speed {s['speed_m_s']:.3f} m/s (source: {SOURCE_SPEED} m/s with 0.7 m steps and faster actuators)")
    assert s["distance_m"] == pytest.approx(sum(walk["lengths"]), abs=1e-6)
    # of the order of the source's speed (this model's actuators are limited to 0.25 m/s)
    assert SOURCE_SPEED / 4 < s["speed_m_s"] < 2 * SOURCE_SPEED


def test_check_passes_and_catches_a_length_out_of_range(walk, tmp_path):
    plan_path = walk["out"] / "plan.json"
    assert main(["check", str(plan_path)]) == 0
    plan = json.loads(plan_path.read_text())
    k = len(plan["t"]) // 3
    plan["actuators"]["length"][k][8] = 1.3  # actuator 2C, beyond length_max = 1.28 m
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(plan))
    exe = shutil.which("centaurob", path=str(Path(sys.executable).parent)) or "centaurob"
    run = subprocess.run([exe, "check", str(bad)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 1, run.stdout + run.stderr
    t = plan["t"][k]
    assert f"actuators.length of 2C at t = {t:.3f} s: 1.3 m outside [0.86, 1.28] m" in run.stdout, run.stdout
    assert "recorded 1.3" in run.stdout  # also inconsistent with the platform poses
    print(run.stdout.strip().splitlines()[0])


def test_problem_errors_name_the_key(tmp_path):
    model = load()
    good = "[[steps]]\nkind = \"straight\"\nlength = 0.5\n"
    cases = {
        "speed = 1\n" + good: "speed",
        "rate_hz = 200\n": "steps",
        'model = "nowhere.toml"\n' + good: "model",
        "[[steps]]\nkind = \"straight\"\nid = \"a\"\nlength = 0.5\n": "steps[0].id",
        "steps = 3\n": "steps",
        "[start\n": "file",
    }
    for text, key in cases.items():
        p = tmp_path / "p.toml"
        p.write_text(text)
        with pytest.raises(ProblemError) as err:
            load_problem(p)
        assert err.value.details["key"] == key, (text, err.value)
    # step fields are checked by the request validation, with the same key names
    p = tmp_path / "p.toml"
    p.write_text(good + "[[steps]]\nkind = \"side\"\nlenght = 0.5\n")
    _, gait = load_problem(p)
    with pytest.raises(InvalidRequest) as err:
        normalize_gait(gait, model)
    assert err.value.details["field"] == "steps[1].lenght"
    # and the command line says so, exit code 2
    assert main(["gait", str(p), "--out", str(tmp_path / "o")]) == 2


def test_shipped_problems_load(tmp_path):
    model = load()
    files = sorted((ROOT / "problems").glob("*.toml"))
    names = {f.name for f in files}
    assert {"straight_walk.toml", "side_walk.toml", "turn_90.toml", "seed_hip_shift.toml"} <= names
    assert sum(n.startswith("seed_table67_") for n in names) == 4
    for f in files:
        model_path, gait = load_problem(f)
        assert model_path is not None and model_path.is_file()
        g = normalize_gait(gait, model)
        assert g["steps"], f.name


def _head(plan: dict, n: int) -> dict:
    """The plan's first ``n`` samples (every per-sample list cut; a shorter, still valid plan)."""
    m = len(plan["t"])

    def cut(obj):
        if isinstance(obj, dict):
            return {key: cut(value) for key, value in obj.items()}
        if isinstance(obj, list) and len(obj) == m:
            return obj[:n]
        return obj
    out = {key: (value if key in ("phases", "request") else cut(value)) for key, value in plan.items()}
    out["phases"] = [ph for ph in plan["phases"] if ph["t0"] < plan["t"][n - 1]]
    return out


def _edited(plan: dict, edit) -> dict:
    out = json.loads(json.dumps(plan))
    edit(out)
    return out


def test_check_trusts_nothing_in_the_file(walk):
    """Edits that keep every recorded profile within its bounds but do not belong to the
    recorded motion are violations; a motion that cannot be read is a format error."""
    from planner.kinematics.robot import RobotKinematics
    from planner.profiles.check import check_plan
    from planner.profiles.readback import PlanFormatError

    model = load()
    kin = RobotKinematics(model)
    plan = _head(json.loads((walk["out"] / "plan.json").read_text()), 160)  # (its first 0.8 s: a lift-off)
    assert check_plan(plan, model, kin=kin).ok
    k = 60

    def faster(p):  # the same poses and twists on a clock 3 % faster
        p["t"] = [0.97 * x for x in p["t"]]
        p["rate_hz"] /= 0.97

    def force(p):  # within force_max, not the force of the motion
        p["actuators"]["force"][k][0] += 50.0

    def fri(p):
        p["stability"]["fri"][k][0] += 0.01

    def passive(p):
        p["actuators"]["passive_rotation"][k][3] = float("nan")

    def status(p):
        p["status"] = "infeasible"

    def reversed_clock(p):
        p["t"][k], p["t"][k + 1] = p["t"][k + 1], p["t"][k]

    def phase_per_sample(p):  # phases that change nothing must not excuse a wrong force
        first = p["phases"][0]
        p["phases"] = [{**first, "name": f"p{i}", "t0": t, "t1": t} for i, t in enumerate(p["t"][: k + 5])] + p["phases"][1:]
        p["phases"].sort(key=lambda ph: ph["t0"])
        p["actuators"]["force"][k][0] += 50.0

    for edit, expected in ((faster, "platforms.hip: the position changes"), (force, "actuators.force of 1A"),
                           (fri, "stability.fri"), (passive, "actuators.passive_rotation of 1D"),
                           (status, "status is 'infeasible'"), (reversed_clock, f"t[{k + 1}]"),
                           (phase_per_sample, "actuators.force of 1A")):
        res = check_plan(_edited(plan, edit), model, kin=kin)
        assert not res.ok and any(expected in line for line in res.violations), (edit.__name__, res.violations[:3])

    def nan_hip(p):
        p["platforms"]["hip"]["p"][k][0] = float("nan")

    def zero_quaternion(p):
        p["platforms"]["foot1"]["q"][k] = [0.0, 0.0, 0.0, 0.0]

    def schema(p):
        p["schema"] = "centaurob.plan/2"

    def absurd_acceleration(p):  # finite, but no motion of this robot (the load split's QP would spin)
        p["platforms"]["hip"]["a"][k][0] = 1e300

    for edit, field in ((nan_hip, "platforms.hip.p"), (zero_quaternion, "platforms.foot1.q"), (schema, "schema"),
                        (absurd_acceleration, "platforms.hip.a")):
        with pytest.raises(PlanFormatError) as err:
            check_plan(_edited(plan, edit), model, kin=kin)
        assert err.value.field == field
    with pytest.raises(PlanFormatError):
        check_plan([plan], model, kin=kin)


def test_unreadable_inputs_and_outputs_are_clear_errors_before_any_planning(tmp_path, capsys):
    """Exit 2 with the file named, and no traceback: a problem or plan file that is not UTF-8
    or holds an integer Python will not read, a plan that is a JSON array, an output folder
    that is a file (found before the planning, which may take minutes)."""
    good = tmp_path / "good.toml"
    good.write_text('[[steps]]\nkind = "stand"\n[steps.target.hip]\np = [0.0, 0.0, 1.05]\nq = [0, 0, 0, 1]\n')
    afile = tmp_path / "afile"
    afile.write_text("")
    cases = [
        (["gait", str(good), "--out", str(afile)], "output folder"),
        (["gait", str(_write(tmp_path / "latin1.toml", b'# caf\xe9\n[[steps]]\nkind = "stop"\n')), "--out", str(tmp_path)],
         "not UTF-8"),
        (["gait", str(_write(tmp_path / "big.toml", b"rate_hz = " + b"9" * 5000 + b"\n")), "--out", str(tmp_path)],
         "4300 digits"),
        (["check", str(_write(tmp_path / "latin1.json", b'{"schema": "caf\xe9"}'))], "not UTF-8"),
        (["check", str(_write(tmp_path / "big.json", b'{"rate_hz": ' + b"9" * 5000 + b"}"))], "plan field"),
        (["check", str(_write(tmp_path / "list.json", b"[]"))], "expected a JSON object"),
    ]
    for argv, expected in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert expected in err and "Traceback" not in err, (argv, err)
    # an error found once the folder is made (a model file that does not load): the empty
    # folder goes again
    model_text = (Path(__file__).resolve().parents[1] / "models" / "centaurob.toml").read_text()
    broken = _write(tmp_path / "broken.toml", model_text.replace("mass = 23.586", "mass = -1.0", 1).encode())
    bad = _write(tmp_path / "bad_model.toml", f'model = "{broken}"\n[[steps]]\nkind = "stop"\n'.encode())
    assert main(["gait", str(bad), "--out", str(tmp_path / "new")]) == 2
    assert "mass" in capsys.readouterr().err and not (tmp_path / "new").exists()


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


def test_output_files_are_replaced_only_when_complete(tmp_path):
    """A plan that cannot be written (a NaN, which the record never holds) leaves the earlier
    plan.json as it was, and no temporary file behind."""
    from planner.profiles.writers import write_plan

    path = tmp_path / "plan.json"
    write_plan({"schema": "centaurob.plan/1", "t": [0.0, 0.005]}, path)
    before = path.read_text()
    with pytest.raises(ValueError):
        write_plan({"schema": "centaurob.plan/1", "t": [0.0, float("nan")]}, path)
    assert path.read_text() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]
    # permissions as open(path, "w") gives them, an earlier file's kept, a link's target written
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    path.chmod(0o640)
    write_plan({"schema": "centaurob.plan/1", "t": [0.0]}, path)
    assert path.stat().st_mode & 0o777 == 0o640
    link = tmp_path / "link.json"
    link.symlink_to(path)
    write_plan({"schema": "centaurob.plan/1", "t": [1.0]}, link)
    assert link.is_symlink() and json.loads(path.read_text())["t"] == [1.0]
