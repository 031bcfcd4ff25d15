"""torchprox.robot: the shipped robot description, its kinematics, and Pepper's full URDF."""

from __future__ import annotations

import contextlib
import io
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchprox.errors import InvalidInputError, TorchproxError
from torchprox.robot import (
    DEFAULT_FACE_HEIGHT,
    Footprint,
    RobotModel,
    default_urdf_path,
    head_chain,
    load_chain,
    read_urdf,
)

# Pepper's full URDF (from its ROS description package) is not shipped: point
# $TORCHPROX_PEPPER_URDF at a copy to check the shipped robot against it.
PEPPER = Path(os.environ.get("TORCHPROX_PEPPER_URDF", "pepper.urdf"))
NO_PEPPER = "set TORCHPROX_PEPPER_URDF to Pepper's URDF (pepper_description) to compare the shipped robot with it"
needs_pepper = pytest.mark.skipif(not PEPPER.is_file(), reason=NO_PEPPER)

# Pepper's published size (SoftBank) and the offsets the shipped URDF takes from pepper.urdf.
HEIGHT, WIDTH, DEPTH = 1.21, 0.48, 0.425
HEAD_XYZ = (-0.038, 0.0, 0.82 + 0.1699)  # torso 0.820 m up, HeadYaw origin torso + (-0.038, 0, 0.1699)
YAW_LIMIT, PITCH_LIMITS = 2.08567, (-0.706858, 0.637045)
F64 = torch.float64


@pytest.fixture(scope="module")
def robot64() -> RobotModel:
    return RobotModel(dtype=F64)


@pytest.fixture(scope="module")
def pepper64() -> RobotModel:
    if not PEPPER.is_file():
        pytest.skip(NO_PEPPER)
    with contextlib.redirect_stderr(io.StringIO()):
        return RobotModel(PEPPER, dtype=F64)


def rot_z(a: float) -> torch.Tensor:
    c, s = math.cos(a), math.sin(a)
    return torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=F64)


def rot_y(a: float) -> torch.Tensor:
    c, s = math.cos(a), math.sin(a)
    return torch.tensor([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]], dtype=F64)


# ---- the shipped description ----

def test_shipped_urdf_loads_quietly(capfd):
    text = read_urdf(None)
    assert default_urdf_path().is_file() and default_urdf_path().read_text(encoding="utf-8") == text
    robot = RobotModel(quiet=False)  # nothing for the parser to complain about
    out, err = capfd.readouterr()
    assert "Unknown" not in out + err and robot.parser_messages == ()
    assert robot.dtype == torch.get_default_dtype() and robot.device == torch.device("cpu")
    assert robot.head_joint_names == ("HeadYaw", "HeadPitch")
    assert (robot.base_frame, robot.root_frame, robot.head_frame) == ("base_footprint", "base_footprint", "Head")
    assert robot.chain.get_joint_parameter_names() == ["HeadYaw", "HeadPitch"]
    assert robot.chain.get_frame_names(exclude_fixed=False) == ["base_footprint", "torso", "Neck", "Head"]
    limits = torch.tensor([[-YAW_LIMIT, YAW_LIMIT], PITCH_LIMITS], dtype=F64)
    torch.testing.assert_close(robot.head_limits.double(), limits)
    # The same robot from a path, from XML text and from bytes.
    for source in (default_urdf_path(), str(default_urdf_path()), text, text.encode()):
        assert RobotModel(source).head_joint_names == ("HeadYaw", "HeadPitch")


def test_footprint_read_from_collision_geometry(robot64):
    fp = robot64.footprint()
    assert isinstance(fp, Footprint)
    assert fp.width == pytest.approx(WIDTH, abs=1e-9) and fp.depth == pytest.approx(DEPTH, abs=1e-9)
    assert fp.height == pytest.approx(HEIGHT, abs=1e-6)  # float32 offsets in pytorch_kinematics' chain
    assert (fp.x_min, fp.x_max, fp.y_min, fp.y_max) == pytest.approx((-DEPTH / 2, DEPTH / 2, -WIDTH / 2, WIDTH / 2))
    assert fp.inscribed_radius == pytest.approx(0.2125)
    assert fp.circumscribed_radius == pytest.approx(math.hypot(WIDTH, DEPTH) / 2)  # 0.3206 m
    assert fp.corners(dtype=F64).shape == (4, 2)
    # The extents come from the URDF, not from constants: a wider base box reads back wider.
    wider = read_urdf(None).replace('box size="0.425 0.48 0.30"', 'box size="0.5 0.6 0.30"')
    assert RobotModel(wider).footprint().width == pytest.approx(0.6)
    assert RobotModel(wider).footprint().depth == pytest.approx(0.5)


def test_head_pose_hand_computed(robot64):
    expected = torch.eye(4, dtype=F64)
    expected[:3, 3] = torch.tensor(HEAD_XYZ, dtype=F64)
    torch.testing.assert_close(robot64.head_pose([0.0, 0.0, 0.0]), expected, atol=1e-7, rtol=0)
    torch.testing.assert_close(robot64.head_pose([0.0, 0.0, 0.0], [0.0, 0.0]), expected, atol=1e-7, rtol=0)
    assert robot64.head_height == pytest.approx(HEAD_XYZ[2], abs=1e-7)

    # Base at (1, 2) facing +y, head yawed 0.3 and pitched -0.2 (up): R = Rz(pi/2) Rz(0.3) Ry(-0.2).
    got = robot64.head_pose([1.0, 2.0, math.pi / 2], [0.3, -0.2])
    torch.testing.assert_close(got[:3, :3], rot_z(math.pi / 2) @ rot_z(0.3) @ rot_y(-0.2), atol=1e-7, rtol=0)
    torch.testing.assert_close(got[:3, 3], torch.tensor([1.0, 2.0 - 0.038, HEAD_XYZ[2]], dtype=F64), atol=1e-7, rtol=0)
    torch.testing.assert_close(got[3], torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=F64))
    # A positive pitch looks down (Pepper's convention).
    assert robot64.head_pose([0.0, 0.0, 0.0], [0.0, 0.5])[2, 0] < 0


def test_batching_and_broadcasting(robot64):
    base = torch.randn(5, 1, 3, dtype=F64)
    angles = torch.rand(4, 2, dtype=F64) * 0.6 - 0.3
    poses = robot64.head_pose(base, angles)
    assert poses.shape == (5, 4, 4, 4)
    torch.testing.assert_close(poses[3, 2], robot64.head_pose(base[3, 0], angles[2]))
    assert robot64.head_floor_position(base).shape == (5, 1, 2)
    assert robot64.head_floor_position(torch.zeros(0, 3), torch.zeros(0, 2)).shape == (0, 2)
    assert robot64.distance_to(base, torch.randn(7, 2, dtype=F64)).shape == (5, 7)
    assert robot64.gaze_angles(base, torch.randn(7, 2, dtype=F64)).shape == (5, 7, 2)
    assert robot64.gaze_angles(base[0, 0], torch.randn(7, 2), face_height=torch.full((7,), 1.2)).shape == (7, 2)


angle = st.floats(-math.pi, math.pi, allow_nan=False)
coord = st.floats(-20.0, 20.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(x=coord, y=coord, yaw=angle, dx=coord, dy=coord, phi=angle,
       head_yaw=st.floats(-YAW_LIMIT, YAW_LIMIT), head_pitch=st.floats(*PITCH_LIMITS))
def test_head_floor_point_moves_with_the_base(robot64, x, y, yaw, dx, dy, phi, head_yaw, head_pitch):
    """A rigid motion g of the floor (rotate by phi, then shift by (dx, dy)) applied to the base
    moves the head's floor point by the same g."""
    head = [head_yaw, head_pitch]
    p = robot64.head_floor_position([x, y, yaw], head)
    c, s = math.cos(phi), math.sin(phi)
    moved_base = [c * x - s * y + dx, s * x + c * y + dy, yaw + phi]
    expected = torch.stack([c * p[0] - s * p[1] + dx, s * p[0] + c * p[1] + dy])
    torch.testing.assert_close(robot64.head_floor_position(moved_base, head), expected, atol=1e-9, rtol=0)
    # The head's floor point is 3.8 cm behind the base centre and independent of the head angles.
    assert float(torch.linalg.vector_norm(p - torch.tensor([x, y], dtype=F64))) == pytest.approx(0.038, abs=1e-7)
    torch.testing.assert_close(p, robot64.head_floor_position([x, y, yaw]), atol=1e-9, rtol=0)


def test_distance_to_is_from_the_head_floor_point(robot64):
    base = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, math.pi]], dtype=F64)
    d = robot64.distance_to(base, torch.tensor([2.0, 0.0], dtype=F64))
    torch.testing.assert_close(d, torch.tensor([2.038, math.hypot(1.0 - 0.038, 1.0)], dtype=F64), atol=1e-7, rtol=0)


def _aim_error(robot: RobotModel, base, target, face) -> torch.Tensor:
    """Angle (rad) between the head's forward axis, after gaze_angles, and the line from the
    head frame's origin to the face."""
    pose = robot.head_pose(base, robot.gaze_angles(base, target, face))
    to_face = torch.cat([target, face[..., None]], dim=-1) - pose[..., :3, 3]
    cos = (pose[..., :3, 0] * to_face).sum(-1) / torch.linalg.vector_norm(to_face, dim=-1)
    return torch.acos(cos.clamp(-1.0, 1.0))


def test_gaze_points_the_head_at_the_face(robot64):
    g = torch.Generator().manual_seed(7)
    n = 4000
    base = torch.cat([torch.rand(n, 2, generator=g) * 10 - 5, torch.rand(n, 1, generator=g) * 2 * math.pi - math.pi],
                     -1).double()
    target = (torch.rand(n, 2, generator=g) * 10 - 5).double()
    face = (torch.rand(n, generator=g) * 1.0 + 1.0).double()
    angles = robot64.gaze_angles(base, target, face)
    lim = robot64.head_limits
    assert bool((angles >= lim[:, 0]).all() and (angles <= lim[:, 1]).all())  # clipped to the URDF's limits
    inside = ((angles > lim[:, 0] + 1e-9) & (angles < lim[:, 1] - 1e-9)).all(-1)
    assert int(inside.sum()) > n // 3 and int((~inside).sum()) > n // 10  # both cases are exercised
    err = _aim_error(robot64, base, target, face)
    assert float(err[inside].max()) < 1e-6
    # Default face height; a person straight ahead, far away: yaw 0, a small upward (negative) pitch.
    far = robot64.gaze_angles([0.0, 0.0, 0.0], [10.0 - 0.038, 0.0])
    expected = torch.tensor([0.0, -math.atan2(DEFAULT_FACE_HEIGHT - HEAD_XYZ[2], 10.0)], dtype=F64)
    torch.testing.assert_close(far, expected)


def test_gaze_limits(robot64):
    # Behind on the left/right: the yaw limit on that side; at the robot's feet: the pitch limits.
    behind = robot64.gaze_angles([0.0, 0.0, 0.0], torch.tensor([[-3.0, 0.2], [-3.0, -0.2]], dtype=F64))
    torch.testing.assert_close(behind[:, 0], torch.tensor([YAW_LIMIT, -YAW_LIMIT], dtype=F64))
    up_close = robot64.gaze_angles([0.0, 0.0, 0.0], [0.3, 0.0])  # 1.6 m face 34 cm away: beyond the look-up limit
    assert float(up_close[1]) == pytest.approx(PITCH_LIMITS[0])
    floor = robot64.gaze_angles([0.0, 0.0, 0.0], [0.3, 0.0], face_height=0.0)  # look at the floor: down limit
    assert float(floor[1]) == pytest.approx(PITCH_LIMITS[1])


def test_gradients(robot64):
    g = torch.Generator().manual_seed(3)
    base = torch.rand(4, 3, generator=g, dtype=F64, requires_grad=True)
    angles = (torch.rand(4, 2, generator=g, dtype=F64) * 0.8 - 0.4).requires_grad_()
    target = (torch.rand(4, 2, generator=g, dtype=F64) * 4 + 1).requires_grad_()
    assert torch.autograd.gradcheck(robot64.head_floor_position, (base, angles))
    assert torch.autograd.gradcheck(robot64.head_pose, (base, angles))
    assert torch.autograd.gradgradcheck(robot64.head_pose, (base, angles))  # standard autograd, second order too
    assert torch.autograd.gradcheck(robot64.distance_to, (base, target))
    assert torch.autograd.gradcheck(robot64.gaze_angles, (base, target))
    # Gradients reach float32 inputs of a float32 model as well.
    robot32 = RobotModel()
    b32 = torch.zeros(3, requires_grad=True)
    robot32.distance_to(b32, [2.0, 0.0]).backward()
    assert b32.grad is not None and torch.isfinite(b32.grad).all() and b32.grad[0] < 0


def test_dtype_and_device_handling():
    robot = RobotModel(dtype=torch.float32)
    out = robot.head_pose(torch.zeros(3, dtype=F64), torch.zeros(2, dtype=F64))  # inputs are cast
    assert out.dtype == torch.float32
    assert robot.to(dtype=F64) is robot and robot.head_pose([0.0, 0.0, 0.0]).dtype == F64
    assert robot.gaze_angles([0.0, 0.0, 0.0], [1.0, 0.0]).dtype == F64
    assert load_chain(None, "Head", dtype=F64).dtype == F64
    with pytest.raises(InvalidInputError, match="dtype"):
        robot.to(dtype=torch.int64)


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device on this machine")
def test_cuda_matches_cpu(robot64):
    gpu = RobotModel(dtype=F64, device="cuda")
    base, angles = torch.randn(100, 3, dtype=F64), torch.rand(100, 2, dtype=F64) * 0.6 - 0.3
    out = gpu.head_pose(base, angles)  # CPU inputs are moved
    assert out.device.type == "cuda"
    torch.testing.assert_close(out.cpu(), robot64.head_pose(base, angles))
    torch.testing.assert_close(gpu.gaze_angles(base, angles).cpu(), robot64.gaze_angles(base, angles))


def test_input_validation(robot64):
    with pytest.raises(InvalidInputError, match=r"base_pose must have shape \(\.\.\., 3\)"):
        robot64.head_pose([0.0, 0.0])
    with pytest.raises(InvalidInputError, match="base_pose contains NaN"):
        robot64.head_floor_position([0.0, math.nan, 0.0])
    with pytest.raises(InvalidInputError, match="base_pose must be a floating-point tensor"):
        robot64.head_pose(torch.zeros(3, dtype=torch.int64))
    with pytest.raises(InvalidInputError, match=r"head_angles\[\.\.\., 0\] \(HeadYaw\) must be <="):
        robot64.head_pose([0.0, 0.0, 0.0], [30.0, 0.0])  # degrees by mistake
    with pytest.raises(InvalidInputError, match=r"head_angles\[\.\.\., 1\] \(HeadPitch\) must be >="):
        robot64.head_pose([0.0, 0.0, 0.0], [0.0, -1.0])
    with pytest.raises(InvalidInputError, match="head_angles must have shape"):
        robot64.head_pose([0.0, 0.0, 0.0], [0.0])
    with pytest.raises(InvalidInputError, match="do not broadcast"):
        robot64.head_pose(torch.zeros(3, 3), torch.zeros(2, 2))
    with pytest.raises(InvalidInputError, match="target_xy"):
        robot64.distance_to([0.0, 0.0, 0.0], [1.0, 2.0, 3.0])
    with pytest.raises(InvalidInputError, match="do not broadcast"):
        robot64.distance_to(torch.zeros(3, 3), torch.zeros(2, 2))
    with pytest.raises(InvalidInputError, match="face_height must be >= 0"):
        robot64.gaze_angles([0.0, 0.0, 0.0], [1.0, 0.0], face_height=-1.0)
    with pytest.raises(InvalidInputError, match="head_frame 'Skull' is not a frame"):
        RobotModel(head_frame="Skull")
    with pytest.raises(InvalidInputError, match="exactly two revolute joints"):
        RobotModel(head_frame="Neck")
    with pytest.raises(InvalidInputError, match="base_frame"):
        RobotModel(base_frame="odom")
    with pytest.raises(InvalidInputError, match="urdf: cannot read"):
        RobotModel("/nonexistent/robot.urdf")
    with pytest.raises(InvalidInputError, match="urdf: not a URDF"):
        RobotModel("<robot name='broken'><link name='a'/>")
    with pytest.raises(InvalidInputError, match="urdf must be"):
        RobotModel(3.5)
    with pytest.raises(InvalidInputError, match="end_frame 'Nose'"):
        load_chain(None, "Nose")
    assert issubclass(InvalidInputError, ValueError)


def test_gaze_refuses_heads_it_cannot_solve():
    # Move HeadPitch 5 cm forward of the yaw axis: the closed form no longer points the head exactly.
    text = read_urdf(None).replace('<origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>',
                                   '<origin xyz="0.05 0 0" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>')
    robot = RobotModel(text)
    robot.head_pose([0.0, 0.0, 0.0], [0.1, 0.1])  # kinematics still fine
    with pytest.raises(TorchproxError, match="HeadYaw axis does not pass through"):
        robot.gaze_angles([0.0, 0.0, 0.0], [1.0, 0.0])


def test_import_is_light():
    """``import torchprox.robot`` does not import pytorch_kinematics (imported on first use)."""
    code = "import sys, torchprox.robot; assert 'pytorch_kinematics' not in sys.modules, 'eager import'"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_social_model_takes_the_head_floor_point(robot64):
    import torchprox as tp

    model = tp.SocialModel.from_preset("thesis-truth", dtype=F64)
    people = torch.tensor([[1.0, 0.5, 0.0, 0.0, math.pi, 1.0, 0.2]], dtype=F64)
    points = torch.tensor([[0.5, 0.5], [2.0, 0.5]], dtype=F64)
    base = torch.zeros(3, dtype=F64, requires_grad=True)
    cost = model(people, points, robot64.head_floor_position(base))
    assert cost.shape == (2,) and torch.isfinite(cost).all()


# ---- Pepper's full description ----

@needs_pepper
def test_pepper_head_chain(capsys):
    chain = head_chain(PEPPER, dtype=F64)  # quiet: no "Unknown tag" lines
    assert "Unknown tag" not in capsys.readouterr().err
    assert chain.get_joint_parameter_names() == ["HeadYaw", "HeadPitch"]
    assert chain.get_frame_names(exclude_fixed=False) == ["base_link", "torso", "Neck", "Head"]

    # Pepper's root (base_link) is the torso; the floor frame base_footprint hangs below the legs.
    head = chain.forward_kinematics(torch.zeros(1, 2, dtype=F64)).get_matrix()[0]
    floor = load_chain(PEPPER, "base_footprint", dtype=F64)
    assert floor.get_joint_parameter_names() == ["HipRoll", "HipPitch", "KneePitch"]
    floor_z = float(floor.forward_kinematics(torch.zeros(1, 3, dtype=F64)).get_matrix()[0, 2, 3])
    head_height = float(head[2, 3]) - floor_z
    top = load_chain(PEPPER, "HeadTouchMiddle_frame", dtype=F64)  # the sensor on top of the head
    top_height = float(top.forward_kinematics(torch.zeros(1, 2, dtype=F64)).get_matrix()[0, 2, 3]) - floor_z
    print(f"Pepper at zero angles: Head frame {head_height:.4f} m above the floor, head top {top_height:.4f} m "
          f"(published height {HEIGHT} m)")
    assert 0.9 < head_height < 1.1
    assert top_height == pytest.approx(HEIGHT, abs=0.02)


@needs_pepper
def test_pepper_parser_messages_are_quiet_on_request(capfd):
    RobotModel(PEPPER, quiet=False)
    assert "Unknown tag" in capfd.readouterr().err
    quiet = RobotModel(PEPPER)
    assert capfd.readouterr().err == ""
    assert quiet.parser_messages and all("Unknown tag" in m for m in quiet.parser_messages)


@needs_pepper
def test_shipped_robot_matches_pepper(robot64, pepper64):
    assert pepper64.head_joint_names == robot64.head_joint_names
    assert pepper64.base_frame == "base_footprint" and pepper64.root_frame == "base_link"
    torch.testing.assert_close(pepper64.head_limits, robot64.head_limits)
    # Head frames (in each robot's base_footprint) at zero angles: within a few cm (here 2e-5 m).
    zero = [0.0, 0.0, 0.0]
    gap = float(torch.linalg.vector_norm(pepper64.head_pose(zero)[:3, 3] - robot64.head_pose(zero)[:3, 3]))
    print(f"head frame gap shipped vs Pepper: {gap:.2e} m; Pepper head frame at {pepper64.head_height:.4f} m")
    assert gap < 0.03
    # Same head joints, so the same head poses, floor points and gaze everywhere.
    g = torch.Generator().manual_seed(11)
    base = (torch.rand(50, 3, generator=g, dtype=F64) - 0.5) * 6
    angles = torch.rand(50, 2, generator=g, dtype=F64) * 1.2 - 0.6
    torch.testing.assert_close(pepper64.head_pose(base, angles), robot64.head_pose(base, angles), atol=1e-4, rtol=0)
    target = (torch.rand(50, 2, generator=g, dtype=F64) - 0.5) * 8
    torch.testing.assert_close(pepper64.gaze_angles(base, target), robot64.gaze_angles(base, target), atol=1e-4, rtol=0)
    # Pepper's shipped top camera frame is where the shipped description puts it.
    camera = [r.frame_pose("CameraTop_frame")[:3, 3] for r in (pepper64, robot64)]
    torch.testing.assert_close(*camera, atol=1e-4, rtol=0)
    # Pepper's collisions are meshes: no footprint from them.
    with pytest.raises(InvalidInputError, match="mesh collision geometry"):
        pepper64.footprint()


def test_start_head_position_is_the_head_floor_point_at_the_start(robot64):
    from torchprox.scenarios import builtin_scenario

    for name in ("demo", "learning", "approach-1"):
        s = builtin_scenario(name)
        head = robot64.start_head_position(s)
        assert head.shape == (2,) and head.dtype == F64
        assert torch.equal(head, robot64.head_floor_position(torch.tensor([*s.start, s.yaw], dtype=F64)))
        back = torch.tensor([math.cos(s.yaw), math.sin(s.yaw)], dtype=F64) * HEAD_XYZ[0]
        torch.testing.assert_close(head, torch.tensor(s.start, dtype=F64) + back, atol=1e-6, rtol=0)  # 3.8 cm behind
