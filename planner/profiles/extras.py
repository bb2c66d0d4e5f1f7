"""Optional features and the extra that brings each (``pip install 'centaurob-planner[EXTRA]'``).

The planner itself needs only the package's dependencies. PNG plots need matplotlib (extra
``plots``), ``plan.html`` needs meshcat's viewer bundle (extra ``view``). Without them the
command line writes everything else and says which extra to install.
"""

from __future__ import annotations

from planner.errors import ErrorCode, PlannerError

__all__ = ["MissingExtra", "DISTRIBUTION"]

#: the name to install the package by
DISTRIBUTION = "centaurob-planner"


class MissingExtra(PlannerError):
    """An optional feature whose package is not installed; names the extra that brings it.

    Parameters
    ----------
    feature
        What cannot be made (e.g. ``"plots"``).
    package
        The missing package (e.g. ``"matplotlib"``).
    extra
        The extra of this distribution that installs it (e.g. ``"plots"``).
    """

    code = ErrorCode.INVALID_REQUEST

    def __init__(self, feature: str, package: str, extra: str) -> None:
        super().__init__(f"{feature}: {package} is not installed (pip install '{DISTRIBUTION}[{extra}]')",
                         feature=feature, package=package, extra=extra)
        self.feature = feature
        self.package = package
        self.extra = extra
