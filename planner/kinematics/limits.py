"""Workspace limits of a leg (Ch. 5.2): exact checks with margins, and smooth forms.

Limits, per the model file:

- actuator length in ``[length_min, length_max]`` (5.2.3);
- Cardan joint range ``|alpha| + |beta| <= cardan_sum_max`` (5.5) and, for limbs A and F, the
  fitted motor-collision boundary (5.1), evaluated at ``s * alpha`` with the leg's
  ``cardan_af_alpha_sign`` s for (A, F);
- each shaft of a DCJ inside at least one section of Table 5.1 (|gamma_x| axis 3, |gamma_z|
  axis 2, |gamma_y| axis 1), and the flare angle between the two limbs of a DCJ
  ``>= flare_min`` (5.2.3);
- the screw singularity indicator ``I_s > 0`` (5.4.1), or a planner margin, measured as
  :func:`singularity_distance` (the sign kept through the pole where the planes are parallel).

:func:`margins` gives the signed margin of every limit (positive inside, radians or metres),
:func:`check` every violation with its limb, quantity, value and bound, and
:func:`smooth_limits` conservative smooth inequalities ``g <= 0`` on the same quantities for
the optimizer (linear in the joint angles where the exact limit is piecewise).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from planner.model import DCJ_NAMES, RobotModel
from planner.kinematics.robot import ACTUATOR_NAMES

__all__ = [
    "Violation",
    "margins",
    "check",
    "smooth_limits",
    "singularity_distance",
    "SINGULARITY_POLE_EPS",
    "cardan_af_upper",
    "dcj_boxes",
    "DCJ_LABELS",
    "AF_LABELS",
]

#: Labels of the six DCJs in the order of the ``flare``/``dcj_*`` arrays.
DCJ_LABELS: tuple[str, ...] = tuple(f"{i}{k}" for i in (1, 2) for k in DCJ_NAMES)
#: Limbs with the motor-collision curve (5.1), in the order of the ``cardan_af`` margins.
AF_LABELS: tuple[str, ...] = ("1A", "1F", "2A", "2F")
_AF_INDEX = (0, 5, 6, 11)

# (5.1), in degrees: beta <= 40 - 0.45 alpha on (-30.96, 35], beta <= -alpha^2/19 + 3.516
# alpha - 36.23 on (35, 61.32], nothing reachable beyond 61.32; below -30.96 only the sum
# bound (which (5.1) repeats) applies.
_AF_A1, _AF_A2, _AF_A3 = -30.96, 35.0, 61.32


def _af_quadratic(a_deg):
    return -(a_deg**2) / 19.0 + 3.516 * a_deg - 36.23


def cardan_af_upper(alpha: np.ndarray) -> np.ndarray:
    """Upper bound on beta from (5.1) [rad] at ``alpha`` [rad]; ``+inf`` where only the sum
    bound applies and ``-inf`` beyond the reachable alpha range."""
    a = np.degrees(np.asarray(alpha, float))
    out = np.full(a.shape, np.inf)
    mid = (a > _AF_A1) & (a <= _AF_A2)
    out[mid] = 40.0 - 0.45 * a[mid]
    hi = (a > _AF_A2) & (a <= _AF_A3)
    out[hi] = _af_quadratic(a[hi])
    out[a > _AF_A3] = -np.inf
    return np.radians(out)


@dataclass(frozen=True)
class Violation:
    """One limit violated at one sample.

    Attributes
    ----------
    sample
        Index of the state in the batch.
    limb
        Actuator (``"1A"``), DCJ (``"2FA"``) or leg (``"leg1"``) concerned.
    quantity
        ``length``, ``cardan_sum``, ``cardan_af_curve``, ``dcj_section``, ``flare`` or
        ``singularity_indicator``.
    value
        The measured quantity [m or rad; for ``dcj_section`` the distance outside the
        nearest section, rad].
    bound
        The bound it violates (same unit).
    """

    sample: int
    limb: str
    quantity: str
    value: float
    bound: float

    def __str__(self) -> str:
        unit = "m" if self.quantity in ("length", "singularity_indicator") else "rad"
        if unit == "rad":
            return (f"sample {self.sample}: {self.limb} {self.quantity} = "
                    f"{math.degrees(self.value):.3f} deg violates bound {math.degrees(self.bound):.3f} deg")
        return (f"sample {self.sample}: {self.limb} {self.quantity} = {self.value:.6f} m "
                f"violates bound {self.bound:.6f} m")


def _dcj_section_margin(model: RobotModel, gx: np.ndarray, gz: np.ndarray, gy: np.ndarray) -> np.ndarray:
    """Signed margin (rad) of |gamma| triples to the union of Table 5.1 sections.

    The largest per-section margin: exact in sign (negative iff outside every section) and a
    lower bound of the distance to the union's boundary where two sections touch.
    """
    sec = model.limits.dcj_sections  # (k, 6): ax3 lo hi, ax2 lo hi, ax1 lo hi
    best = np.full(np.shape(gx), -np.inf)
    for row in sec:
        terms = []
        for angle, lo, hi in ((gx, row[0], row[1]), (gz, row[2], row[3]), (gy, row[4], row[5])):
            terms.append(hi - np.abs(angle))
            if lo > 0.0:  # a zero lower bound of an |angle| range is no limit
                terms.append(np.abs(angle) - lo)
        best = np.maximum(best, functools.reduce(np.minimum, terms))  # no stacked copy
    return best


def margins(
    model: RobotModel, positions: dict[str, np.ndarray], singularity_min: float = 0.0
) -> dict[str, np.ndarray]:
    """Signed margin of every limit, positive inside.

    Parameters
    ----------
    model
        Robot description.
    positions
        Output of :meth:`planner.kinematics.robot.RobotKinematics.positions` (N samples).
    singularity_min
        Bound on I_s [m] (0 is the physical singularity; the planner uses
        ``limits.singularity_min``).

    Returns
    -------
    dict
        ``length_min``, ``length_max`` (N, 12) [m]; ``cardan_sum`` (N, 12) [rad];
        ``cardan_af_curve`` (N, 4) for 1A, 1F, 2A, 2F [rad] (+inf where the curve does not
        bound); ``dcj_section`` (N, 12) per shaft [rad]; ``flare`` (N, 6) [rad];
        ``singularity_indicator`` (N, 2) [m].
    """
    lim = model.limits
    act = model.actuator
    length = positions["length"]
    alpha, beta = positions["cardan_alpha"], positions["cardan_beta"]
    out = {
        "length_min": length - act.length_min,
        "length_max": act.length_max - length,
        "cardan_sum": lim.cardan_sum_max - (np.abs(alpha) + np.abs(beta)),
    }
    if lim.cardan_af_curve:
        signs = np.concatenate([leg.cardan_af_alpha_sign for leg in model.legs])
        a = alpha[:, _AF_INDEX] * signs
        b = beta[:, _AF_INDEX]
        upper = cardan_af_upper(a)
        m = upper - b
        beyond = np.isneginf(upper)
        m[beyond] = np.radians(_AF_A3) - a[beyond]
        out["cardan_af_curve"] = m
    dcj_of_limb = np.array([2, 0, 0, 1, 1, 2, 5, 3, 3, 4, 4, 5])
    out["dcj_section"] = _dcj_section_margin(
        model,
        positions["shaft_gamma_x"],
        positions["dcj_gamma_z"][:, dcj_of_limb],
        positions["dcj_gamma_y"][:, dcj_of_limb],
    )
    out["flare"] = positions["flare"] - lim.flare_min
    out["singularity_indicator"] = singularity_distance(positions) - singularity_min
    return out


def check(
    model: RobotModel,
    positions: dict[str, np.ndarray],
    singularity_min: float = 0.0,
    length_margin: float = 0.0,
    first: int | None = None,
) -> list[Violation]:
    """Every limit violation of a batch of states.

    Parameters
    ----------
    model
        Robot description.
    positions
        Output of :meth:`RobotKinematics.positions`.
    singularity_min
        Bound on I_s [m].
    length_margin
        Keep lengths this far inside their range [m] (0 for the physical limit).
    first
        Report at most the ``first`` violations (the earliest samples) of each bound; None for
        all of them (a badly failing batch may hold hundreds of thousands).

    Returns
    -------
    list of Violation
        Empty when every limit holds at every sample.
    """
    mg = margins(model, positions, singularity_min)
    act = model.actuator
    lim = model.limits
    found: list[Violation] = []

    def add(key: str, labels, values, bounds, offset: float = 0.0) -> None:
        bad = np.argwhere(mg[key] < -offset) if key in mg else []
        for s, c in bad[:first]:
            found.append(Violation(int(s), labels[c], _QUANTITY[key], float(values[s, c]),
                                   float(bounds if np.isscalar(bounds) else bounds[s, c])))

    length = positions["length"]
    add("length_min", ACTUATOR_NAMES, length, act.length_min + length_margin, -length_margin)
    add("length_max", ACTUATOR_NAMES, length, act.length_max - length_margin, -length_margin)
    alpha, beta = positions["cardan_alpha"], positions["cardan_beta"]
    add("cardan_sum", ACTUATOR_NAMES, np.abs(alpha) + np.abs(beta), lim.cardan_sum_max)
    if "cardan_af_curve" in mg:
        signs = np.concatenate([leg.cardan_af_alpha_sign for leg in model.legs])
        upper = cardan_af_upper(alpha[:, _AF_INDEX] * signs)
        add("cardan_af_curve", AF_LABELS, beta[:, _AF_INDEX], upper)
    add("dcj_section", ACTUATOR_NAMES, -mg["dcj_section"], 0.0)
    add("flare", DCJ_LABELS, positions["flare"], lim.flare_min)
    add("singularity_indicator", ("leg1", "leg2"), singularity_distance(positions), singularity_min)
    found.sort(key=lambda v: (v.sample, v.quantity, v.limb))
    return found


_QUANTITY = {
    "length_min": "length",
    "length_max": "length",
    "cardan_sum": "cardan_sum",
    "cardan_af_curve": "cardan_af_curve",
    "dcj_section": "dcj_section",
    "flare": "flare",
    "singularity_indicator": "singularity_indicator",
}


def dcj_boxes(model: RobotModel) -> list[np.ndarray]:
    """Boxes ``(|gamma_x|, |gamma_z|, |gamma_y|)`` upper bounds [rad] that lie inside the union
    of the Table 5.1 sections: Section 1, and where a section k with a zero lower bound on
    axes 3 and 2 reaches further on axis 1, the box of its axis-3 and axis-2 ranges with the
    axis-1 range of both (a section's lower axis-1 bound met by the previous one's upper)."""
    sec = model.limits.dcj_sections
    first = sec[0]
    boxes = [np.array([first[1], first[3], first[5]])]
    for row in sec[1:]:
        if row[0] == 0.0 and row[2] == 0.0 and row[4] <= first[5] and row[1] <= first[1] and row[3] <= first[3]:
            boxes.append(np.array([row[1], row[3], row[5]]))
    return boxes


#: smoothing of ``|den|`` in the smooth singularity row (the denominator is 1 at the nominal stance)
SINGULARITY_POLE_EPS = 1e-2


def singularity_distance(positions: dict[str, np.ndarray]) -> np.ndarray:
    """(N, 2) distance from the screw singularity [m]: ``num / |den|`` of ``I_s`` (5.4.1).

    ``I_s = num / den`` is the height of the intersection of the three limb-pair planes of a
    leg above its foot plane. It changes sign through zero at a singularity (``num = 0``),
    and also through infinity where the three planes become parallel (``den = 0``), which is
    no singularity (det J keeps its sign; see the singularity analysis). Dividing by ``|den|``
    keeps the sign through the pole: positive on the nominal side of the singular surface,
    zero on it, and ``I_s`` itself wherever ``den`` has its nominal sign. Falls back to
    ``singularity_indicator`` when the numerator and denominator are not given.
    """
    if "singularity_numerator" not in positions:
        return np.asarray(positions["singularity_indicator"])
    num = np.asarray(positions["singularity_numerator"])
    den = np.abs(np.asarray(positions["singularity_denominator"]))
    with np.errstate(divide="ignore", invalid="ignore"):
        out = num / den
    return np.where(den > 0.0, out, np.where(num >= 0.0, np.inf, -np.inf))


def smooth_limits(
    model: RobotModel,
    positions: dict[str, ca.SX],
    length_margin: float | None = None,
    singularity_min: float | None = None,
    dcj_box: np.ndarray | None = None,
    paired: bool = False,
) -> dict[str, ca.SX]:
    """Smooth, conservative inequalities ``g <= 0`` for the optimizer.

    Built on the symbolic position outputs of
    :meth:`planner.kinematics.robot.RobotKinematics.position_outputs`, so they are
    differentiable functions of the platform poses.

    - lengths: ``length_min + margin - l <= 0``, ``l - length_max + margin <= 0``;
    - Cardan sum: the four lines ``+-alpha +-beta <= cardan_sum_max`` (exactly the diamond);
    - (5.1) on A and F: ``beta <= 40 deg - 0.45 s alpha``, the chord of the concave quadratic
      piece on (35, 61.32] deg (below it, hence conservative), and ``s alpha <= 61.32 deg``;
    - DCJ: a box on |gamma_x|, |gamma_z|, |gamma_y| inside the union of the sections
      (``dcj_box``, default Section 1; see :func:`dcj_boxes`);
    - flare: ``cos(flare_min) - e_p . e_s <= 0`` written as ``flare_min - flare <= 0``;
    - singularity: ``singularity_min sqrt(den^2 + eps^2) - num <= 0`` on the numerator and
      denominator of ``I_s`` (continuous through the pole ``den = 0``, see
      :func:`singularity_distance`), or ``singularity_min - I_s <= 0`` when they are not given.

    With ``paired`` every two-sided bound ``|u| <= c`` (lengths about the middle of their range,
    the diamond's ``a + b`` and ``a - b``, the DCJ box) is one row ``(u^2 - c^2) / (2 c) <= 0``
    instead of two: the same set, half the rows, and the row still reads in the units of ``u``
    near its bound (its gradient there is that of ``|u|``). The optimizer uses this form: its
    linear algebra grows faster than linearly with the number of rows.

    Returns
    -------
    dict
        Name -> column vector of residuals (each entry must be ``<= 0``).
    """
    lim = model.limits
    act = model.actuator
    lm = lim.length_margin if length_margin is None else length_margin
    smin = lim.singularity_min if singularity_min is None else singularity_min
    l = positions["length"]
    a, b = positions["cardan_alpha"], positions["cardan_beta"]

    def two_sided(u, lo, hi):
        """``lo <= u <= hi`` as rows ``<= 0``: two linear ones, or one paired."""
        if paired:
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            return ((u - mid) ** 2 - half**2) / (2.0 * half)
        return ca.vertcat(lo - u, u - hi)

    c_sum = lim.cardan_sum_max
    g: dict[str, ca.SX] = {
        "length": two_sided(l, act.length_min + lm, act.length_max - lm),
        "cardan_sum": (ca.vertcat(two_sided(a + b, -c_sum, c_sum), two_sided(a - b, -c_sum, c_sum)) if paired
                       else ca.vertcat(a + b, a - b, -a + b, -a - b) - c_sum),
    }
    if lim.cardan_af_curve:
        signs = np.concatenate([leg.cardan_af_alpha_sign for leg in model.legs])
        rows = []
        deg = math.pi / 180.0
        q2, q3 = _af_quadratic(_AF_A2), _af_quadratic(_AF_A3)
        slope = (q3 - q2) / (_AF_A3 - _AF_A2)
        for idx, s in zip(_AF_INDEX, signs):
            sa = s * a[idx]
            rows += [
                b[idx] - (40.0 * deg - 0.45 * sa),
                b[idx] - (q2 * deg + slope * (sa - _AF_A2 * deg)),
                sa - _AF_A3 * deg,
            ]
        g["cardan_af_curve"] = ca.vertcat(*rows)
    box = dcj_boxes(model)[0] if dcj_box is None else dcj_box
    gx, gz, gy = positions["shaft_gamma_x"], positions["dcj_gamma_z"], positions["dcj_gamma_y"]
    if paired:
        g["dcj_section"] = ca.vertcat(*[two_sided(u, -c, c) for u, c in zip((gx, gz, gy), box)])
    else:
        g["dcj_section"] = ca.vertcat(gx - box[0], -gx - box[0], gz - box[1], -gz - box[1],
                                      gy - box[2], -gy - box[2])
    g["flare"] = lim.flare_min - positions["flare"]
    if "singularity_numerator" in positions:
        # (5.4.1) as num / den >= smin with den allowed through zero (a pole, no singularity):
        # smin sqrt(den^2 + eps^2) - num <= 0, conservative by at most smin * eps
        num, den = positions["singularity_numerator"], positions["singularity_denominator"]
        g["singularity_indicator"] = smin * ca.sqrt(den**2 + SINGULARITY_POLE_EPS**2) - num
    else:
        g["singularity_indicator"] = smin - positions["singularity_indicator"]
    return g
