"""Robot model (Pinocchio) with a mobile base, and immutable kinematic states.

A :class:`Robot` wraps a Pinocchio model loaded from a URDF with one of three base joints:

* ``"planar4"``: the GIRONA 500 base, a composite joint of translations along x, y, z and a
  rotation about z (yaw), so :math:`q = [x, y, z, \\psi, q_1 \\dots q_n]` with ``nq = nv``;
* ``"free"``: a free-flyer (``nq = 7``, ``nv = 6`` for the base, quaternion orientation);
* ``"fixed"``: no base joint, the URDF root is the world.

A :class:`RobotState` holds one configuration and runs forward kinematics, joint Jacobians and
frame placements once, on construction; every query after that is a read.

Frames follow the project's convention: world NED, Jacobians ``LOCAL_WORLD_ALIGNED`` with the
linear rows first,

.. math:: \\begin{bmatrix} v \\\\ \\omega \\end{bmatrix} = J(q)\\,\\dot q .

Reading a URDF (checks that name the joint and line at fault, Pinocchio parsing, the
``example-robot-data`` locator) lives in :mod:`tpqp.urdf_parsing`. This module stays one piece
of about 650 lines on purpose: :class:`Robot` and :class:`RobotState` are two halves of one
object, the model and its evaluation at a configuration. A state reads its robot's model,
frame table and pool of reusable ``pin.Data``, and ``Robot.state`` builds states; in two
modules each would import the other, the kind of cycle the package keeps out.
"""

from __future__ import annotations

import difflib
import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
import pinocchio as pin

from tpqp import sphere_kernels
from tpqp.errors import (
    ConfigurationError,
    ModelFileError,
    SphereFileError,
    SphereModeError,
    UnknownFrameError,
)
from tpqp.finite import all_finite, is_real
from tpqp.spheres import (
    GIRONA500_JAW_FRAME,
    SafetySphere,
    SphereFile,
    SphereSet,
    sphere_definitions,
)
from tpqp.urdf_parsing import build_models, check_urdf_file, example_robot_urdf, root_joint

if TYPE_CHECKING:
    import coal

__all__ = [
    "BaseKind",
    "Robot",
    "RobotState",
    "WorkspaceBox",
    "example_robot_urdf",
    "GIRONA500_BASE_VELOCITY",
    "DEFAULT_JOINT_VELOCITY",
    "MAX_CONFIGURATION_MAGNITUDE",
]

BaseKind = Literal["planar4", "fixed", "free"]

#: GIRONA 500 controller limits (cola2 ``controller.yaml``): x, y, z [m/s], yaw [rad/s].
GIRONA500_BASE_VELOCITY = np.array([0.5, 0.25, 0.4, 0.3])
#: Free-flyer base default: the GIRONA linear limits and 0.3 rad/s about every axis.
FREE_BASE_VELOCITY = np.array([0.5, 0.25, 0.4, 0.3, 0.3, 0.3])
#: Joint velocity [rad/s or m/s] used when a URDF joint has no positive finite ``velocity``.
DEFAULT_JOINT_VELOCITY = 1.0
#: Most ``pin.Data`` objects a robot keeps for reuse by new states.
DATA_POOL_SIZE = 8

_PLANAR4_DOF_NAMES = ("base_x", "base_y", "base_z", "base_yaw")
_FREE_DOF_NAMES = ("base_x", "base_y", "base_z", "base_rx", "base_ry", "base_rz")
_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
#: Limits beyond this magnitude are Pinocchio's "no limit" (it stores +-max float).
_UNBOUNDED = 1e10
MAX_CONFIGURATION_MAGNITUDE = 1e6
"""[m or rad] largest |q_i| of a state: a base 1000 km away or an angle of 160 000 turns.
Beyond, frame placements and Jacobians lose every digit (a 1e308 translation overflows to
inf in the first product)."""
_MAX_CONFIGURATION_SQUARE = MAX_CONFIGURATION_MAGNITUDE * MAX_CONFIGURATION_MAGNITUDE
_FLOAT64 = np.dtype(np.float64)


@dataclass(frozen=True)
class WorkspaceBox:
    """Box of allowed base positions (world NED) and the allowed yaw range.

    The defaults, :math:`x, y \\in [-20, 20]` m, :math:`z \\in [-10, 6]` m (z down: 10 m above
    and 6 m below the origin, the scenario seabed being at z = +5) and
    :math:`\\psi \\in [-2\\pi, 2\\pi]`, are generous bounds that make every base coordinate
    finite so that joint-limit tasks and random sampling are well defined; scenes pass their
    own box.

    Attributes:
        lower: Lower corner (x, y, z) [m].
        upper: Upper corner (x, y, z) [m].
        yaw: Yaw range (lower, upper) [rad] (used by the ``planar4`` base only).
    """

    lower: tuple[float, float, float] = (-20.0, -20.0, -10.0)
    upper: tuple[float, float, float] = (20.0, 20.0, 6.0)
    yaw: tuple[float, float] = (-2.0 * math.pi, 2.0 * math.pi)

    def __post_init__(self) -> None:
        try:
            lower = np.asarray(self.lower, dtype=float)
            upper = np.asarray(self.upper, dtype=float)
            yaw = np.asarray(self.yaw, dtype=float)
        except (TypeError, ValueError):
            raise ConfigurationError(
                f"workspace box bounds must be numbers, got lower={self.lower!r}, "
                f"upper={self.upper!r}, yaw={self.yaw!r}"
            ) from None
        if lower.shape != (3,) or upper.shape != (3,) or yaw.shape != (2,):
            raise ConfigurationError(
                "workspace box needs lower and upper of 3 values and yaw of 2 values, got "
                f"shapes {lower.shape}, {upper.shape}, {yaw.shape}"
            )
        bounds = np.concatenate([lower, upper, yaw])
        if not np.all(np.isfinite(bounds)):
            raise ConfigurationError(f"workspace box has non-finite bounds: {bounds.tolist()}")
        if np.any(lower >= upper) or yaw[0] >= yaw[1]:
            raise ConfigurationError(
                f"workspace box needs lower < upper on every axis, got lower={lower.tolist()}, "
                f"upper={upper.tolist()}, yaw={yaw.tolist()}"
            )


def _as_vector(values: Any, size: int, what: str | Callable[[], str]) -> np.ndarray:
    """Float copy of ``values`` checked to be a finite vector of ``size`` entries.

    ``what`` names the vector in errors; a callable is only called when there is an error.
    """
    try:
        vector = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigurationError(f"{_label(what)} is not a numeric vector: {exc}") from exc
    if vector.ndim != 1 or vector.size != size:
        raise ConfigurationError(f"{_label(what)} must have shape ({size},), got {vector.shape}")
    if not all_finite(vector):
        bad = np.flatnonzero(~np.isfinite(vector))
        raise ConfigurationError(f"{_label(what)} has non-finite entries at indices {bad.tolist()}")
    return vector


def _label(what: str | Callable[[], str]) -> str:
    return what if isinstance(what, str) else what()


def _coordinate_names(model: pin.Model, base: str) -> list[str]:
    """Names of the nq configuration entries (see :attr:`Robot.coordinate_names`)."""
    names: list[str] = []
    for index in range(1, model.njoints):
        joint = model.joints[index]
        if index == 1 and base == "planar4":
            names += _PLANAR4_DOF_NAMES
        elif index == 1 and base == "free":
            names += [*_FREE_DOF_NAMES[:3], "base_qx", "base_qy", "base_qz", "base_qw"]
        elif joint.nq == 1:
            names.append(str(model.names[index]))
        else:
            names += [f"{model.names[index]}[{k}]" for k in range(joint.nq)]
    return names


def _check_magnitude(configuration: np.ndarray, robot: Robot) -> None:
    """Refuse a configuration entry beyond :data:`MAX_CONFIGURATION_MAGNITUDE`, naming it.

    A sum of squares within the bound squared proves every entry within the bound (one BLAS
    call, the control step's case); only a larger one looks at the entries.
    """
    if np.vdot(configuration, configuration) <= _MAX_CONFIGURATION_SQUARE:
        return
    beyond = np.flatnonzero(np.abs(configuration) > MAX_CONFIGURATION_MAGNITUDE)
    if beyond.size:
        index = int(beyond[0])
        raise ConfigurationError(
            f"configuration q of robot '{robot.name}': q[{index}] "
            f"({robot.coordinate_names[index]}) = {configuration[index]:g} is beyond "
            f"+-{MAX_CONFIGURATION_MAGNITUDE:g} (m or rad); the kinematics would overflow"
        )


class Robot:
    """A Pinocchio robot with a mobile base, limits and collision geometry.

    Build with :meth:`girona500` or :meth:`from_urdf`. The Robot owns its Pinocchio model; it
    never attaches attributes to it. Position limits of the base come from a
    :class:`WorkspaceBox`; velocity limits of the base from :data:`GIRONA500_BASE_VELOCITY`
    (``planar4``) or :data:`FREE_BASE_VELOCITY` (``free``), those of the joints from the URDF
    ``<limit velocity>`` (falling back to :data:`DEFAULT_JOINT_VELOCITY`).
    """

    def __init__(
        self,
        urdf_path: Path,
        base: BaseKind,
        model: pin.Model,
        collision_model: pin.GeometryModel,
        visual_model: pin.GeometryModel,
        workspace: WorkspaceBox,
        velocity_limit: np.ndarray | None,
        spheres: SphereFile | None = None,
    ) -> None:
        """Assemble a robot from parsed models (use :meth:`from_urdf` instead)."""
        self._urdf_path = urdf_path
        self._base: BaseKind = base
        self._model = model
        # the sizes, read every control step by the tasks (a Python int, not a binding call)
        self._nq = int(model.nq)
        self._nv = int(model.nv)
        self._collision_model = collision_model
        self._visual_model = visual_model
        self._workspace = workspace
        self._frame_ids: dict[str, int] = {}
        for frame_id, frame in enumerate(model.frames):
            self._frame_ids.setdefault(frame.name, frame_id)
        self._sphere_cache: dict[int, SphereSet] = {}
        self._sphere_file = spheres
        if spheres is not None:
            self._check_sphere_frames(spheres)
        self._collision_objects: tuple[tuple[str, coal.CollisionGeometry], ...] | None = None
        # pin.Data of states that no longer exist, reused by new states (see RobotState)
        self._data_pool: list[pin.Data] = []
        # frame ids of the distinct frames of each sphere set, by frame names
        self._sphere_frame_ids: dict[tuple[str, ...], tuple[int, ...]] = {}
        # per tuple of frame ids, the velocity columns of the joints supporting each frame
        self._frame_supports: dict[tuple[int, ...], np.ndarray] = {}

        lower = np.array(model.lowerPositionLimit, dtype=float)
        upper = np.array(model.upperPositionLimit, dtype=float)
        box_lower = np.asarray(workspace.lower, dtype=float)
        box_upper = np.asarray(workspace.upper, dtype=float)
        if base == "planar4":
            lower[:4] = [*box_lower, workspace.yaw[0]]
            upper[:4] = [*box_upper, workspace.yaw[1]]
            base_names: tuple[str, ...] = _PLANAR4_DOF_NAMES
            base_velocity: np.ndarray = GIRONA500_BASE_VELOCITY
        elif base == "free":
            lower[:7] = [*box_lower, -1.0, -1.0, -1.0, -1.0]
            upper[:7] = [*box_upper, 1.0, 1.0, 1.0, 1.0]
            base_names = _FREE_DOF_NAMES
            base_velocity = FREE_BASE_VELOCITY
        else:
            base_names = ()
            base_velocity = np.zeros(0)
        self._lower = lower
        self._upper = upper
        # The Robot built this model itself: keeping its limit vectors in sync lets Pinocchio
        # helpers (randomConfiguration, viewers) see the same bounds.
        model.lowerPositionLimit = lower.copy()
        model.upperPositionLimit = upper.copy()

        first_urdf_joint = 1 if base == "fixed" else 2  # joint 1 is the base joint otherwise
        joint_names = [
            str(model.names[j])
            for j in range(first_urdf_joint, model.njoints)
            for _ in range(model.joints[j].nv)
        ]
        self._dof_names = [*base_names, *joint_names]
        self._coordinate_names = _coordinate_names(model, base)

        if velocity_limit is None:
            joints_velocity = np.array(model.velocityLimit[len(base_names) :], dtype=float)
            unusable = ~np.isfinite(joints_velocity) | (joints_velocity <= 0.0)
            joints_velocity[unusable] = DEFAULT_JOINT_VELOCITY
            velocity = np.concatenate([base_velocity, joints_velocity])
        else:
            velocity = _as_vector(velocity_limit, model.nv, "velocity_limit")
            if np.any(velocity <= 0.0):
                raise ConfigurationError(
                    f"velocity_limit must be positive, got {velocity.tolist()}"
                )
        self._velocity_limit = velocity
        for array in (self._lower, self._upper, self._velocity_limit):
            array.flags.writeable = False

    # -- construction ---------------------------------------------------------------------------
    @classmethod
    def from_urdf(
        cls,
        path: str | Path,
        base: BaseKind = "planar4",
        package_dirs: Sequence[str | Path] | None = None,
        workspace: WorkspaceBox | None = None,
        velocity_limit: Sequence[float] | np.ndarray | None = None,
        spheres: SphereFile | None = None,
    ) -> Robot:
        """Load a robot from a URDF file.

        Args:
            path: URDF file.
            base: ``"planar4"`` (x, y, z, yaw), ``"free"`` (free-flyer) or ``"fixed"``.
            package_dirs: Folders that ``package://`` mesh URIs resolve against.
            workspace: Base position box (default :class:`WorkspaceBox()`).
            velocity_limit: Optional (nv,) velocity limits replacing the defaults.
            spheres: Safety spheres fitted to this URDF (:func:`tpqp.spheres.read_sphere_file`);
                without them the bundled sets of the robot's name are used, if any.

        Raises:
            ModelFileError: Missing file, not XML, no <robot>, or a Pinocchio parse failure.
            ConfigurationError: Unknown base kind or a bad ``velocity_limit``.
            SphereFileError: ``spheres`` ride on frames this robot does not have.
        """
        if not isinstance(path, (str, os.PathLike)):
            raise ModelFileError(f"URDF path must be a str or a Path, got {path!r}")
        urdf_path = Path(path)
        root_joint(base)  # validate the base kind before touching the file
        check_urdf_file(urdf_path)
        model, collision, visual = build_models(urdf_path, base, package_dirs)
        velocity = None if velocity_limit is None else np.asarray(velocity_limit, dtype=float)
        return cls(
            urdf_path,
            base,
            model,
            collision,
            visual,
            workspace or WorkspaceBox(),
            velocity,
            spheres,
        )

    @classmethod
    def girona500(cls, workspace: WorkspaceBox | None = None) -> Robot:
        """The bundled GIRONA 500 I-AUV with its 4-DOF arm (``nq = nv = 8``)."""
        from tpqp.resources import girona500_urdf

        return cls.from_urdf(girona500_urdf(), base="planar4", workspace=workspace)

    @classmethod
    def bluerov2(cls, workspace: WorkspaceBox | None = None) -> Robot:
        """The bundled BlueROV2-Heavy-class vehicle with a 4-DOF Reach-Alpha-5-class arm
        (``urdf/bluerov2_alpha5.urdf``, ``nq = nv = 8``) and its fitted safety spheres
        (``urdf/bluerov2_alpha5.spheres.yaml``, written by ``tpqp spheres fit``)."""
        from tpqp.resources import bluerov2_urdf
        from tpqp.spheres import read_sphere_file

        urdf = bluerov2_urdf()
        spheres = read_sphere_file(urdf.with_suffix(".spheres.yaml"))
        return cls.from_urdf(urdf, base="planar4", workspace=workspace, spheres=spheres)

    # -- properties -------------------------------------------------------------------------------
    @property
    def model(self) -> pin.Model:
        """The Pinocchio model (owned by this Robot; do not mutate)."""
        return self._model

    @property
    def collision_model(self) -> pin.GeometryModel:
        """Collision geometry (URDF ``<collision>`` elements)."""
        return self._collision_model

    @property
    def collision_objects(self) -> tuple[tuple[str, coal.CollisionGeometry], ...]:
        """``(name, geometry)`` of every collision object, in collision-model order."""
        if self._collision_objects is None:
            self._collision_objects = tuple(
                (obj.name, obj.geometry) for obj in self._collision_model.geometryObjects
            )
        return self._collision_objects

    @property
    def visual_model(self) -> pin.GeometryModel:
        """Visual geometry (URDF ``<visual>`` elements)."""
        return self._visual_model

    @property
    def urdf_path(self) -> Path:
        """The URDF file this robot was loaded from."""
        return self._urdf_path

    @property
    def name(self) -> str:
        """Robot name from the URDF ``<robot name=...>``."""
        return str(self._model.name)

    @property
    def base(self) -> BaseKind:
        """Base kind: ``"planar4"``, ``"free"`` or ``"fixed"``."""
        return self._base

    @property
    def workspace(self) -> WorkspaceBox:
        """The base position box."""
        return self._workspace

    @property
    def nq(self) -> int:
        """Size of a configuration vector."""
        return self._nq

    @property
    def nv(self) -> int:
        """Size of a velocity vector."""
        return self._nv

    @property
    def position_lower(self) -> np.ndarray:
        """(nq,) lower position limits (read-only)."""
        return self._lower

    @property
    def position_upper(self) -> np.ndarray:
        """(nq,) upper position limits (read-only)."""
        return self._upper

    @property
    def velocity_limit(self) -> np.ndarray:
        """(nv,) symmetric velocity limits :math:`|\\dot q_i| \\le \\bar v_i` (read-only)."""
        return self._velocity_limit

    @property
    def dof_names(self) -> list[str]:
        """Names of the nv degrees of freedom (base first, then URDF joints)."""
        return list(self._dof_names)

    @property
    def coordinate_names(self) -> list[str]:
        """Names of the nq entries of a configuration: :attr:`dof_names` when ``nq = nv``;
        ``base_qx`` .. ``base_qw`` for a free base's quaternion, ``joint[0]``, ``joint[1]`` for
        a joint of two coordinates (a continuous joint's cosine and sine)."""
        return list(self._coordinate_names)

    # -- configurations ---------------------------------------------------------------------------
    def neutral(self) -> np.ndarray:
        """The neutral configuration (zeros, identity quaternion for a free base)."""
        return np.array(pin.neutral(self._model), dtype=float)

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the position limits.

        Vector-space joints are uniform in their limits (infinite limits clipped to
        :math:`\\pm\\pi`), unbounded revolute joints uniform in angle, free-flyer orientations
        uniform on SO(3) (normalised Gaussian quaternion).
        """
        q = self.neutral()
        for joint in self._model.joints[1:]:
            iq, nq, nv = joint.idx_q, joint.nq, joint.nv
            shortname = joint.shortname()
            if nq == nv:
                lower = self._lower[iq : iq + nq]
                upper = self._upper[iq : iq + nq]
                unbounded = (np.abs(lower) > _UNBOUNDED) | (np.abs(upper) > _UNBOUNDED)
                lower = np.where(unbounded, -math.pi, lower)
                upper = np.where(unbounded, math.pi, upper)
                q[iq : iq + nq] = rng.uniform(lower, upper)
            elif "FreeFlyer" in shortname:
                q[iq : iq + 3] = rng.uniform(self._lower[iq : iq + 3], self._upper[iq : iq + 3])
                quaternion = rng.normal(size=4)
                q[iq + 3 : iq + 7] = quaternion / np.linalg.norm(quaternion)
            elif nq == 2 and nv == 1:
                angle = rng.uniform(-math.pi, math.pi)
                q[iq : iq + 2] = [math.cos(angle), math.sin(angle)]
            else:  # spherical, planar, ...: rare in URDF; use Pinocchio's sampler
                sample = pin.randomConfiguration(self._model, self._lower, self._upper)
                q[iq : iq + nq] = sample[iq : iq + nq]
        return q

    def state(self, q: Sequence[float] | np.ndarray) -> RobotState:
        """The kinematic state at configuration ``q`` (see :class:`RobotState`)."""
        return RobotState(self, q)

    # -- frames -----------------------------------------------------------------------------------
    def has_frame(self, name: str) -> bool:
        """Whether the model has a frame called ``name``."""
        return isinstance(name, str) and name in self._frame_ids

    def frame_id(self, name: str) -> int:
        """Pinocchio frame index of ``name``.

        Raises:
            UnknownFrameError: If the model has no such frame (the message lists some).
        """
        if not isinstance(name, str):
            raise UnknownFrameError(f"a frame name must be a string, got {name!r}")
        try:
            return self._frame_ids[name]
        except KeyError:
            bodies = [f.name for f in self._model.frames if f.type == pin.FrameType.BODY]
            close = difflib.get_close_matches(name, list(self._frame_ids), n=3)
            hint = f"did you mean {', '.join(close)}? " if close else ""
            listed = ", ".join(bodies[:16]) + (", ..." if len(bodies) > 16 else "")
            raise UnknownFrameError(
                f"robot '{self.name}' has no frame '{name}'; {hint}link frames: {listed}"
            ) from None

    def _frame_support(self, frame_ids: tuple[int, ...]) -> np.ndarray:
        """(f, nv) read-only mask: column ``v`` of row ``i`` is a velocity coordinate of a joint
        on the chain from the root to frame ``frame_ids[i]`` (the non-zero columns of its
        Jacobian), built once per tuple of frames."""
        support = self._frame_supports.get(frame_ids)
        if support is None:
            model = self._model
            support = np.zeros((len(frame_ids), model.nv), dtype=np.bool_)
            for row, frame_id in enumerate(frame_ids):
                joint = model.frames[frame_id].parentJoint
                while joint > 0:
                    joint_model = model.joints[joint]
                    support[row, joint_model.idx_v : joint_model.idx_v + joint_model.nv] = True
                    joint = model.parents[joint]
            support.setflags(write=False)
            self._frame_supports[frame_ids] = support
        return support

    # -- safety spheres ---------------------------------------------------------------------------
    def _check_sphere_frames(self, spheres: SphereFile) -> None:
        frames = {s.frame for sets in spheres.sets.values() for s in sets} | set(spheres.exempt)
        missing = sorted(f for f in frames if f not in self._frame_ids)
        if missing:
            raise SphereFileError(
                f"the safety spheres (fitted to robot '{spheres.robot}') ride on frames "
                f"{missing} that robot '{self.name}' does not have; its frames: "
                + ", ".join(sorted(self._frame_ids))
            )

    @property
    def sphere_file(self) -> SphereFile | None:
        """The sphere file this robot was loaded with (None: the bundled sets of its name)."""
        return self._sphere_file

    @property
    def sphere_modes(self) -> tuple[int, ...]:
        """Modes that have a safety-sphere set for this robot (empty: none)."""
        definitions = self._sphere_definitions()
        return tuple(sorted(definitions)) if definitions else ()

    @property
    def exempt_frames(self) -> tuple[str, ...]:
        """Frames whose geometry mode 2 leaves outside the spheres (intended contact)."""
        if self._sphere_file is not None:
            return self._sphere_file.exempt
        if sphere_definitions(self.name) is not None:
            return (GIRONA500_JAW_FRAME,)
        return ()

    def _sphere_definitions(self) -> dict[int, tuple[SafetySphere, ...]] | None:
        if self._sphere_file is not None:
            return self._sphere_file.sets
        return sphere_definitions(self.name)

    def safety_spheres(self, mode: int) -> SphereSet:
        """The paper's safety spheres for ``mode`` (1 navigation/inspection, 2 intervention).

        Raises:
            SphereModeError: Unknown mode, or no sphere set is defined for this robot.
        """
        definitions = self._sphere_definitions()
        if definitions is None:
            raise SphereModeError(
                f"no safety-sphere set is defined for robot '{self.name}' "
                "(bundled sets exist for girona500_arm; fit a set to any URDF with "
                "`tpqp spheres fit URDF --out FILE.yaml` and load it with spheres=...)"
            )
        if isinstance(mode, bool) or not isinstance(mode, int) or mode not in definitions:
            raise SphereModeError(
                f"unknown safety-sphere mode {mode!r} for robot '{self.name}'; modes are "
                + ", ".join(str(m) for m in sorted(definitions))
                + " (1 navigation/inspection, 2 intervention)"
            )
        if mode in self._sphere_cache:
            return self._sphere_cache[mode]
        spheres = SphereSet(mode, definitions[mode])
        for frame in spheres.unique_frames:
            self.frame_id(frame)  # raises UnknownFrameError for a missing frame
        self._sphere_cache[mode] = spheres
        return spheres

    def __repr__(self) -> str:
        return f"Robot(name={self.name!r}, base={self._base!r}, nq={self.nq}, nv={self.nv})"


class RobotState:
    """Immutable kinematic state of a :class:`Robot` at one configuration.

    On construction it runs, once, on its own ``pin.Data``: ``computeJointJacobians`` (which
    includes the forward kinematics) and ``updateFramePlacements``. Collision placements are
    computed lazily, once, on a ``GeometryData`` owned by the state. The ``pin.Data`` of a state
    that has been garbage-collected goes back to its robot and is reused by a later state (no
    accessor hands out a reference into it), which saves building one per control step.

    Args:
        robot: The robot.
        q: Configuration, shape (nq,), finite and within :data:`MAX_CONFIGURATION_MAGNITUDE`
            (unit quaternion for a free base).

    Raises:
        ConfigurationError: Wrong size, non-finite entries, an entry beyond
            :data:`MAX_CONFIGURATION_MAGNITUDE` (the message names it) or a non-unit quaternion.
    """

    __slots__ = ("_robot", "_q", "_data", "_geometry_data")
    _robot: Robot
    _q: np.ndarray
    _data: pin.Data
    _geometry_data: pin.GeometryData | None

    def __init__(self, robot: Robot, q: Sequence[float] | np.ndarray) -> None:
        model = robot.model
        nq = robot.nq
        if (
            type(q) is np.ndarray
            and q.dtype == _FLOAT64
            and q.shape == (nq,)
            and np.vdot(q, q) <= _MAX_CONFIGURATION_SQUARE
        ):
            # the control step's case: one sum of squares within the bound squared proves every
            # entry finite and within the bound (what _as_vector and _check_magnitude check)
            configuration = q.copy()
        else:
            configuration = _as_vector(q, nq, lambda: f"configuration q of robot '{robot.name}'")
            _check_magnitude(configuration, robot)
        # nq == nv: no joint has a unit-norm constraint (quaternion, cos/sin), nothing to check
        if nq != robot.nv and not pin.isNormalized(model, configuration, 1e-6):
            raise ConfigurationError(
                f"configuration q of robot '{robot.name}' has a non-unit quaternion"
            )
        configuration.flags.writeable = False
        # a pin.Data left by a state that no longer exists, else a new one (creating one
        # costs about 16 us, reusing it nothing; every quantity read below is recomputed)
        pool = robot._data_pool
        data = pool.pop() if pool else model.createData()
        pin.computeJointJacobians(model, data, configuration)  # forward kinematics included
        pin.updateFramePlacements(model, data)
        object.__setattr__(self, "_robot", robot)
        object.__setattr__(self, "_q", configuration)
        object.__setattr__(self, "_data", data)
        object.__setattr__(self, "_geometry_data", None)

    def __del__(self) -> None:
        # The state is gone and nothing else refers to its pin.Data (every accessor returns
        # copies): hand it back to the robot for the next state.
        try:
            pool = self._robot._data_pool
            if len(pool) < DATA_POOL_SIZE:
                pool.append(self._data)
        except AttributeError:  # construction failed before the fields were set
            pass

    def __setattr__(self, name: str, value: object) -> None:
        raise AttributeError(f"RobotState is immutable (cannot set {name!r})")

    def __copy__(self) -> RobotState:
        return self  # immutable: a copy is the state itself (and never shares its pin.Data)

    def __deepcopy__(self, memo: dict[int, object]) -> RobotState:
        return self

    @property
    def robot(self) -> Robot:
        """The robot this state belongs to."""
        return self._robot

    @property
    def q(self) -> np.ndarray:
        """(nq,) configuration (read-only array)."""
        return self._q

    # -- frames -----------------------------------------------------------------------------------
    def frame_placement(self, name: str) -> pin.SE3:
        """World placement :math:`{}^{W}T_{F}` of frame ``name`` (a copy)."""
        return pin.SE3(self._data.oMf[self._robot.frame_id(name)])

    def frame_position(self, name: str) -> np.ndarray:
        """(3,) world position of frame ``name`` [m]."""
        return np.array(self._data.oMf[self._robot.frame_id(name)].translation)

    def frame_rotation(self, name: str) -> np.ndarray:
        """(3, 3) rotation :math:`{}^{W}R_{F}` of frame ``name``."""
        return np.array(self._data.oMf[self._robot.frame_id(name)].rotation)

    def frame_jacobian(self, name: str) -> np.ndarray:
        """(6, nv) ``LOCAL_WORLD_ALIGNED`` Jacobian of frame ``name``, linear rows first."""
        return self._frame_jacobian_by_id(self._robot.frame_id(name))

    def frame_pose_jacobian(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        r"""(4, 4) homogeneous world placement :math:`[R\; p; 0\; 1]` and (6, nv)
        ``LOCAL_WORLD_ALIGNED`` Jacobian of frame ``name``, fresh arrays, from one frame lookup
        (what a frame pose task reads every control step)."""
        frame_id = self._robot.frame_id(name)
        data = self._data
        return (
            data.oMf[frame_id].homogeneous,
            pin.getFrameJacobian(self._robot.model, data, frame_id, _LWA),
        )

    def frame_position_jacobian(self, name: str) -> np.ndarray:
        """(3, nv) Jacobian of the world position of frame ``name``: :math:`\\dot p = J\\dot q`."""
        return self.frame_jacobian(name)[:3]

    def _frame_jacobian_by_id(self, frame_id: int) -> np.ndarray:
        return np.array(
            pin.getFrameJacobian(self._robot.model, self._data, frame_id, _LWA), dtype=float
        )

    # -- spheres ----------------------------------------------------------------------------------
    def _sphere_frame_ids(self, spheres: SphereSet) -> tuple[int, ...]:
        """Frame ids of ``spheres.unique_frames`` (looked up once per sphere set)."""
        frames = spheres.unique_frames
        cache = self._robot._sphere_frame_ids
        ids = cache.get(frames)
        if ids is None:
            ids = cache[frames] = tuple(self._robot.frame_id(f) for f in frames)
        return ids

    def _sphere_placements(self, ids: tuple[int, ...]) -> np.ndarray:
        """(f, 4, 4) homogeneous world placements [R p; 0 1] of frames ``ids`` (one binding
        call per frame)."""
        placements = self._data.oMf
        return np.array([placements[i].homogeneous for i in ids])

    def sphere_centers(self, spheres: SphereSet) -> np.ndarray:
        """(k, 3) world centres :math:`c_k = p_{F_k} + R_{F_k} o_k` of the spheres."""
        homogeneous = self._sphere_placements(self._sphere_frame_ids(spheres))
        return sphere_kernels.sphere_centers(homogeneous, spheres.frame_index, spheres.offsets)

    def sphere_kinematics(self, spheres: SphereSet) -> tuple[np.ndarray, np.ndarray]:
        """(k, 3) centres and (k, 3, nv) centre Jacobians of the spheres, in one pass (what
        the obstacle task needs every control step; see :meth:`sphere_jacobians`)."""
        model, data = self._robot.model, self._data
        ids = self._sphere_frame_ids(spheres)
        frame_jacobians = np.array([pin.getFrameJacobian(model, data, i, _LWA) for i in ids])
        return sphere_kernels.sphere_kinematics(
            self._sphere_placements(ids), frame_jacobians, spheres.frame_index, spheres.offsets
        )

    def sphere_frame_data(self, spheres: SphereSet) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """What Pinocchio computed for the distinct frames of ``spheres``
        (``spheres.unique_frames``), for the obstacle task's one compiled call: their (f, 4, 4)
        world placements and the (6, nv) world-frame joint Jacobians ``data.J`` (fresh
        arrays), and the (f, nv) read-only mask of the velocity columns of the joints that
        support each frame. :func:`tpqp.sphere_kernels.frame_jacobians` makes the frames'
        ``LOCAL_WORLD_ALIGNED`` Jacobians of them, the numbers of ``getFrameJacobian``."""
        ids = self._sphere_frame_ids(spheres)
        return (
            self._sphere_placements(ids),
            np.array(self._data.J),
            self._robot._frame_support(ids),
        )

    def sphere_jacobians(self, spheres: SphereSet) -> np.ndarray:
        """(k, 3, nv) Jacobians of the sphere centres.

        With :math:`r_k = R_{F_k} o_k` and the frame Jacobian :math:`[J_v; J_\\omega]`,
        :math:`J_{c_k} = J_v - [r_k]_\\times J_\\omega` (one Pinocchio call per distinct frame,
        the arithmetic in :func:`tpqp.sphere_kernels.sphere_kinematics`).
        """
        return self.sphere_kinematics(spheres)[1]

    # -- collision geometry -----------------------------------------------------------------------
    def collision_placements(self) -> list[tuple[str, coal.CollisionGeometry, pin.SE3]]:
        """World placement of every collision geometry object: (name, geometry, placement)."""
        placements = self._placed_geometry_data().oMg
        return [
            (name, geometry, pin.SE3(placements[i]))
            for i, (name, geometry) in enumerate(self._robot.collision_objects)
        ]

    def collision_placement_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """World placements of the collision geometry objects as ``(g, 3, 3)`` rotations and
        ``(g, 3)`` translations, in ``Robot.collision_objects`` order.

        The same numbers as :meth:`collision_placements` without a ``pin.SE3`` per geometry:
        the form the clearance judge reads every step. Fresh arrays, the caller's to keep.
        """
        # one list of the placements (walking Pinocchio's vector itself costs about 1.7 us an
        # element) and one binding call each: [R p; 0 1] holds R and p as they are
        placements = self._placed_geometry_data().oMg.tolist()
        if not placements:
            return np.zeros((0, 3, 3)), np.zeros((0, 3))
        homogeneous = np.array([placement.homogeneous for placement in placements], np.float64)
        return homogeneous[:, :3, :3].copy(), homogeneous[:, :3, 3].copy()

    def _placed_geometry_data(self) -> pin.GeometryData:
        """The collision model's placements at this state (computed on the first call)."""
        geometry_data = self._geometry_data
        if geometry_data is None:
            robot = self._robot
            geometry_data = pin.GeometryData(robot.collision_model)
            pin.updateGeometryPlacements(
                robot.model, self._data, robot.collision_model, geometry_data
            )
            object.__setattr__(self, "_geometry_data", geometry_data)
        return geometry_data

    # -- motion -----------------------------------------------------------------------------------
    def integrate(self, dq: Sequence[float] | np.ndarray, dt: float) -> RobotState:
        """New state at :math:`q \\oplus \\dot q\\,\\Delta t` (``pin.integrate``), self unchanged.

        Raises:
            ConfigurationError: ``dq`` of the wrong size or non-finite, non-finite ``dt``, or a
                new configuration beyond :data:`MAX_CONFIGURATION_MAGNITUDE`.
        """
        robot = self._robot
        if (
            type(dq) is np.ndarray
            and dq.dtype == _FLOAT64
            and dq.shape == (robot.nv,)
            and all_finite(dq)
        ):
            velocity = dq  # the control step's command: read, never written (velocity * dt)
        else:
            velocity = _as_vector(dq, robot.nv, lambda: f"velocity dq of robot '{robot.name}'")
        if not (type(dt) is float or is_real(dt)) or not math.isfinite(dt):
            raise ConfigurationError(f"time step dt must be a finite number, got {dt!r}")
        q_next = pin.integrate(robot.model, self._q, velocity * dt)
        return RobotState(robot, q_next)

    def __repr__(self) -> str:
        return f"RobotState(robot={self._robot.name!r}, q={np.array2string(self._q, precision=4)})"
