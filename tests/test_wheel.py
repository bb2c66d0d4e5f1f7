"""The package as a user installs it: a wheel that carries the model and the problems.

The wheel is built from a copy of the source (``pip wheel --no-build-isolation --no-index``:
offline, with the build backend of the test's own environment) and installed, without its
dependencies, into a fresh virtual environment. The dependencies come from the test's own
environment: a ``.pth`` file lists its site-packages folders (only those: not the checkout,
and not its editable-install finder, so whatever the wheel lacks cannot be found). Every
command then runs from a temporary folder. Also here: the problem lookup by name, and that
every module imports only what ``pyproject.toml`` declares.
"""

from __future__ import annotations

import ast
import functools
import importlib.metadata
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
import zipfile
from pathlib import Path

import pytest

from planner._data import DATA_FOLDERS, data_dir
from planner.profiles.problem import ProblemError, load_problem, resolve_problem, shipped_problems

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
#: what the build reads (the sdist's content: MANIFEST.in)
SOURCES = ("planner", "service", "models", "problems", "pyproject.toml", "setup.py", "MANIFEST.in", "README.md")


def _requirement_name(req: str) -> str:
    return re.split(r"[\s<>=!~;\[]", req, maxsplit=1)[0].lower().replace("_", "-")


# ------------------------------------------------------------------------------- in the checkout
def test_checkout_finds_its_data_folders():
    for kind in DATA_FOLDERS:
        assert data_dir(kind) == ROOT / kind
    from planner.model import default_model_path

    assert default_model_path() == ROOT / "models" / "centaurob.toml"


def test_problems_by_name(tmp_path, monkeypatch):
    names = shipped_problems()
    assert names == sorted(p.stem for p in (ROOT / "problems").glob("*.toml")) and "straight_walk" in names
    monkeypatch.chdir(tmp_path)  # (found wherever the command runs)
    assert resolve_problem("straight_walk") == ROOT / "problems" / "straight_walk.toml"
    assert resolve_problem("side_walk.toml") == ROOT / "problems" / "side_walk.toml"
    model_path, gait = load_problem("turn_90")
    assert model_path == ROOT / "models" / "centaurob.toml" and gait["steps"]
    (tmp_path / "straight_walk").write_text('[[steps]]\nkind = "stop"\n')  # a file of that name wins
    assert resolve_problem("straight_walk") == Path("straight_walk")
    with pytest.raises(ProblemError) as err:
        resolve_problem("no_such_walk")
    assert err.value.details["key"] == "file" and "straight_walk" in str(err.value)
    with pytest.raises(ProblemError):
        resolve_problem("elsewhere/straight_walk.toml")  # a path is a path, not a name


def _imports(path: Path) -> list[tuple[str, bool]]:
    """(top-level module, imported at module level) of every absolute import in a file,
    except those under ``if TYPE_CHECKING:``."""
    out: list[tuple[str, bool]] = []

    def visit(node: ast.AST, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue
            if isinstance(child, ast.Import):
                out.extend((alias.name.split(".")[0], not in_function) for alias in child.names)
            elif isinstance(child, ast.ImportFrom) and child.level == 0 and child.module:
                out.append((child.module.split(".")[0], not in_function))
            visit(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)))

    visit(ast.parse(path.read_text(encoding="utf-8")), False)
    return out


@functools.cache
def _top_level_names() -> dict[str, list[str]]:
    return importlib.metadata.packages_distributions()


@functools.cache
def _distribution_of(module: str) -> str | None:
    """The distribution that installs a top-level module."""
    names = _top_level_names().get(module)
    if names:
        return _requirement_name(names[0])
    # not in the distributions' top-level lists (cmeel wheels such as pin keep their modules in a
    # prefix, compiled modules are listed by file): the one whose files hold the module's
    spec = importlib.util.find_spec(module)
    if spec is None:
        return None
    origin = spec.origin
    if spec.submodule_search_locations:
        origin = os.path.join(list(spec.submodule_search_locations)[0], "__init__.py")
    origin = Path(origin).as_posix() if origin else ""
    for dist in importlib.metadata.distributions():
        if any(origin.endswith("/" + f.as_posix()) for f in dist.files or []):
            return _requirement_name(dist.metadata["Name"])
    return None


def test_modules_import_only_what_pyproject_declares():
    core = {_requirement_name(r) for r in PYPROJECT["project"]["dependencies"]}
    extras = {_requirement_name(r) for name, reqs in PYPROJECT["project"]["optional-dependencies"].items()
              if name != "dev" for r in reqs}
    problems = []
    for path in sorted([*ROOT.glob("planner/**/*.py"), *ROOT.glob("service/**/*.py")]):
        for module, top_level in _imports(path):
            if module in sys.stdlib_module_names or module in ("planner", "service"):
                continue
            dist = _distribution_of(module)
            where = f"{path.relative_to(ROOT)}: import {module}"
            if dist is None:
                problems.append(f"{where}: no installed distribution provides it")
            elif dist not in core and dist not in extras:
                problems.append(f"{where}: {dist} is not declared in pyproject.toml")
            elif dist not in core and top_level:
                problems.append(f"{where}: {dist} is an optional extra, imported at module level")
    assert problems == []


# ----------------------------------------------------------------------------------- the wheel
@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in SOURCES:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=ignore)
        else:
            shutil.copy2(ROOT / name, src / name)
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
                    "--quiet", "-w", str(tmp / "dist"), str(src)], check=True, capture_output=True, timeout=300)
    (whl,) = (tmp / "dist").glob("centaurob_planner-*.whl")
    return whl


def test_wheel_holds_the_packages_and_every_data_file(wheel):
    with zipfile.ZipFile(wheel) as z:
        names = z.namelist()
        top = {n.split("/")[0] for n in names}
        (info,) = [t for t in top if t.endswith(".dist-info")]
        # nothing is installed but the two packages (their names are generic: README, "Installing")
        assert top == {"planner", "service", info}
        for kind in DATA_FOLDERS:
            shipped = sorted(p for p in (ROOT / kind).rglob("*") if p.is_file() and "__pycache__" not in p.parts)
            assert shipped
            for p in shipped:
                inside = f"planner/_data/{kind}/{p.relative_to(ROOT / kind).as_posix()}"
                assert z.read(inside) == p.read_bytes(), inside
        assert not [n for n in names if n.startswith(("tests/", "benchmarks/", "models/", "problems/"))]
        metadata = z.read(f"{info}/METADATA").decode()
        assert "Provides-Extra: view" in metadata and "Provides-Extra: plots" in metadata
        assert "centaurob = planner.cli:main" in z.read(f"{info}/entry_points.txt").decode()


@pytest.fixture(scope="module")
def installed(wheel, tmp_path_factory) -> dict:
    venv = tmp_path_factory.mktemp("venv") / "env"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True, timeout=120)
    python = venv / "bin" / "python"
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "--no-index", "--no-deps",
                    "--quiet", str(wheel)], check=True, capture_output=True, timeout=300)
    site = subprocess.run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                          check=True, capture_output=True, text=True).stdout.strip()
    # the dependencies of this environment, and nothing of the checkout
    deps = [p for p in sys.path if p.startswith(sys.prefix) and "site-packages" in p]
    assert deps and not any(p == str(ROOT) or p.startswith(str(ROOT / "planner")) for p in deps)
    Path(site, "_centaurob_test_deps.pth").write_text("\n".join(deps) + "\n")
    cwd = tmp_path_factory.mktemp("elsewhere")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "PYTHONSTARTUP")}
    env["CENTAUROB_COMPILED"] = "0"
    return {"venv": venv, "python": python, "bin": venv / "bin", "cwd": cwd, "env": env}


def _run(installed: dict, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([str(installed["bin"] / "centaurob"), *args], cwd=installed["cwd"], env=installed["env"],
                          capture_output=True, text=True, timeout=timeout)


def test_installed_package_is_the_wheel(installed):
    code = ("import importlib.util, sys, planner, service\n"
            "from planner._data import data_dir\n"
            "from planner.model import default_model_path\n"
            "print(planner.__file__); print(service.__file__); print(data_dir('problems')); print(default_model_path())\n"
            "print(any('Editable' in type(f).__name__ for f in sys.meta_path))\n")
    out = subprocess.run([str(installed["python"]), "-c", code], cwd=installed["cwd"], env=installed["env"],
                         capture_output=True, text=True, check=True).stdout.split("\n")
    venv = str(installed["venv"])
    for line in out[:4]:
        assert line.startswith(venv) and not line.startswith(str(ROOT)), line
    assert out[3].endswith("planner/_data/models/centaurob.toml")
    assert out[4] == "False"


def test_installed_commands_from_another_folder(installed):
    run = _run(installed, "kinematics")
    assert run.returncode == 0, run.stderr
    assert "Nominal stance" in run.stdout
    t0 = time.monotonic()
    # a shipped problem, by name (no plots: seconds of matplotlib that say nothing of the wheel)
    run = _run(installed, "gait", "seed_hip_shift", "--out", "out", "--no-plots")
    assert run.returncode == 0, run.stderr
    out = installed["cwd"] / "out"
    for name in ("plan.json", "actuators.csv", "report.md", "plan.html"):
        assert (out / name).stat().st_size > 1000, name
    assert "dense check passed" in run.stdout and time.monotonic() - t0 < 240
    run = _run(installed, "check", "out/plan.json")
    assert run.returncode == 0 and "every limit holds" in run.stdout, run.stdout + run.stderr
    run = _run(installed, "analyze", "ellipsoids", "--out", "analysis", "--no-plots", "--step-mm", "150",
               "--angle-step-deg", "45", "--tilt-step-deg", "30", "--no-progress")  # (a coarse grid: seconds)
    assert run.returncode == 0, run.stderr
    assert (installed["cwd"] / "analysis" / "ellipsoids_translational.csv").exists()


def test_installed_service_and_client(installed):
    from service.testing import free_port

    port = free_port()
    endpoint, prefix = f"tcp/127.0.0.1:{port}", "test/wheel/planner"
    serve = subprocess.Popen([str(installed["bin"] / "centaurob"), "serve", "--planner", "service.testing:EchoPlanner",
                              "--listen", endpoint, "--prefix", prefix, "--no-compile"],
                             cwd=installed["cwd"], env=installed["env"], stdin=subprocess.DEVNULL,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        client = ("--connect", endpoint, "--prefix", prefix)
        deadline = time.monotonic() + 60
        while True:
            run = _run(installed, "request", "health", *client, "--timeout", "2")
            if run.returncode == 0 and '"ok"' in run.stdout:
                break
            assert serve.poll() is None, "the service exited"
            assert time.monotonic() < deadline, run.stdout + run.stderr
            time.sleep(0.3)
        run = _run(installed, "request", "step", "--kind", "straight", "--length", "0.3", "--id", "w1", *client,
                   "--timeout", "10")
        assert run.returncode == 0 and "plan w1" in run.stdout, run.stdout + run.stderr
        run = _run(installed, "request", "step", "--kind", "straight", "--length", "9", *client, "--timeout", "10")
        assert run.returncode == 1 and "invalid_request" in run.stderr, run.stdout + run.stderr  # an error reply
    finally:
        serve.terminate()
        serve.wait(30)
