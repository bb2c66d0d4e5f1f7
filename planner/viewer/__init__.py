"""``plan.html``: a plan replayed in 3-D in any browser, offline (``centaurob view``).

- :mod:`planner.viewer.scene`: the bodies, their motion and colours as meshcat commands;
- :mod:`planner.viewer.threejs`: three.js object JSON (shapes, materials, lines);
- :mod:`planner.viewer.page`: the self-contained HTML page around meshcat's viewer bundle;
- :mod:`planner.viewer.cli`: ``centaurob view PLAN.json --out plan.html``.

The rendering is three.js's, inside meshcat's viewer (the ``view`` extra); this package only
describes the scene.
"""

from __future__ import annotations

from pathlib import Path

from planner.kinematics.robot import RobotKinematics
from planner.model import RobotModel

__all__ = ["write_view", "VIEW_FILE"]

#: the file name the command line writes beside the plots
VIEW_FILE = "plan.html"


def write_view(plan: dict, model: RobotModel, path: str | Path, *, kin: RobotKinematics | None = None,
               fps: float = 50.0, title: str | None = None) -> Path:
    """Write the replay of ``plan`` to ``path`` (replaced only once complete); returns it.

    Parameters
    ----------
    plan, model, kin, fps
        As for :func:`planner.viewer.scene.build_scene`.
    path
        The ``.html`` file.
    title
        The page's title (default: the plan's id).

    Raises
    ------
    planner.profiles.extras.MissingExtra
        meshcat is not installed (the ``view`` extra).
    planner.profiles.readback.PlanFormatError
        The plan lacks what the replay needs.
    """
    from planner.profiles.writers import replacing_file
    from planner.viewer.page import render_page, viewer_bundle
    from planner.viewer.scene import build_scene

    viewer_bundle()  # (a missing extra is told before the scene is computed)
    scene = build_scene(plan, model, kin=kin, fps=fps)
    text = render_page(scene, title or f"CENTAUROB plan {plan.get('id') or ''}".strip())
    path = Path(path)
    with replacing_file(path) as fh:
        fh.write(text)
    return path
