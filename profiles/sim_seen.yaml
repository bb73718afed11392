# Like sim, but the tree gets the person only through a camera watching them (human: camera):
# depth segmentation of person_cam's frames (behind the robot, high, looking across the table),
# never the simulator's truth. Measured by handover bench tracking.
name: sim_seen
description: FR3 arm and hand, wrist F/T sensor, RGB-D cameras and a person seen by a camera, all in MuJoCo
world:
  timestep_s: 0.001        # the arm controller runs every physics step: 1 kHz
  depth_noise_m: 0.0005
devices:
  arm:
    backend: mujoco
    stiffness_n_per_m: 2000
    rotational_stiffness_nm_per_rad: 120
  gripper: {backend: mujoco}
  ft_sensor: {backend: mujoco, noise_n: 0.05}
  camera: {backend: mujoco, name: table_cam, width: 640, height: 480}
  wrist_camera: {backend: mujoco, name: wrist_cam, width: 320, height: 240}
  human:
    backend: camera
    person_camera: {backend: mujoco, name: person_cam, width: 320, height: 240}
    rate_hz: 12                # of sim time; the estimate is kept between frames
safety:
  max_tcp_speed_mps: 1.0
  reduced_tcp_speed_mps: 0.25   # near a person under pfl, and while nobody is tracked
  max_contact_force_n: 60       # at most 140 N, the quasi-static limit for hands
  collaboration: [ssm, pfl]   # pfl: near a person, contact-limited speed where ssm alone would stop
  separation:                   # ISO/TS 15066 S_p; the zones below are only shown and said
    person_uncertainty_m: 0.05
    stopping:                   # measured here: handover bench stopping (sim), worst of 3 stops per speed
      reaction_s: 0.033
      speeds_mps: [0.252, 0.497, 1.029]
      times_s: [0.118, 0.179, 0.642]
      distances_m: [0.0158, 0.0496, 0.1797]
  zones_m: {intimate: 0.45, personal: 1.2, social: 3.6}
