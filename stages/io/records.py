"""The four run-folder records, validated where they are read: ``scene.json``,
``preshape.json``, ``contact.json`` and ``outcome.json``.

One pydantic model per schema (pydantic v2, strict mode): the types of the keys the stages
read, finite numbers, rigid 4 x 4 poses, hand and arm joints inside their limits (within
:data:`JOINT_LIMIT_TOLERANCE`), positive sizes, and statuses from their known sets. Keys a
stage does not read are allowed and passed through untouched. Pydantic rather than JSON Schema
because a NaN or an infinity is a JSON "number" (Python's ``json`` reads both), and the checks
on poses and joint limits are code either way; rather than hand-written dataclass checks because
its error locations name the failing field (``perception.size.1``) without more code.

:func:`validate_record` raises :class:`stages.errors.InputError` with one line naming the file
and the first failing field. Units: m, rad, kg; frames: world unless named.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator

from stages.config import SEED_MAX
from stages.errors import InputError

JOINT_LIMIT_TOLERANCE = 1e-3
"""rad a stored joint may lie outside its URDF limit: the planners clip to the limits, and a
JSON round trip keeps 17 significant digits, so anything further out was not planned here."""
RIGID_TOLERANCE = 1e-4
"""How far a stored pose's rotation may be from orthonormal (max |R^T R - I|) and its last row
from (0, 0, 0, 1): a 4 x 4 written from float64 is rigid to ~1e-15."""

PRESHAPE_STATUSES = ("ok", "table_collision", "no_preshape", "no_path", "no_holding_plan")
"""``preshape.json`` statuses (:mod:`stages.plan_preshape`); only ``ok`` carries a plan that
is executed, ``table_collision`` carries the plan that touched the table."""
CONTACT_STATUSES = ("converged", "stalled", "infeasible", "no_preshape", "no_holding_plan")
"""``contact.json`` statuses (:class:`stages.planning.contact.ContactStatus`, or no preshape to
start from)."""
OUTCOME_STATUSES = (
    "lifted",
    "dropped",
    "lift_unreachable",
    "rejected",
    "not_executed",
    "approach_contact",
)
"""``outcome.json`` statuses (:mod:`stages.execute`); success is ``lifted`` and only that."""


# ----------------------------------------------------------------------------- field types


def _rigid(matrix: list[list[float]]) -> list[list[float]]:
    T = np.asarray(matrix, float)
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > RIGID_TOLERANCE:
        raise ValueError("not a rigid transform (its rotation is not orthonormal)")
    if np.abs(T[3] - (0.0, 0.0, 0.0, 1.0)).max() > RIGID_TOLERANCE:
        raise ValueError("not a rigid transform (last row is not 0 0 0 1)")
    return matrix


@functools.cache
def _limits(kind: str) -> np.ndarray:
    from stages.robot.description import arm_joint_limits, hand_joint_limits

    return hand_joint_limits() if kind == "hand" else arm_joint_limits()


def _within(kind: str):
    def check(q: list[float]) -> list[float]:
        lower, upper = _limits(kind).T
        values = np.asarray(q, float)
        outside = np.flatnonzero(
            (values < lower - JOINT_LIMIT_TOLERANCE) | (values > upper + JOINT_LIMIT_TOLERANCE)
        )
        if len(outside):
            j = int(outside[0])
            raise ValueError(
                f"{kind} joint {j} is {values[j]:.4g} rad, outside its limits "
                f"[{lower[j]:.4g}, {upper[j]:.4g}]"
            )
        return q

    return check


def _positive(values: list[float]) -> list[float]:
    if min(values) <= 0:
        raise ValueError(f"must be positive, got {values}")
    return values


Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
Row4 = Annotated[list[float], Field(min_length=4, max_length=4)]
Pose = Annotated[list[Row4], Field(min_length=4, max_length=4), AfterValidator(_rigid)]
HandJoints = Annotated[
    list[float], Field(min_length=16, max_length=16), AfterValidator(_within("hand"))
]
ArmJoints = Annotated[
    list[float], Field(min_length=7, max_length=7), AfterValidator(_within("arm"))
]
Size3 = Annotated[list[float], Field(min_length=3, max_length=3), AfterValidator(_positive)]
Points4x3 = Annotated[list[Vector3], Field(min_length=4, max_length=4)]
Seed = Annotated[int, Field(ge=0, le=SEED_MAX)]
Positive = Annotated[float, Field(gt=0)]


class _Record(BaseModel):
    """Strict types (no "1.0" for 1.0, no 1 for True), finite floats, extra keys kept."""

    model_config = ConfigDict(strict=True, extra="allow", allow_inf_nan=False)


# ----------------------------------------------------------------------------- scene.json


class _SceneObject(_Record):
    set: str
    name: Annotated[str, Field(min_length=1)]
    yaw_deg: float


class _Camera(_Record):
    width: Annotated[int, Field(gt=0)]
    height: Annotated[int, Field(gt=0)]
    fx: Positive
    fy: Positive
    cx: float
    cy: float
    T_world_camera: Pose


class _Perception(_Record):
    T_world_object: Pose
    size: Size3
    voxel_size: Positive
    table_plane: Row4


class _Truth(_Record):
    T_world_object: Pose
    extents: Size3
    mass: Positive


class SceneRecord(_Record):
    """``scene.json`` (:mod:`stages.scene`)."""

    schema_: Literal["vtgrasp.scene/1"] = Field(alias="schema")
    object: _SceneObject
    seed: Seed
    camera: _Camera
    perception: _Perception
    truth: _Truth | None = None


# ----------------------------------------------------------------------------- preshape.json


class PreshapeRecord(_Record):
    """``preshape.json`` (:mod:`stages.plan_preshape`): a plan (``ok``, ``table_collision``)
    carries its palm pose, joints and arm path."""

    schema_: Literal["vtgrasp.preshape/1"] = Field(alias="schema")
    status: Literal[PRESHAPE_STATUSES]  # type: ignore[valid-type]
    method: str
    seed: Seed | None = None
    T_world_palm: Pose | None = None
    T_object_palm: Pose | None = None
    palm_pose: Annotated[list[float], Field(min_length=6, max_length=6)] | None = None
    preshape_joints: Annotated[list[float], Field(min_length=8, max_length=8)] | None = None
    q_hand: HandJoints | None = None
    q_arm: ArmJoints | None = None
    arm_path: Annotated[list[ArmJoints], Field(min_length=1)] | None = None

    @model_validator(mode="after")
    def _a_plan_is_complete(self) -> PreshapeRecord:
        if self.status in ("ok", "table_collision"):
            for key in ("T_world_palm", "q_hand", "q_arm"):
                if getattr(self, key) is None:
                    raise ValueError(f"status {self.status!r} needs {key}")
        if self.status == "ok" and self.arm_path is None:
            raise ValueError("status 'ok' needs arm_path")
        return self


# ----------------------------------------------------------------------------- contact.json


class ContactRecord(_Record):
    """``contact.json`` (:mod:`stages.plan_contact`): a solve carries the start, the target
    and the contact points."""

    schema_: Literal["vtgrasp.contact/1"] = Field(alias="schema")
    status: Literal[CONTACT_STATUSES]  # type: ignore[valid-type]
    sdf: Literal["pointsdf", "visible-mesh", "true-mesh"] | None = None
    """The SDF^ the contacts were planned on (``execute --sdf plan`` uses it)."""
    q_preshape: HandJoints | None = None
    q_target: HandJoints | None = None
    contact_points: Points4x3 | None = None
    fingertip_points: Points4x3 | None = None

    @model_validator(mode="after")
    def _a_solve_is_complete(self) -> ContactRecord:
        if self.status in ("converged", "stalled"):
            for key in ("sdf", "q_preshape", "q_target", "contact_points"):
                if getattr(self, key) is None:
                    raise ValueError(f"status {self.status!r} needs {key}")
        return self


# ----------------------------------------------------------------------------- outcome.json


class OutcomeRecord(_Record):
    """``outcome.json`` (:mod:`stages.execute`): a status from the known set and the success
    that goes with it."""

    schema_: Literal["vtgrasp.outcome/1"] = Field(alias="schema")
    status: Literal[OUTCOME_STATUSES]  # type: ignore[valid-type]
    success: bool
    reason: str | None = None
    controller: str
    seed: Seed
    config: dict[str, Any]

    @model_validator(mode="after")
    def _success_is_a_lift(self) -> OutcomeRecord:
        if self.success != (self.status == "lifted"):
            raise ValueError(f"success {self.success} does not go with status {self.status!r}")
        return self


MODELS: dict[str, type[_Record]] = {
    "vtgrasp.scene/1": SceneRecord,
    "vtgrasp.preshape/1": PreshapeRecord,
    "vtgrasp.contact/1": ContactRecord,
    "vtgrasp.outcome/1": OutcomeRecord,
}
"""Schema name -> its model."""


def _where(error: dict[str, Any]) -> str:
    loc = [str(part) for part in error.get("loc", ()) if part != "schema_"]
    return ".".join(loc) or "(record)"


def record_problem(record: Any, schema: str) -> str | None:
    """The first problem of ``record`` against ``schema`` as ``field: message``, or None."""
    model = MODELS[schema]
    try:
        model.model_validate(record)
    except ValidationError as err:
        first = err.errors(include_url=False)[0]
        message = str(first.get("msg", "invalid")).removeprefix("Value error, ")
        value = first.get("input")
        shown = "" if isinstance(value, dict | list) else f" (got {_short(value)})"
        return f"{_where(dict(first))}: {message}{shown}"
    return None


def _short(value: Any) -> str:
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def validate_record(record: Any, schema: str, path: str | Path) -> dict[str, Any]:
    """``record`` (already of ``schema``) if valid; InputError ``path: field: problem``."""
    problem = record_problem(record, schema)
    if problem is not None:
        raise InputError(f"{path}: invalid {Path(path).name}: {problem}")
    return record
