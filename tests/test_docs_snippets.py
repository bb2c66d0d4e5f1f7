"""Every Python snippet of the README and docs/ runs as printed (issue 20): the snippets of one
file in order, in one namespace, as a reader would paste them. A snippet that talks to the
service gets a service (the fake planner) on a free port in place of the default endpoint."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FILES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


def snippets(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)


def test_the_docs_have_python_snippets():
    assert sum(len(snippets(p)) for p in FILES) >= 4


@pytest.mark.parametrize("path", [p for p in FILES if snippets(p)], ids=lambda p: p.name)
def test_every_snippet_runs(path, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    blocks = snippets(path)
    service = None
    try:
        if any(DEFAULT_ENDPOINT in b for b in blocks):
            from service.testing import ServiceProcess

            service = ServiceProcess("--planner", "service.testing:EchoPlanner", prefix="centaurob/planner",
                                     log=tmp_path / "service.log")
            service.wait_until("ok", timeout=60)
            blocks = [b.replace(DEFAULT_ENDPOINT, service.endpoint) for b in blocks]
        namespace: dict = {"__name__": "__snippet__"}
        for i, block in enumerate(blocks):
            exec(compile(block, f"{path.name} snippet {i + 1}", "exec"), namespace)
    finally:
        if service is not None:
            service.stop()
