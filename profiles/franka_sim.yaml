# The FR3 and hand through franky against franky-sim (the libfranka-protocol simulator), which
# runs in a process of its own and drives the arm of our MuJoCo world there: table, objects,
# cameras, person and wrist F/T share one scene and one clock (the robot's sim time). The wrist
# F/T is read through the Net F/T driver from the RDT emulator that process feeds with the
# world's force/torque sensor. franky-sim answers on its own loopback address (libfranka always
# uses ports 1337/1338). The camera and person devices are the MuJoCo ones, reading that world.
#
# What differs from the sim profile is what the FR3 does differently, not the tree: libfranka's
# controllers move the arm (franky-sim's joint servo, which ignores the Cartesian impedance
# asked for below), and franky-sim paces itself in real time, so a run is repeatable in its
# outcome but not tick for tick.
name: franka_sim
description: FR3 and hand via franky against franky-sim, wrist F/T via Net F/T (RDT emulator)
world:
  timestep_s: 0.001
  depth_noise_m: 0.0005
devices:
  arm:
    backend: franka
    host: 127.42.0.1
    simulator: franky_sim
    controller: cartesian_impedance   # libfranka's internal Cartesian impedance controller
    stiffness_n_per_m: 2000
    rotational_stiffness_nm_per_rad: 120
    max_joint_torque_nm: 40           # collision threshold; the force one is max_contact_force_n
    timeout_s: 0.5
  gripper: {backend: franka, timeout_s: 0.5}
  ft_sensor:
    backend: netft
    address: 127.42.0.1
    port: 49152
    calibration_url: http://127.42.0.1:49080/netftapi2.xml
    rate_hz: 500
    timeout_s: 0.5
    frame: ft_sensor
  camera: {backend: mujoco, name: table_cam, width: 640, height: 480}
  wrist_camera: {backend: mujoco, name: wrist_cam, width: 320, height: 240}
  human: {backend: mujoco}
safety:
  max_tcp_speed_mps: 1.0
  reduced_tcp_speed_mps: 0.25
  max_contact_force_n: 60
  collaboration: [ssm, pfl]   # pfl: near a person, contact-limited speed where ssm alone would stop
  separation:                   # ISO/TS 15066 S_p; the zones below are only shown and said
    person_uncertainty_m: 0.05
    stopping:                   # measured here: handover bench stopping (franka_sim), worst of 3 stops per speed
      reaction_s: 0.048
      speeds_mps: [0.247, 0.495, 0.97]
      times_s: [0.384, 0.426, 0.488]
      distances_m: [0.0043, 0.0127, 0.0507]
  zones_m: {intimate: 0.45, personal: 1.2, social: 3.6}
