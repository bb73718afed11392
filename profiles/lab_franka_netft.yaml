# Lab template: a real FR3 with Franka Hand (FCI enabled in Desk), an ATI Net F/T at the wrist,
# a RealSense over the table and one watching the person, a microphone and a speaker. Nothing
# in it is simulated. It is a template: `hw check`, `run` and the console refuse it until the
# <placeholders> are filled in. Copy it (e.g. to profiles/my_lab.yaml), fill them in, calibrate
# the cameras, then `handover hw check --profile my_lab`. With no devices there the check
# fails in a few seconds, naming each device and why. The README's "A lab" section goes
# through it step by step.
#
# Before a run: the FR3's FCI address is the one set in Desk (Settings -> Network); the host
# needs a realtime kernel for `realtime: true`. The Net F/T's RDT output rate is set on its web
# page (Communications -> RDT Output Rate); with calibration_url the driver sets it to rate_hz
# (comm.cgi?comrdtrate=...) and checks it took; the counts per force/torque come from the same
# netftapi2.xml (cfgcpf/cfgcpt), so they need not be copied here. A camera's serial is printed
# on it and listed by `rs-enumerate-devices`; its calibration file is what
# `handover calibrate camera` writes (the table camera: the board on the hand).
name: lab_franka_netft
description: Lab template - real FR3 and Franka Hand, ATI Net F/T, RealSense cameras, microphone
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
  camera:
    backend: realsense
    serial: <your table camera's serial number>
    width: 640
    height: 480
    fps: 30
    calibration: lab_table_camera.json   # handover calibrate camera --profile my_lab
  human:
    backend: camera                     # the person from depth frames: body, hand, height
    person_camera:                      # behind or beside the arm, looking at where people stand
      backend: realsense
      serial: <your person camera's serial number>
      width: 640
      height: 480
      fps: 30
      calibration: lab_person_camera.json   # its pose in the base frame (see the README)
    rate_hz: 15
    stride: 2                           # every 2nd pixel of 640x480: 8 ms a frame, as accurate
    table_x_m: [0.10, 1.00]             # the table top in the base frame (m): measure yours
    table_y_m: [-0.65, 0.65]
    table_z_m: 0.0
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
