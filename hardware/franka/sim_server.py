"""Child process: franky-sim's MuJoCo simulator of one FR3 and hand, answering libfranka's
protocol on ``<host>:1337`` (robot) and ``<host>:1338`` (hand), with our table and objects
added to its scene and the wrist F/T served as an ATI Net F/T (RDT emulator) on the same host.

Started by ``hardware.franka.sim.FrankySim``: ``python -m hardware.franka.sim_server CONFIG``
with CONFIG a JSON object. Prints one line ``READY {...}`` once every port is bound, then runs
until SIGTERM or until its stdin closes (the parent is gone).
"""

from __future__ import annotations

import json
import signal
import sys
import threading
import xml.etree.ElementTree as ET

import numpy as np

TABLE_XML = ('<geom name="table" type="box" size="0.45 0.65 0.02" pos="0.55 0 -0.02" '
             'rgba="0.55 0.53 0.50 1" friction="0.8 0.01 0.0005"/>')


def _die_with_parent(on_exit) -> None:
    """The parent holds our stdin open; end of file means it is gone (whichever of its
    threads started us), so nothing is left running."""

    def watch() -> None:
        try:
            while sys.stdin.read(1024):
                pass
        except (OSError, ValueError):
            pass
        on_exit()

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def build_scene(sim, config: dict):
    """Add the robot, table, objects and the wrist F/T sensor to franky-sim's MJCF."""
    from hardware.mujoco.objects import object_body_xml

    robot = sim.add_robot(initial_q=tuple(config["initial_q"]),
                          initial_hand_width=float(config["hand_width"]))
    world = sim.worldbody
    if config.get("table", True):
        world.append(ET.fromstring(TABLE_XML))
        contact = sim.scene.find("contact")
        ET.SubElement(contact, "exclude", body1="robot0_fr3_link0", body2="world")
        ET.SubElement(contact, "exclude", body1="robot0_fr3_link1", body2="world")
    for i, (kind, color, x, y, yaw) in enumerate(config.get("objects", [])):
        world.append(ET.fromstring(object_body_xml(f"obj{i}", kind, color, x, y, yaw)))
    hand = world.find(".//body[@name='robot0_hand']")
    ET.SubElement(hand, "site", name="robot0_ft_site", pos="0 0 0", size="0.01", group="4")
    for body in world.iter("body"):  # the pads grip as in our own MuJoCo world
        if body.get("name") in ("robot0_left_finger", "robot0_right_finger"):
            for geom in body.iter("geom"):
                if geom.get("class", "").startswith("fingertip_pad"):
                    geom.set("friction", "1.5 0.02 0.001")
                    geom.set("condim", "6")
    sensor = ET.SubElement(sim.scene, "sensor")
    ET.SubElement(sensor, "force", name="ft_force", site="robot0_ft_site")
    ET.SubElement(sensor, "torque", name="ft_torque", site="robot0_ft_site")
    option = sim.scene.find("option")
    if option is not None:
        option.set("cone", "elliptic")
        option.set("impratio", "10")
    return robot


def main() -> None:
    config = json.loads(sys.argv[1])
    import franky_sim
    from franky_sim.mujoco_simulator import MujocoSimulator

    from hardware.netft.emulator import RDTEmulator

    wrench = np.zeros(6)
    lock = threading.Lock()
    emulator = None
    with MujocoSimulator() as sim:
        build_scene(sim, config)
        server = franky_sim.SimulationServer(sim, hostname_candidates=[config["host"]])
        try:
            server.init()
        except OSError as exc:
            print(f"FAILED cannot bind {config['host']}:1337/1338: {exc}", flush=True)
            sys.exit(3)
        model, data = sim.model, sim.data
        import mujoco

        f_adr = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "ft_force")]
        t_adr = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR,
                                                   "ft_torque")]

        def after_step(_sim) -> None:
            with lock:
                wrench[:3] = data.sensordata[f_adr:f_adr + 3]
                wrench[3:] = data.sensordata[t_adr:t_adr + 3]

        sim.register_post_step_callback(after_step)
        ft = config.get("ft")
        ready = {"host": server.robot_servers[0].hostname}
        if ft:
            def source() -> list[float]:
                with lock:
                    return wrench.tolist()

            emulator = RDTEmulator(source, config["host"], ft["port"], rate_hz=ft["rate_hz"],
                                   counts_per_force=ft["counts_per_force"],
                                   counts_per_torque=ft["counts_per_torque"],
                                   http_port=ft.get("http_port"))
            try:
                emulator.start()
            except OSError as exc:
                print(f"FAILED cannot bind the F/T emulator on {config['host']}: {exc}",
                      flush=True)
                server.cleanup()
                sys.exit(3)
            ready.update(ft_port=emulator.port, ft_url=emulator.http_url)

        def on_term(*_args) -> None:
            server.running = False

        signal.signal(signal.SIGTERM, on_term)
        signal.signal(signal.SIGINT, on_term)
        _die_with_parent(on_term)
        print("READY " + json.dumps(ready), flush=True)
        try:
            server.run_forever(realtime=float(config.get("realtime", 1.0)))
        finally:
            if emulator is not None:
                emulator.stop()
            server.cleanup()


if __name__ == "__main__":
    main()
