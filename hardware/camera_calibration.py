"""Where a camera is: the file ``handover calibrate camera`` writes and a camera's
``calibration:`` field names.

Two mounts:

- ``eye_to_hand`` (a camera fixed in the room, e.g. over the table): ``transform`` is the
  camera's pose in the robot base frame;
- ``eye_in_hand`` (a camera on the hand): ``transform`` is the camera's pose in the TCP frame
  (the frame ``Arm.ee_pose()`` reports), so its pose in the base frame is
  ``ee_pose @ transform``.

Poses are 4x4 homogeneous transforms in metres, the camera frame in OpenCV's convention
(x right, y down, z forward), as ``Camera.pose()`` returns them. The file is JSON, so a person
can read it and any tool can load it.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hardware.config import ConfigError

FORMAT = "handover-camera-calibration/1"
Mount = Literal["eye_to_hand", "eye_in_hand"]


@dataclass(frozen=True)
class CameraCalibration:
    camera: str  # the device it calibrates: "camera", "wrist_camera"
    mount: Mount
    transform: np.ndarray  # see the module docstring
    # how well the solution fits the poses it was made from, and anything else worth keeping
    residual_mm: float | None = None
    residual_deg: float | None = None
    poses_used: int | None = None
    details: dict[str, Any] = field(default_factory=dict)

    def camera_pose(self, ee_pose: np.ndarray | None = None) -> np.ndarray:
        """The camera's pose in the base frame; an eye-in-hand camera needs the TCP pose."""
        if self.mount == "eye_to_hand":
            return self.transform.copy()
        if ee_pose is None:
            raise ValueError(f"{self.camera}: an eye-in-hand camera's pose needs the TCP pose")
        return np.asarray(ee_pose, dtype=float) @ self.transform

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["transform"] = [[round(float(v), 9) for v in row] for row in self.transform]
        return {"format": FORMAT, **out}


def save(calibration: CameraCalibration, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(json.dumps(calibration.to_json(), indent=2) + "\n")
    return path


def load(path: str | Path) -> CameraCalibration:
    """The calibration in ``path``; a missing or malformed file is one ConfigError line."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such calibration file (make one with "
                          "'handover calibrate camera')") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ConfigError(f"{path}: not a camera calibration file ({e})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ConfigError(f"{path}: not a camera calibration file (expected format {FORMAT!r})")
    try:
        transform = np.array(data["transform"], dtype=float)
        mount, camera = data["mount"], data["camera"]
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"{path}: calibration file lacks a valid {e}") from None
    if mount not in ("eye_to_hand", "eye_in_hand"):
        raise ConfigError(f"{path}: mount must be eye_to_hand or eye_in_hand, got {mount!r}")
    rotation = transform[:3, :3] if transform.shape == (4, 4) else None
    if (rotation is None or not np.all(np.isfinite(transform))
            or not np.allclose(transform[3], [0, 0, 0, 1])
            or not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6)):
        raise ConfigError(f"{path}: transform must be a 4x4 rigid transform")
    return CameraCalibration(str(camera), mount, transform, data.get("residual_mm"),
                             data.get("residual_deg"), data.get("poses_used"),
                             data.get("details") or {})


# ---- the ChArUco boards the calibration looks for ------------------------------------------


@dataclass(frozen=True)
class CharucoSpec:
    """A ChArUco board as OpenCV defines it: ``squares`` (columns, rows) of ``square_m``, each
    white square holding an ArUco marker of ``marker_m`` from ``dictionary``. The simulated
    board is drawn from this; a lab prints ``image()`` at this size."""

    squares: tuple[int, int]
    square_m: float
    marker_m: float
    dictionary: str = "DICT_4X4_50"

    @property
    def size_m(self) -> tuple[float, float]:
        return self.squares[0] * self.square_m, self.squares[1] * self.square_m

    def board(self):
        """The ``cv2.aruco.CharucoBoard``: its corners in the board frame (x along the
        columns, y along the rows from the image's top left, z into the board)."""
        import cv2

        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square_m, self.marker_m, dictionary)

    def image(self, px_per_square: int = 100) -> np.ndarray:
        """The board as a grey image (uint8) exactly ``squares`` times ``px_per_square``
        pixels, with no margin: the image's edges are the board's."""
        cols, rows = self.squares
        return self.board().generateImage((cols * px_per_square, rows * px_per_square),
                                          marginSize=0, borderBits=1)


# where the board is, by the camera's mount: held by the hand for a camera fixed in the room,
# lying on the table for a camera on the hand
BOARDS = {"hand": CharucoSpec((7, 5), 0.03, 0.0225),
          "table": CharucoSpec((9, 7), 0.04, 0.03)}
