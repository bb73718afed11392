"""Camera calibration: where a camera is, found by moving a ChArUco board in front of it.

Two mounts (``hardware/camera_calibration.py`` says what the result means):

- **eye-to-hand** (``camera``, fixed over the table): the board is on the hand
  (``BOARDS["hand"]``); the arm shows it to the camera from ``N`` poses around a pose where it
  faces a camera in front of the table and above it. Per pose ``cam_T_board = cam_T_base .
  base_T_tcp . tcp_T_board``: OpenCV's robot-world/hand-eye solver
  (``cv2.calibrateRobotWorldHandEye``) gives ``cam_T_base`` and ``tcp_T_board`` together.
- **eye-in-hand** (``wrist_camera``): the board lies on the table (``BOARDS["table"]``); the
  arm looks at it from ``N`` poses around one above it, the camera assumed to look along the
  TCP's approach axis. Per pose ``cam_T_board = cam_T_tcp . tcp_T_base . base_T_board``:
  ``cv2.calibrateHandEye`` gives ``tcp_T_cam``.

Each pose is planned in joint space (``behaviors.grasp.ik``: reachable, the arm clear of
itself and of the table), driven through the HAL at the profile's reduced speed, and waited on
(``motion_progress``, then the arm at rest). The board is found with
``cv2.aruco.CharucoDetector``, its pose per image with ``cv2.solvePnP`` on the camera's own
intrinsics. The solver's answer is then refined by least squares on every corner of every
image (reprojection error in pixels), which the closed-form solvers do not minimise.

Residuals: the corners' reprojection RMS (px) and, per pose, how far the board the solution
predicts is from the board ``solvePnP`` saw (RMS over the poses, mm and degrees). In the
simulation the result is also scored against the camera's true pose.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from hardware.camera_calibration import BOARDS, CameraCalibration, CharucoSpec
from hardware.interfaces import MotionStatus

MOUNTS = {"camera": "eye_to_hand", "wrist_camera": "eye_in_hand"}
BOARD_OF = {"eye_to_hand": "hand", "eye_in_hand": "table"}
DEFAULT_POSES = 15
MIN_POSES = 4  # the board seen in fewer: no calibration (three motions, two rotation axes)
MIN_CORNERS = 8  # ChArUco corners for a board pose
MOVE_TIMEOUT_S = 20.0
SETTLE_SPEED_MPS = 0.002
SETTLE_S = 0.3
SAMPLE_TRIES = 400  # candidate poses per pose before giving up on finding one

# Where the poses are spread, per mount: the centre the board is shown from, position offsets
# up to OFFSET_M (x, y, z) and turns of TURN_DEG (at least, at most) about a random axis.
# eye-to-hand: the hand's board (its face along the TCP's x) 0.6 m in front of a camera
# above the far edge of the table looking down at its middle, the fingers pointing forward
# and down. eye-in-hand: the hand 0.3 m above the table's board, pointing down.
_X, _Z = np.array([0.6, 0.0, 0.8]), np.array([0.8, 0.0, -0.6])
CENTRES = {
    "eye_to_hand": np.array([[_X[0], 0.0, _Z[0], 0.62], [0.0, -1.0, 0.0, 0.0],
                             [_X[2], 0.0, _Z[2], 0.24], [0.0, 0.0, 0.0, 1.0]]),
    "eye_in_hand": np.array([[1.0, 0.0, 0.0, 0.45], [0.0, -1.0, 0.0, 0.0],
                             [0.0, 0.0, -1.0, 0.30], [0.0, 0.0, 0.0, 1.0]]),
}
OFFSET_M = {"eye_to_hand": (0.08, 0.10, 0.06), "eye_in_hand": (0.08, 0.10, 0.06)}
TURN_DEG = {"eye_to_hand": (10.0, 30.0), "eye_in_hand": (10.0, 30.0)}
MIN_TCP_Z_M = 0.12  # the hand stays this far above the table top


class CalibrationFailed(Exception):
    """The calibration could not be made (the board seen too rarely, no pose reachable)."""


@dataclass
class PoseSample:
    """One pose: the TCP pose the arm reported there and what the camera saw."""

    index: int
    tcp_pose: np.ndarray | None  # base_T_tcp, None when the arm did not get there
    corners: np.ndarray | None = None  # (N, 2) pixels
    ids: np.ndarray | None = None  # (N,) ChArUco corner ids
    board_in_camera: np.ndarray | None = None  # cam_T_board from solvePnP
    note: str = ""

    @property
    def used(self) -> bool:
        return self.board_in_camera is not None and self.tcp_pose is not None


@dataclass
class Outcome:
    calibration: CameraCalibration
    samples: list[PoseSample]
    figures: dict = field(default_factory=dict)  # residuals, truth errors (sim), times


# ---------------------------------------------------------------- geometry


def rigid(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = rotation
    out[:3, 3] = np.asarray(translation, dtype=float).ravel()
    return out


def inverse(t: np.ndarray) -> np.ndarray:
    return rigid(t[:3, :3].T, -t[:3, :3].T @ t[:3, 3])


def _rotvec(rotation: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.ascontiguousarray(rotation))[0].ravel()


def _from_rotvec(v: np.ndarray) -> np.ndarray:
    import cv2

    return cv2.Rodrigues(np.asarray(v, dtype=float).reshape(3, 1))[0]


def pose_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """How far apart two poses are: translation (mm) and rotation angle (degrees)."""
    rel = a[:3, :3].T @ b[:3, :3]
    angle = math.acos(max(-1.0, min(1.0, (np.trace(rel) - 1.0) / 2.0)))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3]) * 1000.0), math.degrees(angle)


def _turn(rng: np.random.Generator, low_deg: float, high_deg: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return _from_rotvec(axis * math.radians(rng.uniform(low_deg, high_deg)))


# ---------------------------------------------------------------- poses


def plan_poses(mount: str, count: int, seed: int, q_start: np.ndarray,
               gripper_width_m: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """``count`` (TCP pose, joint angles) around the mount's centre, each reachable from the
    one before along a clear joint path, the hand above ``MIN_TCP_Z_M``; the same for a seed.
    Fewer when no more can be found (CalibrationFailed for none)."""
    from behaviors.grasp.ik import IKSolver, plan_joint_move

    rng = np.random.default_rng(seed)
    solver, centre = IKSolver(), CENTRES[mount]
    offsets, (low, high) = np.array(OFFSET_M[mount]), TURN_DEG[mount]
    poses: list[tuple[np.ndarray, np.ndarray]] = []
    q = np.asarray(q_start, dtype=float)
    for _ in range(count):
        for _try in range(SAMPLE_TRIES):
            pose = rigid(_turn(rng, low, high) @ centre[:3, :3],
                         centre[:3, 3] + rng.uniform(-offsets, offsets))
            if pose[2, 3] < MIN_TCP_Z_M:
                continue
            move = plan_joint_move(solver, q, pose, gripper_width_m)
            if move.ok:
                poses.append((pose, move.q))
                q = move.q
                break
        else:
            break
    if not poses:
        raise CalibrationFailed("no reachable pose to show the board from")
    return poses


# ---------------------------------------------------------------- the arm


class _Waiter:
    """Waits on the HAL: sim time stepped in lockstep for this process's MuJoCo world,
    wall-clock polls otherwise (real devices, franky-sim)."""

    def __init__(self, hal) -> None:
        self.hal = hal
        self.lockstep = type(hal.world).__name__ == "MujocoWorld"

    def pause(self, seconds: float) -> None:
        if self.lockstep:
            self.hal.advance(seconds)
        else:
            time.sleep(seconds)

    def until(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        end = self.hal.now() + timeout_s
        while not predicate():
            if self.hal.now() > end:
                return False
            self.pause(0.01)
        return True


def move_and_settle(hal, waiter: _Waiter, q: np.ndarray, speed_mps: float) -> str:
    """Drive the arm to joints ``q`` and wait until it is there and at rest: "" or why not."""
    arm = hal.arm
    arm.move_to_joints(q, 0.5, speed_mps)
    if not waiter.until(lambda: arm.motion_progress().status != MotionStatus.RUNNING,
                        MOVE_TIMEOUT_S):
        arm.stop()
        return "the arm did not get there in time"
    progress = arm.motion_progress()
    if progress.status != MotionStatus.REACHED:
        return f"the arm did not get there ({progress.message})"
    waiter.until(lambda: arm.ee_speed() < SETTLE_SPEED_MPS, 2.0)
    waiter.pause(SETTLE_S)
    return ""


# ---------------------------------------------------------------- the board


def camera_matrix(intrinsics) -> np.ndarray:
    return np.array([[intrinsics.fx, 0.0, intrinsics.cx], [0.0, intrinsics.fy, intrinsics.cy],
                     [0.0, 0.0, 1.0]])


class BoardFinder:
    """The board's corners in an image and its pose in the camera (no lens distortion: the
    HAL's intrinsics are a pinhole)."""

    def __init__(self, spec: CharucoSpec, intrinsics) -> None:
        import cv2

        self.board = spec.board()
        self.k = camera_matrix(intrinsics)
        params = cv2.aruco.CharucoParameters()
        params.cameraMatrix = self.k
        params.distCoeffs = np.zeros(5)
        params.tryRefineMarkers = True
        detector = cv2.aruco.DetectorParameters()
        detector.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self.detector = cv2.aruco.CharucoDetector(self.board, params, detector)
        self.object_points = np.asarray(self.board.getChessboardCorners(), dtype=float)

    def find(self, rgb: np.ndarray, sample: PoseSample) -> None:
        """Fill ``sample``'s corners and board pose (or its note saying why not)."""
        import cv2

        grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
        corners, ids, _, _ = self.detector.detectBoard(grey)
        if ids is None or len(ids) < MIN_CORNERS:
            sample.note = (f"board not seen ({0 if ids is None else len(ids)} corners, "
                           f"{MIN_CORNERS} needed)")
            return
        ids = ids.ravel()
        corners = corners.reshape(-1, 2).astype(float)
        objects = self.object_points[ids]
        if np.linalg.matrix_rank(objects - objects.mean(axis=0), tol=1e-6) < 2:
            sample.note = f"board seen, {len(ids)} corners in a line: no pose from them"
            return
        ok, rvec, tvec = cv2.solvePnP(objects, corners, self.k, None,
                                      flags=cv2.SOLVEPNP_IPPE)
        if not ok:
            sample.note = f"board seen, {len(ids)} corners, but no pose from them"
            return
        rvec, tvec = cv2.solvePnPRefineLM(objects, corners, self.k, None, rvec, tvec)
        sample.corners, sample.ids = corners, ids
        sample.board_in_camera = rigid(_from_rotvec(rvec), tvec)
        sample.note = f"board seen, {len(ids)} corners"


# ---------------------------------------------------------------- the solve


def _chain(mount: str, sample: PoseSample) -> np.ndarray:
    """The arm's part of ``cam_T_board = L . M . R``: base_T_tcp for eye-to-hand, its inverse
    for eye-in-hand."""
    return sample.tcp_pose if mount == "eye_to_hand" else inverse(sample.tcp_pose)


def solve(mount: str, samples: list[PoseSample]) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's closed-form solution: ``L`` (cam_T_base, or cam_T_tcp) and ``R``
    (tcp_T_board, or base_T_board) with ``cam_T_board = L . M_i . R`` at every pose."""
    import cv2

    boards = [s.board_in_camera for s in samples]
    tcps = [s.tcp_pose for s in samples]
    if mount == "eye_to_hand":
        # cv2's A X = Z B with A = cam_T_board ("world2cam"), B = base_T_tcp ("base2gripper"):
        # X = board_T_tcp ("base2world"), Z = cam_T_base ("gripper2cam")
        r_x, t_x, r_z, t_z = cv2.calibrateRobotWorldHandEye(
            [b[:3, :3] for b in boards], [b[:3, 3:] for b in boards],
            [t[:3, :3] for t in tcps], [t[:3, 3:] for t in tcps],
            method=cv2.CALIB_ROBOT_WORLD_HAND_EYE_SHAH)
        return rigid(r_z, t_z), inverse(rigid(r_x, t_x))
    r, t = cv2.calibrateHandEye([p[:3, :3] for p in tcps], [p[:3, 3:] for p in tcps],
                                [b[:3, :3] for b in boards], [b[:3, 3:] for b in boards],
                                method=cv2.CALIB_HAND_EYE_PARK)
    tcp_t_cam = rigid(r, t)
    # the board in the base frame, as each pose sees it; their mean (rotations projected back)
    seen = [p @ tcp_t_cam @ b for p, b in zip(tcps, boards)]
    u, _, vt = np.linalg.svd(sum(s[:3, :3] for s in seen))
    mean = rigid(u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt,
                 np.mean([s[:3, 3] for s in seen], axis=0))
    return inverse(tcp_t_cam), mean


def refine(mount: str, samples: list[PoseSample], object_points: np.ndarray, k: np.ndarray,
           left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``left`` and ``right`` moved to minimise the reprojection error of every corner of every
    image (robust to a few bad corners); the RMS error in pixels."""
    from scipy.optimize import least_squares

    chains = [_chain(mount, s) for s in samples]
    points = [object_points[s.ids] for s in samples]
    seen = np.concatenate([s.corners for s in samples])

    def unpack(x):
        return (rigid(_from_rotvec(x[:3]), x[3:6]), rigid(_from_rotvec(x[6:9]), x[9:12]))

    def residuals(x):
        lt, rt = unpack(x)
        out = []
        for chain, pts in zip(chains, points):
            t = lt @ chain @ rt
            cam = pts @ t[:3, :3].T + t[:3, 3]
            uv = cam @ k.T
            out.append(uv[:, :2] / uv[:, 2:3])
        return (np.concatenate(out) - seen).ravel()

    x0 = np.concatenate([_rotvec(left[:3, :3]), left[:3, 3], _rotvec(right[:3, :3]),
                         right[:3, 3]])
    fit = least_squares(residuals, x0, loss="soft_l1", f_scale=1.0, x_scale="jac")
    lt, rt = unpack(fit.x)
    rms = float(np.sqrt(np.mean(residuals(fit.x) ** 2) * 2))  # per corner, both axes
    return lt, rt, rms


# ---------------------------------------------------------------- the procedure


def calibrate(hal, camera: str, poses: int = DEFAULT_POSES, seed: int = 0,
              progress: Callable[[str], None] = lambda line: None) -> Outcome:
    """Move the arm through ``poses`` poses, find the board in each, solve and refine. The HAL
    is connected, with its board where ``camera``'s mount needs it (``calibration_scene``).
    Raises CalibrationFailed when the board is seen in fewer than ``MIN_POSES`` poses."""
    mount = MOUNTS[camera]
    cam = getattr(hal, camera)
    spec = BOARDS[BOARD_OF[mount]]
    finder = BoardFinder(spec, cam.intrinsics())
    waiter = _Waiter(hal)
    speed = hal.profile.safety.reduced_tcp_speed_mps
    t0, sim0 = time.monotonic(), hal.now()
    home = hal.arm.home_joints
    planned = plan_poses(mount, poses, seed, hal.arm.joint_state().position,
                         hal.gripper.width())
    samples: list[PoseSample] = []
    for i, (_, q) in enumerate(planned):
        why = move_and_settle(hal, waiter, q, speed)
        sample = PoseSample(i, None if why else hal.arm.ee_pose().copy(), note=why)
        if not why:
            finder.find(cam.capture().rgb, sample)
        samples.append(sample)
        progress(f"pose {i + 1}/{poses}: {sample.note}")
    for i in range(len(planned), poses):
        samples.append(PoseSample(i, None, note="no reachable pose found"))
        progress(f"pose {i + 1}/{poses}: no reachable pose found")
    move_and_settle(hal, waiter, home, speed)
    used = [s for s in samples if s.used]
    if len(used) < MIN_POSES:
        raise CalibrationFailed(f"the board was seen in {len(used)} of {poses} poses; "
                                f"at least {MIN_POSES} are needed (is the board "
                                f"{'on the hand' if mount == 'eye_to_hand' else 'on the table'}"
                                " and in the camera's view?)")
    left, right = solve(mount, used)
    left, right, rms_px = refine(mount, used, finder.object_points, finder.k, left, right)
    consistency = [pose_difference(left @ _chain(mount, s) @ right, s.board_in_camera)
                   for s in used]
    residual_mm = float(np.sqrt(np.mean([c[0] ** 2 for c in consistency])))
    residual_deg = float(np.sqrt(np.mean([c[1] ** 2 for c in consistency])))
    transform = inverse(left)  # the camera's pose in the base (or the TCP) frame
    board_key = "board_in_tcp" if mount == "eye_to_hand" else "board_in_base"
    details = {"board": {"squares": list(spec.squares), "square_m": spec.square_m,
                         "marker_m": spec.marker_m, "dictionary": spec.dictionary},
               board_key: [[round(float(v), 9) for v in row] for row in right],
               "reprojection_rms_px": round(rms_px, 4), "poses_planned": poses,
               "seed": seed}
    calibration = CameraCalibration(camera, mount, transform, round(residual_mm, 3),
                                    round(residual_deg, 4), len(used), details)
    figures = {"poses": poses, "poses_used": len(used),
               "corners_per_pose": round(float(np.mean([len(s.ids) for s in used])), 1),
               "reprojection_rms_px": round(rms_px, 4),
               "residual_mm": round(residual_mm, 3), "residual_deg": round(residual_deg, 4),
               "sim_time_s": round(hal.now() - sim0, 2),
               "wall_time_s": round(time.monotonic() - t0, 2)}
    figures.update(truth_error(hal, camera, calibration))
    return Outcome(calibration, samples, figures)


def truth_error(hal, camera: str, calibration: CameraCalibration) -> dict:
    """For a simulated camera (a MuJoCo one, or a twin whose pose is the world's), how far the
    result is from its true pose (translation mm, rotation degrees); nothing for a real one."""
    cam = getattr(hal, camera)
    if hal.world is None:
        return {}
    from hardware.mujoco.devices import MujocoCamera

    if not isinstance(cam, MujocoCamera) and getattr(cam, "pose_from", "") != "simulated world":
        return {}
    true_pose = cam.pose()  # the simulator's own (MujocoWorld.camera_pose_cv), or a twin's
    ee = hal.arm.ee_pose() if calibration.mount == "eye_in_hand" else None
    mm, deg = pose_difference(calibration.camera_pose(ee), true_pose)
    return {"truth_translation_error_mm": round(mm, 3), "truth_rotation_error_deg": round(deg, 4)}


def calibration_scene(camera: str):
    """The simulated table for calibrating ``camera``: the demo table without its objects and
    with the board where the camera's mount needs it."""
    import dataclasses

    from hardware.mujoco.scene import DEMO_SCENE

    return dataclasses.replace(DEMO_SCENE, objects=(), board=BOARD_OF[MOUNTS[camera]])
