"""The robot: its base footprint and head frame, from a URDF (decision 14).

:class:`RobotModel` reads a URDF with ``pytorch_kinematics.build_chain_from_urdf`` (by default the
Pepper-sized description shipped as ``torchprox/data/robot.urdf``) and gives what the social model
and the planners need from the robot:

* :meth:`RobotModel.footprint`: the floor projection of the collision geometry, with the
  inscribed and circumscribed radii that planners inflate obstacles by;
* :meth:`RobotModel.head_pose` / :meth:`RobotModel.head_floor_position`: the world pose of the
  head frame from the base pose and the head joint angles (forward kinematics, differentiable);
  the floor point under the head is the ``robot`` argument of :class:`~torchprox.SocialModel`,
  and :meth:`RobotModel.start_head_position` that point at a scenario's start;
* :meth:`RobotModel.gaze_angles` / :meth:`RobotModel.distance_to`: the head angles that look at
  a person's face, and the perception range ``r_d`` from the head's floor point.

The holonomic base is not a URDF joint (as in Pepper's own URDF): a base pose
``[x m, y m, yaw rad]`` is applied as the transform world -> base frame, a rotation about the
vertical axis and a translation on the floor. Every method broadcasts over leading dimensions and
is written in torch, so gradients reach the base pose, the head angles and the targets.

``pytorch_kinematics`` is imported on first use, not when this module is imported.

Units are SI (decision 1): metres and radians.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import threading
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import torch

from .errors import InvalidInputError, TorchproxError
from .validate import as_float_tensor, check_finite, check_last_dim, check_range

if TYPE_CHECKING:  # pragma: no cover
    from pytorch_kinematics.chain import Chain, SerialChain

__all__ = [
    "DEFAULT_FACE_HEIGHT",
    "Footprint",
    "RobotModel",
    "default_robot",
    "default_urdf_path",
    "head_chain",
    "load_chain",
    "read_urdf",
]

#: Height of a person's face above the floor (m) that :meth:`RobotModel.gaze_angles` looks at by
#: default: about eye height of a standing adult (1.5-1.7 m).
DEFAULT_FACE_HEIGHT = 1.6

_TOL = 1e-6  # geometric tolerance (m, rad, unit-vector components) of the head-geometry checks
_PARSER_LOCK = threading.Lock()


def default_urdf_path() -> Path:
    """Path of the URDF shipped with torchprox (``torchprox/data/robot.urdf``)."""
    return Path(str(resources.files("torchprox").joinpath("data", "robot.urdf")))


def read_urdf(urdf: str | os.PathLike | bytes | None = None) -> str:
    """URDF text from ``urdf``: None (the shipped robot), a path (``str`` or ``os.PathLike``),
    XML text (a ``str`` whose first non-blank character is ``<``) or XML bytes."""
    if urdf is None:
        return resources.files("torchprox").joinpath("data", "robot.urdf").read_text(encoding="utf-8")
    if isinstance(urdf, bytes):
        return urdf.decode("utf-8")
    if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
        return urdf
    if not isinstance(urdf, (str, os.PathLike)):
        raise InvalidInputError(f"urdf must be a path, URDF text or None, got {type(urdf).__name__}")
    path = Path(urdf)
    try:
        return path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InvalidInputError(f"urdf: cannot read {str(path)!r}: {exc.strerror or exc}") from None


@contextlib.contextmanager
def _parser_messages(quiet: bool, sink: list[str]):
    """While parsing: send urdf_parser_py's messages ("Unknown tag ...", printed to stderr by
    default) to ``sink`` instead when ``quiet``. The hook is a module global of the parser
    (two bindings of it), swapped under a lock."""
    from pytorch_kinematics.urdf_parser_py import xml_reflection
    from pytorch_kinematics.urdf_parser_py.xml_reflection import core

    with _PARSER_LOCK:
        saved = (xml_reflection.on_error, core.on_error)
        if quiet:
            xml_reflection.on_error = core.on_error = sink.append
        try:
            yield
        finally:
            xml_reflection.on_error, core.on_error = saved


def _build_chain(text: str, quiet: bool, sink: list[str]) -> Chain:
    import pytorch_kinematics as pk

    with _parser_messages(quiet, sink):
        try:
            return pk.build_chain_from_urdf(text)
        except Exception as exc:  # the parser raises assorted errors (lxml, ParseError, KeyError)
            raise InvalidInputError(f"urdf: not a URDF that pytorch_kinematics can read: {exc}") from exc


def _parse_robot(text: str, quiet: bool, sink: list[str]) -> Any:
    """The urdf_parser_py ``Robot`` (links with their collision geometry, joint types)."""
    from pytorch_kinematics.urdf_parser_py.urdf import URDF

    with _parser_messages(quiet, sink):
        return URDF.from_xml_string(text)


def _check_frame(name: str, frame: str | None, frames: list[str]) -> None:
    if frame is not None and frame not in frames:
        shown = ", ".join(frames[:20]) + (f", ... ({len(frames)} frames)" if len(frames) > 20 else "")
        raise InvalidInputError(f"{name} {frame!r} is not a frame of the URDF; frames: {shown}")


def _serial(chain: Chain, end_frame: str, root_frame: str | None) -> SerialChain:
    import pytorch_kinematics as pk

    frames = chain.get_frame_names(exclude_fixed=False)
    _check_frame("end_frame", end_frame, frames)
    _check_frame("root_frame", root_frame, frames)
    try:
        return pk.SerialChain(chain, end_frame, root_frame or "")
    except KeyError:
        raise InvalidInputError(f"end_frame {end_frame!r} is not below root_frame {root_frame!r}") from None


def load_chain(
    urdf: str | os.PathLike | bytes | None,
    end_frame: str,
    *,
    root_frame: str | None = None,
    quiet: bool = True,
    dtype: torch.dtype | None = None,
    device: torch.device | str | None = None,
) -> SerialChain:
    """A ``pytorch_kinematics.SerialChain`` from ``root_frame`` (default: the URDF's root link) to
    ``end_frame`` (a link name) of ``urdf`` (see :func:`read_urdf`; None: the shipped robot).

    Its joints are the non-fixed joints on the path, in order; ``chain.forward_kinematics(th)``
    takes ``(B, n)`` joint values and returns a ``Transform3d`` of the end frame in the root
    frame. With ``quiet`` the parser's "Unknown tag" messages (tags that kinematics ignores, such
    as ``<transmission>`` details) are dropped instead of printed to stderr.
    ``dtype`` (default: torch's default) and ``device`` (default: CPU) are those of the chain.
    """
    chain = _build_chain(read_urdf(urdf), quiet, [])
    serial = _serial(chain, end_frame, root_frame)
    return serial.to(dtype=dtype or torch.get_default_dtype(), device=torch.device(device or "cpu"))


def head_chain(urdf: str | os.PathLike | bytes | None = None, head_frame: str = "Head", **kwargs: Any) -> SerialChain:
    """:func:`load_chain` from the URDF's root to the head frame (``"Head"`` in Pepper's URDF and
    in the shipped one, whose joints are ``HeadYaw``, ``HeadPitch``); kwargs go to
    :func:`load_chain`."""
    return load_chain(urdf, head_frame, **kwargs)


@dataclass(frozen=True)
class Footprint:
    """Floor projection of a robot's collision geometry, in the base frame (metres).

    ``x_min .. x_max`` (``depth``) is along the base's forward axis, ``y_min .. y_max``
    (``width``) to its left; ``height`` is the top of the collision geometry above the floor.
    ``inscribed_radius`` is the largest circle about the base frame's origin inside the rectangle
    (0 if the origin lies outside it), ``circumscribed_radius`` the smallest about the origin that
    contains it (its farthest corner): planners inflate obstacles by one of the two.
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float
    height: float

    @property
    def width(self) -> float:
        return self.y_max - self.y_min

    @property
    def depth(self) -> float:
        return self.x_max - self.x_min

    @property
    def inscribed_radius(self) -> float:
        return max(0.0, min(self.x_max, -self.x_min, self.y_max, -self.y_min))

    @property
    def circumscribed_radius(self) -> float:
        return math.hypot(max(abs(self.x_min), abs(self.x_max)), max(abs(self.y_min), abs(self.y_max)))

    def corners(self, dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> torch.Tensor:
        """The rectangle's corners (4, 2), counter-clockwise from rear right, in the base frame."""
        return torch.tensor([[self.x_min, self.y_min], [self.x_max, self.y_min], [self.x_max, self.y_max],
                             [self.x_min, self.y_max]], dtype=dtype or torch.get_default_dtype(), device=device)


def _rpy_matrix(rpy) -> torch.Tensor:
    """URDF fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll), float64."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return torch.tensor([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                         [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                         [-sp, cp * sr, cp * cr]], dtype=torch.float64)


def _half_extents(geometry, rot: torch.Tensor, link: str) -> torch.Tensor:
    """Half-extents (3,) of the axis-aligned box around a primitive rotated by ``rot``."""
    kind = type(geometry).__name__
    if kind == "Box":
        return rot.abs() @ (torch.tensor([float(v) for v in geometry.size], dtype=torch.float64) / 2)
    if kind == "Sphere":
        return torch.full((3,), float(geometry.radius), dtype=torch.float64)
    if kind in ("Cylinder", "Capsule"):  # axis along the local z
        a = rot[:, 2].abs()
        r, half = float(geometry.radius), float(geometry.length) / 2
        radial = r * torch.sqrt((1 - a * a).clamp(min=0))
        return (r if kind == "Capsule" else radial) + half * a
    raise InvalidInputError(
        f"urdf: link {link!r} has {kind.lower()} collision geometry; footprint() needs box, cylinder, "
        "sphere or capsule collisions (meshes are not read)")


class RobotModel:
    """A mobile robot's base footprint and head frame, from a URDF (decision 14).

    Args:
        urdf: path or URDF text (see :func:`read_urdf`); None loads the shipped Pepper-sized robot
            (``torchprox/data/robot.urdf``: 1.21 m tall, 0.48 m wide, 0.425 m deep, Pepper's head
            joints). Pepper's full URDF works as well (``footprint()`` aside: its collisions are
            meshes).
        head_frame: the link whose frame is "the head" (default ``"Head"``, as in Pepper). The
            chain from the URDF's root to it must have exactly two non-fixed joints, yaw then
            pitch, both revolute.
        base_frame: the frame the base pose places on the floor; default ``"base_footprint"`` when
            the URDF has one (REP 120, Pepper), else the root link. Its pose relative to the root
            is read at zero angles of all joints (for Pepper: legs straight).
        quiet: drop the URDF parser's "Unknown tag" messages (kept in :attr:`parser_messages`)
            instead of printing them to stderr.
        dtype, device: of the computations (default: torch's default dtype, CPU). Inputs of any
            float dtype and any device are cast to these.

    Methods take a base pose ``(..., 3)`` ``[x m, y m, yaw rad]`` and broadcast it against the
    other arguments' leading dimensions; results are differentiable torch tensors. Head angles
    ``(..., 2)`` are ``[yaw, pitch]`` in the order of :attr:`head_joint_names` and must lie within
    the URDF's joint limits (:attr:`head_limits`); a positive pitch looks down (Pepper).
    """

    def __init__(
        self,
        urdf: str | os.PathLike | bytes | None = None,
        *,
        head_frame: str = "Head",
        base_frame: str | None = None,
        quiet: bool = True,
        dtype: torch.dtype | None = None,
        device: torch.device | str | None = None,
    ) -> None:
        text = read_urdf(urdf)
        messages: list[str] = []
        chain = _build_chain(text, quiet, messages)
        self._robot = _parse_robot(text, True, [])  # same text: its messages are already in `messages`
        self.parser_messages: tuple[str, ...] = tuple(messages)
        frames = chain.get_frame_names(exclude_fixed=False)  # depth-first, the root first
        if base_frame is None:
            base_frame = "base_footprint" if "base_footprint" in frames else frames[0]
        _check_frame("head_frame", head_frame, frames)
        _check_frame("base_frame", base_frame, frames)
        self.head_frame, self.base_frame, self.root_frame = head_frame, base_frame, frames[0]

        self._head = _serial(chain, head_frame, None)
        joints = self._head.get_joints()
        if len(joints) != 2 or any(j.joint_type != "revolute" for j in joints):
            got = [(j.name, j.joint_type) for j in joints]
            raise InvalidInputError(
                f"head_frame {head_frame!r}: the chain from {frames[0]!r} must have exactly two revolute joints "
                f"(yaw, pitch), got {got}")
        self.head_joint_names: tuple[str, str] = (joints[0].name, joints[1].name)
        joint_types = {j.name: j.type for j in self._robot.joints}
        limits = []
        for j in joints:
            if joint_types.get(j.name) == "continuous" or j.limits is None:
                limits.append((-math.inf, math.inf))
            else:
                limits.append((float(j.limits[0]), float(j.limits[1])))
        self._limits64 = torch.tensor(limits, dtype=torch.float64)

        # Poses of every frame in the root frame at zero joint angles, in float64.
        chain64 = chain.to(dtype=torch.float64)
        t0 = chain64.forward_kinematics_tensor(torch.zeros(1, chain64.n_joints, dtype=torch.float64))[:, 0]
        self._zero_poses = {chain64.idx_to_frame[i]: t0[i] for i in range(t0.shape[0])}
        self._base_from_root64 = torch.linalg.inv(self._zero_poses[base_frame])

        head64 = self._head.to(dtype=torch.float64)
        frames_zero = head64.forward_kinematics_tensor(torch.zeros(1, 2, dtype=torch.float64))[:, 0]
        self._head_idx = head64.frame_to_idx[head_frame]
        self._head_zero64 = self._base_from_root64 @ frames_zero[self._head_idx]
        dof_frames = [head64.frame_to_idx[n] for n in head64.get_frame_names(exclude_fixed=True)]
        self._gaze_problem = self._check_gaze_geometry(
            [self._base_from_root64 @ frames_zero[i] for i in dof_frames], head64.axes.clone())
        self._footprint: Footprint | None = None
        self.dtype: torch.dtype = torch.float64
        self.device: torch.device = torch.device("cpu")
        self.to(dtype=dtype or torch.get_default_dtype(), device=device or "cpu")

    # ------------------------------------------------------------------ set-up
    def _check_gaze_geometry(self, dof_poses: list[torch.Tensor], axes: torch.Tensor) -> str | None:
        """None when :meth:`gaze_angles`' closed form holds: at zero angles the yaw axis is the
        base's +z through the head origin, the pitch axis the base's +y through it, and the head's
        forward axis the base's +x. Otherwise the reason."""
        head = self._head_zero64
        pivot = head[:3, 3]
        yaw_axis = dof_poses[0][:3, :3] @ axes[0]
        pitch_axis = dof_poses[1][:3, :3] @ axes[1]
        e = torch.eye(3, dtype=torch.float64)
        checks = [
            (torch.allclose(yaw_axis, e[2], atol=_TOL), f"the {self.head_joint_names[0]} axis is not the base's +z"),
            (torch.allclose(pitch_axis, e[1], atol=_TOL),
             f"the {self.head_joint_names[1]} axis is not the base's +y at zero yaw"),
            (torch.allclose(head[:3, 0], e[0], atol=_TOL),
             "the head frame's x axis is not the base's +x at zero angles"),
            (bool((dof_poses[0][:2, 3] - pivot[:2]).abs().max() < _TOL),
             f"the {self.head_joint_names[0]} axis does not pass through the head frame's origin"),
            (bool((dof_poses[1][:3, 3] - pivot).abs().max() < _TOL),
             f"the {self.head_joint_names[1]} axis does not pass through the head frame's origin"),
        ]
        return next((why for ok, why in checks if not ok), None)

    def to(self, dtype: torch.dtype | None = None, device: torch.device | str | None = None) -> RobotModel:
        """Move the model to ``dtype`` (a floating dtype) and/or ``device``, in place; returns self."""
        dtype = dtype or self.dtype
        if not (isinstance(dtype, torch.dtype) and dtype.is_floating_point):
            raise InvalidInputError(f"dtype must be a floating-point torch.dtype, got {dtype}")
        device = torch.device(device) if device is not None else self.device
        self.dtype, self.device = dtype, device
        self._head.to(dtype=dtype, device=device)
        self._base_from_root = self._base_from_root64.to(dtype=dtype, device=device)
        self._head_zero = self._head_zero64.to(dtype=dtype, device=device)
        self._limits = self._limits64.to(dtype=dtype, device=device)
        return self

    def __repr__(self) -> str:
        return (f"RobotModel(robot={self._robot.name!r}, base_frame={self.base_frame!r}, "
                f"head_frame={self.head_frame!r}, "
                f"head_joints={self.head_joint_names}, dtype={self.dtype}, device={self.device})")

    # ------------------------------------------------------------- properties
    @property
    def chain(self) -> SerialChain:
        """The ``pytorch_kinematics.SerialChain`` from the URDF's root to the head frame."""
        return self._head

    @property
    def head_limits(self) -> torch.Tensor:
        """Joint limits (2, 2) ``[[yaw_lo, yaw_hi], [pitch_lo, pitch_hi]]`` rad, from the URDF."""
        return self._limits.clone()

    @property
    def head_height(self) -> float:
        """Height (m) of the head frame's origin above the floor (the base frame) at zero angles."""
        return float(self._head_zero64[2, 3])

    def frame_pose(self, frame: str) -> torch.Tensor:
        """Pose (4, 4) of any URDF frame in the base frame at zero joint angles (float64)."""
        _check_frame("frame", frame, list(self._zero_poses))
        return self._base_from_root64 @ self._zero_poses[frame]

    def footprint(self) -> Footprint:
        """The :class:`Footprint`: the floor projection, in the base frame, of the bounding boxes
        of every link's collision geometry (boxes, cylinders, spheres, capsules) at zero joint
        angles, and the top of that geometry. Raises :class:`InvalidInputError` for mesh
        collisions (Pepper's URDF) or a URDF without collision geometry."""
        if self._footprint is None:
            lo = torch.full((3,), math.inf, dtype=torch.float64)
            hi = -lo
            for link in self._robot.links:
                for col in link.collisions:
                    if col.geometry is None or link.name not in self._zero_poses:
                        continue
                    pose = self._base_from_root64 @ self._zero_poses[link.name]
                    local = torch.eye(4, dtype=torch.float64)
                    if col.origin is not None:
                        local[:3, :3] = _rpy_matrix(col.origin.rpy)
                        local[:3, 3] = torch.tensor([float(v) for v in col.origin.xyz], dtype=torch.float64)
                    pose = pose @ local
                    half = _half_extents(col.geometry, pose[:3, :3], link.name)
                    lo, hi = torch.minimum(lo, pose[:3, 3] - half), torch.maximum(hi, pose[:3, 3] + half)
            if not bool(torch.isfinite(lo).all()):
                raise InvalidInputError("urdf: no collision geometry to take the footprint from")
            self._footprint = Footprint(float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1]), float(hi[2]))
        return self._footprint

    # --------------------------------------------------------------- kinematics
    def _tensor(self, name: str, value, size: int, what: str) -> torch.Tensor:
        t = as_float_tensor(name, value, self.dtype, self.device)
        check_last_dim(name, t, size, what)
        check_finite(name, t)
        return t

    def _head_angles(self, head_angles) -> torch.Tensor:
        a = self._tensor("head_angles", head_angles, 2, "yaw rad, pitch rad")
        for i, joint in enumerate(self.head_joint_names):
            lo, hi = (float(v) for v in self._limits64[i])
            check_range(f"head_angles[..., {i}] ({joint})", a[..., i],
                        None if math.isinf(lo) else lo - _TOL, None if math.isinf(hi) else hi + _TOL, " rad")
        return a

    @staticmethod
    def _lead(**shapes: torch.Size) -> torch.Size:
        try:
            return torch.broadcast_shapes(*shapes.values())
        except RuntimeError:
            shown = ", ".join(f"{n} {tuple(s)}" for n, s in shapes.items())
            raise InvalidInputError(f"leading dimensions do not broadcast: {shown}") from None

    def _head_in_base(self, head_angles: torch.Tensor, lead: torch.Size) -> torch.Tensor:
        """Head frame in the base frame (*lead, 4, 4). Standard autograd through the kinematics
        (``analytical_grad=False``), so higher-order gradients work too."""
        th = head_angles.expand(*lead, 2).reshape(-1, 2)
        fk = self._head.forward_kinematics_tensor(th, analytical_grad=False)[self._head_idx]
        return (self._base_from_root @ fk).reshape(*lead, 4, 4)

    @staticmethod
    def _planar(base: torch.Tensor) -> torch.Tensor:
        """World -> base transform (..., 4, 4) of a base pose (..., 3)."""
        x, y, yaw = base.unbind(-1)
        c, s = torch.cos(yaw), torch.sin(yaw)
        one, zero = torch.ones_like(x), torch.zeros_like(x)
        rows = [c, -s, zero, x, s, c, zero, y, zero, zero, one, zero, zero, zero, zero, one]
        return torch.stack(rows, dim=-1).reshape(*base.shape[:-1], 4, 4)

    def head_pose(self, base_pose, head_angles=None) -> torch.Tensor:
        """World pose (..., 4, 4) of the head frame: ``planar(base_pose) @ T_base_head(head_angles)``.

        ``base_pose`` (..., 3) ``[x m, y m, yaw rad]``; ``head_angles`` (..., 2) ``[yaw, pitch]``
        rad within the joint limits, zeros when None. The columns of the rotation are the head's
        forward (x), left (y) and up (z) axes in the world; the last column its origin (m).
        """
        base = self._tensor("base_pose", base_pose, 3, "x m, y m, yaw rad")
        if head_angles is None:
            lead = base.shape[:-1]
            local = self._head_zero.expand(*lead, 4, 4)
        else:
            angles = self._head_angles(head_angles)
            lead = self._lead(base_pose=base.shape[:-1], head_angles=angles.shape[:-1])
            local = self._head_in_base(angles, lead)
            base = base.expand(*lead, 3)
        return self._planar(base) @ local

    def head_floor_position(self, base_pose, head_angles=None) -> torch.Tensor:
        """Floor point (..., 2) ``[x m, y m]`` under the head frame's origin: the ``robot``
        argument of :class:`~torchprox.SocialModel` (decision 14). For Pepper-like heads it
        does not depend on the head angles (the origin is on both head axes)."""
        return self.head_pose(base_pose, head_angles)[..., :2, 3]

    def start_head_position(self, scenario) -> torch.Tensor:
        """The floor point under the head frame with the base at a scenario's start (decision
        14): where the perception range of the scenario's first map is measured from.

        Args:
            scenario: a :class:`~torchprox.scenarios.Scenario` (or anything with ``start``, a
                pair (x m, y m), and ``yaw``, rad).

        Returns:
            (2,) floor point (x, y) m of the head frame with the base at ``scenario.start``
            facing ``scenario.yaw``, zero head angles: :meth:`head_floor_position` of the base pose
            ``[x, y, yaw]`` built in float64, in this model's dtype and device.

        Raises:
            InvalidInputError: a non-finite start or yaw.
        """
        return self.head_floor_position(torch.tensor([*scenario.start, scenario.yaw], dtype=torch.float64))

    def distance_to(self, base_pose, target_xy) -> torch.Tensor:
        """Floor distance (...,) m from the head's floor point (zero head angles) to
        ``target_xy`` (..., 2) m: the perception range ``r_d`` of decision 14."""
        head = self.head_floor_position(base_pose)
        target = self._tensor("target_xy", target_xy, 2, "x m, y m")
        self._lead(base_pose=head.shape[:-1], target_xy=target.shape[:-1])
        return torch.linalg.vector_norm(target - head, dim=-1)

    def gaze_angles(self, base_pose, target_xy, face_height=DEFAULT_FACE_HEIGHT) -> torch.Tensor:
        """Head angles (..., 2) ``[yaw, pitch]`` rad that point the head frame's forward (x) axis
        at a face ``face_height`` m (default :data:`DEFAULT_FACE_HEIGHT` = 1.6 m) above the floor
        point ``target_xy`` (..., 2) m, each clipped to its joint limits (so a person behind the
        robot gets the yaw limit on their side, a close face the upward pitch limit).

        Closed form: yaw is the bearing of the target from the head's floor point in the base
        frame, pitch ``-atan2(face_height - head_height, horizontal distance)``. It holds for heads
        like Pepper's (yaw about the vertical, then pitch, both axes through the head frame's
        origin); :class:`~torchprox.errors.TorchproxError` otherwise. The direction is from the
        head frame's origin, not from a camera. At the head's own floor point the yaw is 0 and
        its gradient undefined.
        """
        if self._gaze_problem is not None:
            raise TorchproxError(f"gaze_angles needs a Pepper-like head: {self._gaze_problem}")
        base = self._tensor("base_pose", base_pose, 3, "x m, y m, yaw rad")
        target = self._tensor("target_xy", target_xy, 2, "x m, y m")
        face = as_float_tensor("face_height", face_height, self.dtype, self.device)
        check_range("face_height", face, 0.0, None, " m")
        self._lead(base_pose=base.shape[:-1], target_xy=target.shape[:-1], face_height=face.shape)
        x, y, yaw = base.unbind(-1)
        c, s = torch.cos(yaw), torch.sin(yaw)
        dx, dy = target[..., 0] - x, target[..., 1] - y
        pivot = self._head_zero[:3, 3]
        bx, by = c * dx + s * dy - pivot[0], c * dy - s * dx - pivot[1]  # target from the head, base frame
        head_yaw = torch.atan2(by, bx)
        head_pitch = -torch.atan2(face - pivot[2], torch.hypot(bx, by))
        head_yaw, head_pitch = torch.broadcast_tensors(head_yaw, head_pitch)
        lim = self._limits
        return torch.stack([torch.clamp(head_yaw, lim[0, 0], lim[0, 1]),
                            torch.clamp(head_pitch, lim[1, 0], lim[1, 1])], dim=-1)


@functools.cache
def default_robot() -> RobotModel:
    """The shipped robot (Pepper, :func:`default_urdf_path`) in float64 on the CPU: the robot every
    function that takes ``robot: RobotModel | None`` uses for None.

    One instance, built once and shared by those callers: read it, do not move it in place
    (:meth:`RobotModel.to` changes the object); build ``RobotModel()`` for a copy of your own."""
    return RobotModel(dtype=torch.float64)
