"""The HAL contract, checked on every backend that implements it: MuJoCo, and franky against
franky-sim (the libfranka-protocol simulator, started by the fixture on a loopback address of
its own, with the wrist F/T read through the Net F/T driver)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from conftest import wait_until
from py_trees.common import Status

from hardware.interfaces import (
    CommandRejected,
    DeviceFault,
    DeviceNotConnected,
    MotionStatus,
)
from hardware.mujoco.scene import ObjectPlacement

BACKENDS = ["mujoco", "franka"]
# what franky-sim does not simulate, so the franka backend cannot be held to it here
FRANKA_SIM_LACKS = {
    "contact": "franky-sim does not simulate libfranka's collision reflex, which is what ends "
               "such a motion on a real FR3",
    "lockstep": "franky-sim paces itself in real time, so runs are not repeatable step for step",
}


def lacks(backend: str, what: str) -> None:
    if backend == "franka":
        pytest.skip(f"franky-sim: {FRANKA_SIM_LACKS[what]}")
BOX = ObjectPlacement("box", "green", 0.55, -0.05, 0.6)
BOX_MASS_KG = 0.20
BOX_WIDTH_M = 0.05  # across its narrow faces


def rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def top_down(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    pose = np.eye(4)
    pose[:3, :3] = rz(yaw) @ np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z)
    return pose


def move(hal, pose, speed=0.4, timeout_s=8.0):
    hal.arm.move_to_pose(pose, speed)
    assert hal.arm.motion_progress().status == MotionStatus.RUNNING
    wait_until(hal, lambda: hal.arm.motion_progress().status != MotionStatus.RUNNING, timeout_s)
    return hal.arm.motion_progress()


def grasp_box(hal):
    """Pre-grasp, tare, approach, grasp the box across its 5 cm faces."""
    yaw = BOX.yaw + math.pi / 2  # fingers close along the hand's y axis
    assert move(hal, top_down(BOX.x, BOX.y, 0.20, yaw)).status == MotionStatus.REACHED
    hal.advance(0.5)  # let the arm settle before taking the zero
    hal.ft_sensor.tare()
    assert move(hal, top_down(BOX.x, BOX.y, 0.03, yaw), 0.1).status == MotionStatus.REACHED
    hal.gripper.grasp(BOX_WIDTH_M, 0.05, 40.0)
    assert wait_until(hal, lambda: not hal.gripper.is_moving(), 5.0)
    return yaw


def run_move_arm(hal, behaviour, timeout_s: float):
    """Tick ``behaviour`` every 20 ms of HAL time until it ends; the postures seen on the way."""
    behaviour.setup(hal=hal)
    postures, start = [], hal.now()
    behaviour.tick_once()
    while behaviour.status == Status.RUNNING and hal.now() - start < timeout_s:
        hal.advance(0.02)
        postures.append(hal.arm.joint_state().position)
        behaviour.tick_once()
    return postures


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_turn_of_the_hand_planned_in_joint_space_stays_clear_of_the_arm(make_hal, backend):
    """MoveArm joint_space: the hand turns by 2.6 rad above the table as one joint move along
    a path checked clear of the arm itself (a Cartesian move leaves the posture to the arm's
    IK, and franky-sim's folded the wrist into link 5 on such a turn)."""
    import py_trees

    from app.runner import reset_blackboard
    from behaviors.motion import MoveArm
    from hardware.fr3 import self_collision

    hal = make_hal(backend)
    reset_blackboard()
    assert move(hal, top_down(0.52, 0.29, 0.30, 0.2)).status == MotionStatus.REACHED
    board = py_trees.blackboard.Client(name="test")
    board.register_key(key="/test/pose", access=py_trees.common.Access.WRITE)
    goal = top_down(0.52, 0.22, 0.30, 2.8)
    board.set("/test/pose", goal)
    turn = MoveArm("Turn", target="stored", pose_key="/test/pose", speed_mps=0.4,
                   tolerance_m=0.01, joint_space=True)
    postures = run_move_arm(hal, turn, 10.0)
    assert turn.status == Status.SUCCESS, turn.feedback_message
    assert np.linalg.norm(hal.arm.ee_pose()[:3, 3] - goal[:3, 3]) < 0.01
    assert all(self_collision(q) is None for q in postures)
    assert hal.ft_sensor.wrench().force_norm < 15.0  # the hand's own weight, no contact


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_pose_with_no_clear_joint_path_fails_the_move_and_says_why(make_hal, backend):
    import py_trees

    from app.runner import reset_blackboard
    from behaviors.motion import MoveArm

    hal = make_hal(backend)
    reset_blackboard()
    board = py_trees.blackboard.Client(name="test")
    board.register_key(key="/test/pose", access=py_trees.common.Access.WRITE)
    board.set("/test/pose", top_down(1.30, 0.0, 0.30))  # beyond the FR3's reach
    before = hal.arm.ee_pose()
    move_ = MoveArm("Out of reach", target="stored", pose_key="/test/pose", joint_space=True)
    run_move_arm(hal, move_, 2.0)
    assert move_.status == Status.FAILURE
    assert move_.feedback_message == "no clear way: beyond the arm's reach"
    assert np.linalg.norm(hal.arm.ee_pose()[:3, 3] - before[:3, 3]) < 0.002


@pytest.mark.parametrize("backend", BACKENDS)
def test_cartesian_motion_reaches_target_within_tolerance(make_hal, backend):
    hal = make_hal(backend)
    target = top_down(0.50, 0.10, 0.25, 0.4)
    progress = move(hal, target)
    assert progress.status == MotionStatus.REACHED, progress.message
    pose = hal.arm.ee_pose()
    assert np.linalg.norm(pose[:3, 3] - target[:3, 3]) < 0.005
    angle = math.acos(np.clip((np.trace(pose[:3, :3].T @ target[:3, :3]) - 1) / 2, -1, 1))
    assert angle < 0.03


@pytest.mark.parametrize("backend", BACKENDS)
def test_motion_starts_and_returns_at_once(make_hal, backend):
    hal = make_hal(backend)
    t0, wall = hal.now(), time.monotonic()
    hal.arm.move_to_pose(top_down(0.5, 0.0, 0.3), 0.3)
    if backend == "mujoco":
        assert hal.now() == t0  # no sim time passed inside the call
    else:
        assert time.monotonic() - wall < 0.1  # real time: the call only sends the goal
    assert hal.arm.motion_progress().status == MotionStatus.RUNNING


@pytest.mark.parametrize("backend", BACKENDS)
def test_joint_motion_reaches_target(make_hal, backend):
    hal = make_hal(backend)
    q = hal.arm.home_joints.copy()
    q[0] += 0.4
    q[3] += 0.3
    hal.arm.move_to_joints(q, 0.5)
    wait_until(hal, lambda: hal.arm.motion_progress().status != MotionStatus.RUNNING, 6.0)
    assert hal.arm.motion_progress().status == MotionStatus.REACHED
    assert np.max(np.abs(hal.arm.joint_state().position - q)) < 0.01


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_joint_move_keeps_the_tcp_within_the_speed_cap(make_hal, backend):
    """A joint move (the retreat home) at full speed scale with the safety layer's cap at
    0.2 m/s: the TCP never goes faster than the cap (a joint move used to scale its joint
    speed by the cap's ratio to the top speed, which let the TCP of a long swing of the
    shoulder run at twice the cap), and the move still arrives."""
    hal = make_hal(backend)
    q = hal.arm.home_joints.copy()
    q[0] += 1.2  # the shoulder swings the TCP about 0.37 m
    q[3] += 0.4
    hal.arm.set_speed_limit(0.2)
    hal.arm.move_to_joints(q, 1.0)
    speeds = []
    start = hal.now()
    while hal.arm.motion_progress().status == MotionStatus.RUNNING and hal.now() - start < 12:
        hal.advance(0.01)
        speeds.append(hal.arm.ee_speed())
    progress = hal.arm.motion_progress()
    assert progress.status == MotionStatus.REACHED, progress.message
    assert max(speeds) > 0.1  # it did not crawl
    if backend == "mujoco":
        assert max(speeds) < 0.21
    else:  # franky-sim's brief spikes when its loop misses a cycle (see the speed-limit test)
        assert np.percentile(speeds, 95) < 0.21 and max(speeds) < 0.26


@pytest.mark.parametrize("backend", BACKENDS)
def test_stop_halts_within_one_control_period(make_hal, backend):
    hal = make_hal(backend)
    hal.arm.move_to_pose(top_down(0.60, -0.25, 0.20), 0.5)
    assert wait_until(hal, lambda: hal.arm.ee_speed() > 0.3, 3.0)
    hal.arm.stop()
    assert hal.arm.motion_progress().status == MotionStatus.STOPPED
    stopped_at = hal.arm.ee_pose()[:3, 3]
    if backend == "mujoco":
        hal.advance(0.001)  # one control period: the controller now brakes to the stop pose
        target = hal.world.hold_pose[:3, 3]
        assert np.allclose(target, stopped_at)
        assert wait_until(hal, lambda: hal.arm.ee_speed() < 0.005, 0.5)
        assert np.linalg.norm(hal.arm.ee_pose()[:3, 3] - stopped_at) < 0.02
    else:
        # libfranka holds the commanded position at once; franky-sim's arm follows its command
        # with a lag (joint PD, kv/kp = 0.1 s), so it comes to rest a little later and further
        # on, and its 1 kHz Python loop runs slower than wall time on a loaded machine
        assert wait_until(hal, lambda: hal.arm.commanded_tcp_speed() < 0.005, 0.5)
        assert wait_until(hal, lambda: hal.arm.ee_speed() < 0.005, 3.0)
        assert np.linalg.norm(hal.arm.ee_pose()[:3, 3] - stopped_at) < 0.05
    hal.advance(0.5)
    assert hal.arm.motion_progress().status == MotionStatus.STOPPED


@pytest.mark.parametrize("backend", BACKENDS)
def test_speed_limit_caps_a_running_motion(make_hal, backend):
    hal = make_hal(backend)
    hal.arm.move_to_pose(top_down(0.60, -0.25, 0.20), 1.0)
    hal.advance(0.2)
    hal.arm.set_speed_limit(0.1)
    if backend == "franka":
        # the command brakes about as fast as MuJoCo's controller does (the new motion starts
        # a few sim ms after the call, depending on the load); franky-sim's arm follows its
        # command with a tracking lag (joint PD behind an IK), so the measured speed needs ~1 s
        assert wait_until(hal, lambda: hal.arm.commanded_tcp_speed() < 0.11, 0.5)
        hal.advance(0.9)
    else:
        hal.advance(0.3)  # braking to the new limit
    speeds = []
    for _ in range(100):  # a second of the capped motion (it needs about 4 s to arrive)
        hal.advance(0.01)
        speeds.append(hal.arm.ee_speed())
    assert hal.arm.motion_progress().status == MotionStatus.RUNNING
    if backend == "mujoco":
        assert max(speeds) < 0.11
    else:
        # without a realtime kernel, franky's 1 kHz loop misses a cycle now and then on a
        # loaded machine; franky-sim then jumps to the late command: brief spikes of ~30 %
        assert np.percentile(speeds, 95) < 0.11 and max(speeds) < 0.15
    hal.arm.set_speed_limit(0.0)  # a protective pause: the motion waits, it does not fail
    hal.advance(1.0)
    assert hal.arm.ee_speed() < 0.01
    assert hal.arm.motion_progress().status == MotionStatus.RUNNING
    hal.arm.set_speed_limit(0.5)  # the pause ends: the same motion goes on and arrives
    assert wait_until(hal, lambda: hal.arm.motion_progress().status != MotionStatus.RUNNING, 8.0)
    assert hal.arm.motion_progress().status == MotionStatus.REACHED


@pytest.mark.parametrize("backend", BACKENDS)
def test_gripper_grasps_a_box_and_reports_its_width(make_hal, backend):
    hal = make_hal(backend, objects=[BOX])
    assert hal.gripper.width() == pytest.approx(hal.gripper.max_width_m, abs=0.002)
    grasp_box(hal)
    assert hal.gripper.is_grasped()
    assert hal.gripper.width() == pytest.approx(BOX_WIDTH_M, abs=0.003)


@pytest.mark.parametrize("backend", BACKENDS)
def test_gripper_closing_on_nothing_is_not_a_grasp(make_hal, backend):
    hal = make_hal(backend)
    hal.gripper.grasp(0.03, 0.1, 20.0)
    wait_until(hal, lambda: not hal.gripper.is_moving(), 2.0)
    assert hal.gripper.width() < 0.002
    assert not hal.gripper.is_grasped()


@pytest.mark.parametrize("backend", BACKENDS)
def test_ft_sensor_reads_the_held_objects_weight(make_hal, backend):
    hal = make_hal(backend, objects=[BOX])
    yaw = grasp_box(hal)
    assert move(hal, top_down(BOX.x, BOX.y, 0.15, yaw), 0.2).status == MotionStatus.REACHED
    hal.advance(2.0)  # hold 2 s
    samples = []
    for _ in range(50):
        hal.advance(0.01)
        samples.append(hal.ft_sensor.wrench().force)
    weight = np.linalg.norm(np.mean(samples, axis=0))
    assert weight == pytest.approx(BOX_MASS_KG * 9.81, rel=0.05)
    wrench = hal.ft_sensor.wrench()
    assert wrench.frame == hal.ft_sensor.frame
    if backend == "mujoco":
        assert wrench.stamp_s == pytest.approx(hal.now())
    else:  # a streamed sensor stamps on arrival: its newest sample is a few periods old
        assert 0 <= hal.now() - wrench.stamp_s < 0.1


def assert_depth_matches_the_table(frame, box: ObjectPlacement) -> None:
    """The HAL camera contract on a frame of the table camera with a 6 cm ``box`` on the table:
    depth back-projected with the frame's intrinsics and pose lies on the table top within
    5 mm, and the box's top is seen where its centre projects."""
    k = frame.intrinsics
    assert frame.rgb.shape == (k.height, k.width, 3) and frame.depth.shape == (k.height, k.width)
    v, u = np.mgrid[0:k.height, 0:k.width]
    z = frame.depth
    pts_cam = np.stack(((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z), axis=-1)
    pts = pts_cam.reshape(-1, 3) @ frame.camera_pose[:3, :3].T + frame.camera_pose[:3, 3]
    on_table = (np.abs(pts[:, 0] - 0.55) < 0.3) & (np.abs(pts[:, 1]) < 0.4) & \
        (np.abs(pts[:, 2]) < 0.02)
    assert on_table.sum() > 20000
    assert np.median(np.abs(pts[on_table, 2])) < 0.005
    top = np.array([box.x, box.y, 0.06, 1.0])
    cam = np.linalg.inv(frame.camera_pose) @ top
    u0, v0 = int(round(k.fx * cam[0] / cam[2] + k.cx)), int(round(k.fy * cam[1] / cam[2] + k.cy))
    assert frame.depth[v0, u0] == pytest.approx(cam[2], abs=0.005)


@pytest.mark.parametrize("backend", BACKENDS)
def test_camera_depth_matches_the_table_within_5_mm(make_hal, backend):
    hal = make_hal(backend, objects=[BOX])
    assert_depth_matches_the_table(hal.camera.capture(), BOX)


@pytest.mark.parametrize("backend", BACKENDS)
def test_contact_force_limit_ends_a_motion_that_pushes_into_the_table(make_hal, backend):
    lacks(backend, "contact")
    hal = make_hal(backend)
    progress = move(hal, top_down(0.5, 0.0, -0.10), 0.1, timeout_s=10.0)
    assert progress.status == MotionStatus.FAILED
    assert "contact force" in progress.message
    # the impact peak is physics; what the controller owns is what follows it: the arm holds
    # where it stopped instead of pressing on
    hal.advance(0.3)
    assert hal.world.contact_force < hal.profile.safety.max_contact_force_n / 2


@pytest.mark.parametrize("backend", BACKENDS)
def test_unreachable_target_fails_instead_of_hanging(make_hal, backend):
    hal = make_hal(backend)
    progress = move(hal, top_down(1.5, 0.0, 0.3), 1.0, timeout_s=15.0)
    assert progress.status == MotionStatus.FAILED and "not reached" in progress.message


@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_commands_are_rejected(make_hal, backend):
    hal = make_hal(backend)
    with pytest.raises(CommandRejected):
        hal.arm.move_to_pose(np.full((4, 4), np.nan))
    with pytest.raises(CommandRejected):
        hal.arm.move_to_joints(np.full(7, 10.0))
    with pytest.raises(CommandRejected):
        hal.gripper.grasp(0.5)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("device", ["arm", "gripper", "ft_sensor", "camera", "human"])
def test_a_device_that_stops_answering_raises_device_fault_in_bounded_time(make_hal, backend,
                                                                            device):
    hal = make_hal(backend)
    dev = hal.devices()[device]
    reads = {"arm": lambda: dev.joint_state(), "gripper": lambda: dev.width(),
             "ft_sensor": lambda: dev.wrench(), "camera": lambda: dev.capture(),
             "human": lambda: dev.human_state()}
    reads[device]()  # answers while healthy
    t0 = time.monotonic()
    if backend == "franka":  # the simulator process freezes: nothing answers any more
        hal.arm.simulator.pause()
        with pytest.raises(DeviceFault, match="no answer"):
            while time.monotonic() - t0 < dev.timeout_s + 0.5:
                reads[device]()
                time.sleep(0.005)
        assert time.monotonic() - t0 < dev.timeout_s + 0.5
        hal.arm.simulator.resume()
        return
    hal.world.inject_fault(device, "silent")
    with pytest.raises(DeviceFault, match="no answer"):
        reads[device]()
    assert time.monotonic() - t0 < dev.timeout_s + 0.5
    hal.world.inject_fault(device, "reported an error")
    with pytest.raises(DeviceFault, match="reported an error"):
        reads[device]()


@pytest.mark.parametrize("backend", BACKENDS)
def test_calls_on_a_disconnected_device_raise_device_not_connected(make_hal, backend):
    hal = make_hal(backend)
    hal.gripper.disconnect()
    assert not hal.gripper.is_connected
    with pytest.raises(DeviceNotConnected):
        hal.gripper.width()
    with hal.gripper as g:  # a context manager connects again
        assert g.is_connected and g.width() > 0


@pytest.mark.parametrize("backend", BACKENDS)
def test_same_seed_same_run(make_hal, backend):
    lacks(backend, "lockstep")
    def run(seed):
        hal = make_hal(backend, objects=[BOX], seed=seed)
        move(hal, top_down(0.5, 0.1, 0.2))
        return hal.arm.joint_state().position, hal.ft_sensor.wrench().force
    (q1, f1), (q2, f2) = run(3), run(3)
    assert np.array_equal(q1, q2) and np.array_equal(f1, f2)


@pytest.mark.parametrize("backend", BACKENDS)
def test_person_takes_a_presented_object_and_pulls(make_hal, backend):
    from hardware.mujoco.human import HumanConfig

    hal = make_hal(backend, objects=[BOX],
                   human=HumanConfig((0.35, 0.75), True, 12.0, 0.5))
    yaw = grasp_box(hal)
    assert move(hal, top_down(BOX.x, BOX.y, 0.15, yaw), 0.2).status == MotionStatus.REACHED
    hal.advance(0.5)
    hal.ft_sensor.tare()  # the held load is the new zero: a pull shows as a rise
    assert move(hal, top_down(0.45, 0.35, 0.25, yaw), 0.3).status == MotionStatus.REACHED
    assert not hal.human.human_state().hand_closed
    assert wait_until(hal, lambda: hal.human.human_state().hand_closed, 4.0)
    hand = hal.human.human_state().hand_position
    assert np.linalg.norm(hand - hal.arm.ee_pose()[:3, 3]) < 0.08
    assert wait_until(hal, lambda: hal.ft_sensor.wrench().force_norm > 8.0, 3.0)
    hal.gripper.open()
    hal.advance(1.5)
    truth = hal.world.object_truth()[0]
    assert truth["held_by_human"] and truth["position"][2] > 0.1  # in the hand, not dropped
    assert np.linalg.norm(truth["position"] - hal.human.human_state().hand_position) < 0.06


@pytest.mark.parametrize("backend", BACKENDS)
def test_person_who_never_takes_it_never_closes_the_hand(make_hal, backend):
    from hardware.mujoco.human import HumanConfig

    hal = make_hal(backend, objects=[BOX], human=HumanConfig((0.35, 0.75), False, 12.0, 0.3))
    yaw = grasp_box(hal)
    assert move(hal, top_down(0.45, 0.35, 0.25, yaw), 0.3).status == MotionStatus.REACHED
    hal.advance(4.0)
    state = hal.human.human_state()
    assert not state.hand_closed
    assert np.linalg.norm(state.hand_position - hal.arm.ee_pose()[:3, 3]) < 0.08  # came close
    assert hal.gripper.is_grasped()


@pytest.mark.parametrize("backend", BACKENDS)
def test_person_walks_when_told(make_hal, backend):
    hal = make_hal(backend)
    hal.world.walk_human_to((0.40, 0.45))
    hal.advance(1.0)
    assert np.allclose(hal.human.human_state().body_position[:2], (0.40, 0.45), atol=0.01)


def test_realtime_pacing_keeps_sim_time_near_wall_time(make_hal):
    hal = make_hal("mujoco")
    world = hal.world
    t_sim, t_wall = world.time, time.monotonic()
    world.start_realtime()
    time.sleep(0.5)
    world.stop_realtime()
    ratio = (world.time - t_sim) / (time.monotonic() - t_wall)
    assert 0.6 < ratio < 1.1


@pytest.mark.parametrize("backend", BACKENDS)
def test_every_reading_is_stamped_on_the_hal_clock(make_hal, backend):
    """What a behaviour compares with ``hal.now()`` (F/T history, frame and state stamps) is on
    that clock, whichever process or driver produced it."""
    hal = make_hal(backend)
    hal.advance(0.3)
    now = hal.now()
    stamps = {"arm": hal.arm.joint_state().stamp_s,
              "external wrench": hal.arm.external_wrench().stamp_s,
              "ft_sensor": hal.ft_sensor.wrench().stamp_s,
              "camera": hal.camera.capture().stamp_s,
              "human": hal.human.human_state().stamp_s}
    late = hal.now()
    for name, stamp in stamps.items():
        assert now - 0.1 <= stamp <= late + 0.01, name
    times, forces = hal.ft_sensor.history(now - 0.1)
    assert len(times) >= 20 and forces.shape == (len(times), 3)  # >= 200 Hz, on this clock
    # non-decreasing: franky-sim's clock stands still while it renders a camera frame, and the
    # Net F/T emulator streams on meanwhile
    assert np.all(np.diff(times) >= 0) and now - 0.1 < times[0] and times[-1] <= late + 0.01


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_contact_force_guard_stops_the_arm_within_a_tick(make_hal, backend):
    """The hand pressed down onto the table: the guard trips on the first tick after a wrist
    F/T sample crossed the limit (it reads every sample since the previous tick), and the arm
    stands still soon after."""
    from app.runner import reset_blackboard
    from behaviors.safety.behaviour import ContactForceLimit

    hal = make_hal(backend)
    reset_blackboard()
    guard = ContactForceLimit()
    guard.setup(hal=hal)
    limit, tick_s = guard.limit, 0.02
    assert move(hal, top_down(0.50, 0.0, 0.08)).status == MotionStatus.REACHED
    hal.advance(0.5)
    hal.ft_sensor.tare()
    hal.arm.move_to_pose(top_down(0.50, 0.0, -0.10), 0.05)  # 10 cm into the table
    guard.tick_once()
    start = hal.now()
    while guard.status == Status.SUCCESS and hal.now() - start < 8.0:
        hal.advance(tick_s)
        guard.tick_once()
    assert guard.status == Status.FAILURE, guard.feedback_message
    assert guard.feedback_message.startswith("contact force")
    tripped = hal.now()
    times, forces = hal.ft_sensor.history(tripped - 2.0)
    over = times[np.linalg.norm(forces, axis=1) > limit]
    ext_over = hal.arm.external_wrench().force_norm > limit
    assert len(over) or ext_over
    if len(over):  # a tick at most from the first sample over the limit to the trip
        assert tripped - over[0] <= tick_s + 0.005, (tripped - over[0])
    assert wait_until(hal, lambda: hal.arm.ee_speed() < 0.005, 0.5)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_guarded_move_stops_when_the_hand_touches_the_table(make_hal, backend):
    """MoveArm with ``touch_n``, as the put-back's Set down uses it: at 1 cm/s towards a pose
    3 cm inside the table, the move stops within a tick of the fingers touching, eases off and
    counts as arrived. The touch's impact stays below the contact-force limit and nothing
    presses once it has eased off. The impact grows faster than the speed: on franky-sim's
    stiff arm about 25 N at 1 cm/s (28 N with both cores busy), 56 N at 2 cm/s (76 N on a
    slower machine), which is why the last centimetres go at 1 cm/s."""
    import py_trees

    from app.runner import reset_blackboard
    from behaviors.motion import MoveArm

    hal = make_hal(backend)
    reset_blackboard()
    assert move(hal, top_down(0.50, 0.0, 0.05)).status == MotionStatus.REACHED
    hal.advance(0.5)
    hal.ft_sensor.tare()
    hal.advance(0.1)
    board = py_trees.blackboard.Client(name="test")
    board.register_key(key="/test/pose", access=py_trees.common.Access.WRITE)
    board.set("/test/pose", top_down(0.50, 0.0, -0.03))
    down = MoveArm("Set down", target="stored", pose_key="/test/pose", speed_mps=0.01,
                   touch_n=3.0)
    down.setup(hal=hal)
    start = seen = hal.now()
    peak = 0.0

    def feel() -> float:
        nonlocal seen
        times, forces = hal.ft_sensor.history(seen)
        if len(times):
            seen = float(times[-1])
            return float(np.max(np.linalg.norm(forces, axis=1)))
        return 0.0

    down.tick_once()
    while down.status == Status.RUNNING and hal.now() - start < 8.0:
        hal.advance(0.02)
        peak = max(peak, feel())
        down.tick_once()
    assert down.status == Status.SUCCESS, down.feedback_message
    assert down.feedback_message.startswith("touched at z = "), down.feedback_message
    assert peak < hal.profile.safety.max_contact_force_n
    assert hal.arm.ee_pose()[2, 3] > -0.01  # it did not push on to the target inside the table
    hal.advance(0.5)
    feel()
    hal.advance(0.2)
    assert feel() < 5.0  # eased off: resting, not pressing
