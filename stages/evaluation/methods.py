"""The compared methods (paper §V-B) as stages: the one table ``evaluate`` runs and the report
reads. Adding a method is one line in :data:`METHODS`.

| method | preshape | contact plan | controller | h_c |
|---|---|---|---|---|
| ``ours`` | ours (shared) | PointSDF (shared) | ours (pi, Eq. 6) | on |
| ``b1`` | ours (shared) | PointSDF (shared) | constant velocity, stall stop | off |
| ``b2`` | ours (shared) | PointSDF (shared) | constant velocity, tactile stop | off |
| ``b3`` | positives-only MDN samples | PointSDF (own) | ours | on |
| ``b4`` | ours (shared) | visible-surface mesh (own) | ours, on that SDF | on |
| ``b5`` | ours (shared) | PointSDF (shared) | the plan open loop | off |
| ``heuristic`` | Lu's bounding-box heuristic, perceived box | PointSDF (own) | ours | on |
| ``oracle`` | heuristic, true object | true mesh, best of 8 | ours | on |

Whether h_c is evaluated follows the controller's registry entry (``hc_default``,
:mod:`stages.control.registry`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    """One method as stages.

    Attributes:
        preshape: ``shared`` (ours', planned once per scene), a plan-preshape method (``b3``,
            ``heuristic``)
            or ``oracle`` (:func:`stages.planning.oracle.plan_oracle` on the true object, which
            plans the contacts too).
        contact: ``shared`` (ours' plan on the main SDF), ``main`` (own plan on the main SDF),
            an SDF source of its own (``visible-mesh``) or ``oracle``.
        controller: a closing controller of :mod:`stages.control.registry`.
        summary: one line for the report.
    """

    preshape: str
    contact: str
    controller: str
    summary: str

    @property
    def hc(self) -> bool:
        """h_c is evaluated after the squeeze (the controller's default)."""
        from stages.control.registry import get_controller

        return get_controller(self.controller).hc_default

    @property
    def preshape_method(self) -> str:
        return "ours" if self.preshape == "shared" else self.preshape


METHODS: dict[str, Method] = {
    "ours": Method("shared", "shared", "ours", "learned preshape, PointSDF contacts, pi"),
    "b1": Method("shared", "shared", "b1", "ours' plans, velocity closing with a stall stop"),
    "b2": Method("shared", "shared", "b2", "ours' plans, velocity closing with a tactile stop"),
    "b3": Method("b3", "main", "ours", "preshape from the positives-only MDN, no optimising"),
    "b4": Method("shared", "visible-mesh", "ours", "contacts on the visible surface only"),
    "b5": Method("shared", "shared", "b5", "ours' plans executed open loop"),
    "heuristic": Method(
        "heuristic",
        "main",
        "ours",
        "beyond the paper's baselines: Lu's bounding-box preshape (the data collection's), "
        "PointSDF contacts, pi",
    ),
    "oracle": Method(
        "oracle",
        "oracle",
        "ours",
        "beyond the paper, an upper bound: heuristic preshapes on the TRUE object, the true-mesh "
        "contact plan that holds the most weight at the true centre of mass",
    ),
}
METHOD_ORDER = tuple(METHODS)
HC_METHODS = tuple(name for name, m in METHODS.items() if m.hc)
