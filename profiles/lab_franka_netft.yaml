# Lab template: a real FR3 with Franka Hand (FCI enabled in Desk) and an ATI Net F/T at the
# wrist, by address. It is a template: `hw check`, `run` and the console refuse it until the
# <placeholders> are filled in. Copy it (e.g. to profiles/my_lab.yaml), set devices.arm.host
# and devices.ft_sensor.address, then `handover hw check --profile my_lab`. With no devices
# on the network the check fails in a few seconds, naming each device and why.
#
# Before a run: the FR3's FCI address is the one set in Desk (Settings -> Network); the host
# needs a realtime kernel for `realtime: true`. The Net F/T's RDT output rate is set on its web
# page (Communications -> RDT Output Rate); with calibration_url the driver sets it to rate_hz
# (comm.cgi?comrdtrate=...) and checks it took; the counts per force/torque come from the same
# netftapi2.xml (cfgcpf/cfgcpt), so they need not be copied here.
#
# Not drivers yet (hardware/ has none for real ones): the RGB-D camera and the person tracker.
# They are MuJoCo stand-ins below, so that the template validates; replace them when drivers
# for the lab's camera exist.
name: lab_franka_netft
description: Lab template - real FR3 and Franka Hand, ATI Net F/T; camera and person simulated
world:
  timestep_s: 0.001
  depth_noise_m: 0.0005
devices:
  arm:
    backend: franka
    host: <your FR3's FCI address>    # as set in Desk, e.g. 172.16.0.2
    controller: cartesian_impedance
    stiffness_n_per_m: 1500
    rotational_stiffness_nm_per_rad: 100
    max_joint_torque_nm: 40           # collision threshold; the force one is max_contact_force_n
    dynamics_factor: 0.5
    realtime: false                   # true on the lab PC (PREEMPT_RT kernel)
    timeout_s: 0.5
  gripper: {backend: franka, timeout_s: 0.5}
  ft_sensor:
    backend: netft
    address: <your Net F/T's address> # its factory address is 192.168.1.1
    port: 49152
    calibration_url: auto             # http://<address>/netftapi2.xml
    rate_hz: 500
    timeout_s: 0.5
    frame: ft_sensor
  camera: {backend: mujoco, name: table_cam, width: 640, height: 480}
  human: {backend: mujoco}
  speech_in: {backend: microphone}
  speech_out: {backend: pyttsx3}
safety:
  max_tcp_speed_mps: 0.5
  reduced_tcp_speed_mps: 0.25
  max_contact_force_n: 40
  collaboration: [ssm]   # the conservative mode; add pfl once the force guard is checked on the arm
  separation:                   # ISO/TS 15066 S_p; the zones below are only shown and said
    person_uncertainty_m: 0.10
    # franka_sim's stopping figures until your arm's are measured (handover bench stopping
    # measures them the same way); a real FR3 with a payload stops later, not sooner
    stopping:
      reaction_s: 0.048
      speeds_mps: [0.247, 0.495, 0.97]
      times_s: [0.384, 0.426, 0.488]
      distances_m: [0.0043, 0.0127, 0.0507]
  zones_m: {intimate: 0.45, personal: 1.2, social: 3.6}
