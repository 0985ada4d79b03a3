"""franky-sim as a lock-step (or fixed-deadline) FR3 simulator on loopback, with the
run-time patches this harness needs, and a log of everything it applied.

Run by run.py as a subprocess (with a hard timeout):

    python sim_server.py --system DIR --log server.npz [--stepping lockstep|deadline]

It prints one line `READY {json}` on stdout once it listens, and `DONE {json}` at the end.
It ends when the client disconnects after a motion, on SIGTERM/SIGINT, or after
--max-wall seconds, and always writes the log.

Patches (all applied here at run time to the installed franky-sim 1.0.4; nothing of it
is copied). Line numbers are franky-sim 1.0.4's:

P1  franka_server.py:357 `FrankaServer._setup_udp_connection` binds the UDP state socket
    to ("0.0.0.0", 0). Replaced by a version that binds it to the server's own (loopback)
    hostname. The TCP sockets (1337 robot, 1338 gripper) are bound to the hostname given
    here (127.0.0.1 by default; franky-sim's default candidates are 127.x.y.z too).
P2  franka_server.py:241-245 `ConnectCommand.handle` replies with a 12-byte header of size
    20 and the payload struct "<HH4x" (status as uint16, version, 4 pad bytes). libfranka's
    research interface (service_types.h: `Connect::Response` = `ResponseBase` with a
    uint8_t status, then `Version version` uint16_t, `#pragma pack(1)`) is 3 bytes: header
    size 15, payload "<BH". libfranka reads `status` from byte 0 and `version` from bytes
    1-2 and ignores extra bytes (it only checks size >= sizeof), so with franky-sim's reply
    it accepts the connection and reads version 0x0a00 = 2560 instead of 10. Replaced by a
    handler that sends the packed 3-byte payload.
P3  simulation_server.py:61-78 `SimulationServer.run_once` steps once per loop and then
    sleeps `0.001 - elapsed` (relative, line 78): 920 Hz measured here on an idle machine
    (the brief found ~700 Hz under load), and which tick a command lands in depends on
    the wall clock. Not used: this file runs its own loop (`serve`). `lockstep` steps
    physics exactly once per torque command that answers the newest state (a missed
    cycle only by the watchdog, --miss-period; a late command, answering an older state,
    replaces the held command without a step); `deadline` steps on absolute 1 ms
    deadlines (wall clock). Before the client connects the base is settled statically
    (system.settle_base); while no torque motion runs no physics is stepped and the
    frozen state is re-sent every 1 ms (every 20 ms between the torque motion's Move and
    its first command).
P4  base_simulator.py:708-770 `BaseRobot.state` never sets `O_ddP_O` (the base
    acceleration, which libfranka takes as the gravity vector; (0, 0, -9.81) on a level
    robot): it keeps its default (0, 0, 0) (franka_robot_state.py:163). libfranka's
    `Model::gravity(robot_state)` uses `robot_state.O_ddP_O` as gravity (libfranka
    src/model.cpp), so `pylibfranka.Model.gravity(state)` returned exact zeros. The state
    sent here has O_ddP_O = RobotParameters.gravity (FrankaRobotServer.robot_state, line
    243, overridden in a subclass).
P5  the scene (system.edit_scene): the platform and its six spring-damper joints, the arm
    joints' damping and frictionloss set to 0 (armature kept), link0's inertial, the tool
    site.

Not patched, checked: the "firmware" gravity franky-sim adds (base_simulator.py:486-494
`BaseRobot.torque_control`: pin.computeGeneralizedGravity on its own pinocchio model of
fr3_clean.urdf with a fixed base, plus the 0.73 kg end effector of RobotParameters at
(-0.01, 0, 0.03) m in the flange frame, gravity (0, 0, -9.81) in the arm's base frame) is a
fixed-base, level-mount gravity, independent of the platform's deflection: what a real
firmware does. It is not MuJoCo's qfrc_bias of the plant: it lacks the fingers (0.03 kg)
and puts the hand's centre of mass unrotated (MJCF: the hand is turned -45 deg about z), a
model error of up to 0.14 N·m against the plant's fixed-base gravity (system.verify). The
commanded torque is clipped to +-87/12 N·m (base_simulator.py:488), then the total
(command + gravity) again (mujoco_simulator.py:122). A missed command: every tick
re-applies the last command received (franka_robot_server.py:211-215, a zero-order hold
without limit; control_command_success_rate is a constant 1.0, base_simulator.py:739), so
no communication reflex is simulated. Timestep 1 ms (mujoco_simulator.py:425), integrator
implicitfast (fr3.xml:4, copied into the scene).
"""

from __future__ import annotations

import argparse
import json
import os
import select
import signal
import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import system as fsys  # noqa: E402

PATCHES = {
    "P1_udp_bind_loopback": "franka_server.py:357 FrankaServer._setup_udp_connection",
    "P2_connect_reply_layout": "franka_server.py:241-245 ConnectCommand.handle",
    "P3_lockstep_loop": "simulation_server.py:61-78 SimulationServer.run_once (not used)",
    "P4_state_O_ddP_O_gravity": "franka_robot_server.py:243 FrankaRobotServer.robot_state",
    "P5_scene": "mujoco_simulator.py scene tree before start() (system.edit_scene)",
}


# ---------------------------------------------------------------------- patches ----


def _patched_setup_udp_connection(self, network_udp_port: int):
    """P1: franky-sim's FrankaServer._setup_udp_connection with the UDP socket bound to
    the server's hostname (loopback) instead of 0.0.0.0."""
    import logging

    from franky_sim.franka_server import NonBlockingReceiver

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind((self.hostname, 0))
    sock.setblocking(False)
    self._FrankaServer__client_udp_port = network_udp_port
    self._FrankaServer__udp_socket = sock
    self._FrankaServer__udp_receiver = NonBlockingReceiver(sock)
    self._FrankaServer__message_id = 0
    logging.getLogger("franky_sim.franka_server").info(
        "Client connected. UDP port: %s (state socket bound to %s)", network_udp_port,
        sock.getsockname())


def _patched_connect_handle(self, server, command_type_struct: str = "I"):
    """P2: the Connect response as libfranka's research interface lays it out: header with
    size = header + 3, payload status (uint8) + version (uint16), packed."""
    import logging

    from franky_sim.franka_server import ConnectStatus, MessageHeader

    if server.udp_connected:
        logging.getLogger("franky_sim.franka_server").warning(
            "Received connect command but already connected.")
        return
    payload = struct.pack("<BH", ConnectStatus.kSuccess.value, server.library_version)
    header = MessageHeader(self.command_type, self.command_id, len(payload))
    try:
        self.client_socket.sendall(header.to_bytes(command_type_struct=command_type_struct)
                                   + payload)
    except BlockingIOError:
        pass
    server._setup_udp_connection(self.network_udp_port)


def apply_patches():
    import franky_sim.franka_server as fs

    if getattr(fs.FrankaServer, "_flexbase_patched", False):
        return
    fs.FrankaServer._original_setup_udp_connection = fs.FrankaServer._setup_udp_connection
    fs.FrankaServer._setup_udp_connection = _patched_setup_udp_connection
    fs.ConnectCommand._original_handle = fs.ConnectCommand.handle
    fs.ConnectCommand.handle = _patched_connect_handle
    fs.FrankaServer._flexbase_patched = True


def connect_reply_bytes(patched: bool, library_version: int = 10, command_id: int = 1):
    """The bytes franky-sim's Connect handler sends (original or P2), captured over a
    socketpair with a stand-in server: for the layout check in run.py and the test."""
    import franky_sim.franka_server as fs

    a, b = socket.socketpair()

    class Stub:
        udp_connected = False

        def __init__(self):
            self.library_version = library_version
            self.hostname = "127.0.0.1"

        def _setup_udp_connection(self, port):
            self.port = port

    handler = (_patched_connect_handle if patched
               else getattr(fs.ConnectCommand, "_original_handle", fs.ConnectCommand.handle))
    cmd = fs.ConnectCommand(command_id, a, 10, 4321)
    handler(cmd, Stub())
    a.close()
    data = b.recv(1024)
    b.close()
    return data


def parse_connect_reply(data: bytes) -> dict:
    """libfranka's reading of a Connect response: header (command, id, size: uint32 each),
    then status uint8 and version uint16 packed (service_types.h)."""
    command, command_id, size = struct.unpack("<III", data[:12])
    status, version = struct.unpack("<BH", data[12:15])
    return {"command": command, "command_id": command_id, "size": size, "bytes": len(data),
            "status": status, "version_as_libfranka_reads_it": version,
            "strict_ok": size == 15 and len(data) == 15 and status == 0}


# ----------------------------------------------------------------------- server ----


def make_server_class():
    from franky_sim import FrankaRobotServer

    class LoggedRobotServer(FrankaRobotServer):
        """FrankaRobotServer with P4 and a record of every UDP command it receives."""

        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.received = []  # (wall, sim_step, message_id, tau_J_d[7], finished)
            self.new_commands = 0
            self.sim_step = 0
            self.last_command_message_id = 0

        @property
        def robot_state(self):
            state = FrankaRobotServer.robot_state.fget(self)
            return state.replace(O_ddP_O=tuple(self.robot.robot_parameters.gravity))

        def _handle_udp_command(self, command_data: bytes):
            from franky_sim.franka_robot_protocol import UDPCommand

            cmd = UDPCommand.from_bytes(command_data)
            self.received.append((time.perf_counter(), self.sim_step, cmd.message_id,
                                  tuple(cmd.tau_J_d), bool(cmd.torque_command_finished)))
            if cmd.message_id > 0 and not cmd.torque_command_finished:
                self.new_commands += 1
                self.last_command_message_id = cmd.message_id
            super()._handle_udp_command(command_data)

        @property
        def control_mode(self):
            return self._FrankaRobotServer__control_mode.name

        @property
        def current_tau(self):
            return np.array(self._FrankaRobotServer__current_control_command.tau_J_d)

        @property
        def message_id(self):
            return self._FrankaServer__message_id

        def sockets(self):
            return [s for s in (self._FrankaServer__server_socket,
                                self._FrankaServer__tcp_socket,
                                self._FrankaServer__udp_socket) if s is not None]

    return LoggedRobotServer


IDLE_PERIOD_BEFORE_FIRST_COMMAND = 0.02  # s (wall)


class StepLog:
    def __init__(self):
        self.rows = {k: [] for k in (
            "step", "wall", "cmd_message_id", "held", "tau_cmd", "tau_applied", "gravity",
            "q", "dq", "base_q", "base_dq", "tool_pos", "tool_rot", "ncon", "sent_message_id",
            "lateness_steps", "fingers")}

    def add(self, **kw):
        for k, v in kw.items():
            self.rows[k].append(v)

    def arrays(self):
        return {k: np.array(v) for k, v in self.rows.items()}


def serve(args) -> dict:
    import mujoco

    apply_patches()
    from franky_sim.mujoco_simulator import MujocoSimulator

    system = fsys.System.load(args.system)
    sim = MujocoSimulator()
    sim.init()
    robot = sim.add_robot(initial_q=tuple(system.theta0))
    fsys.edit_scene(sim.scene)
    Server = make_server_class()
    rs = Server(robot, [args.host])
    rs.init()
    sim.start()  # franky-sim's compile and 100-step PD warm-up
    model, data = sim.model, sim.data
    ad = fsys.addresses(model)
    x_b = fsys.settle_base(model, data, tuple(system.theta0))
    if list(map(float, x_b)) != list(system.x_b0):
        raise RuntimeError(f"settled base {x_b} differs from system.json {system.x_b0}")
    data.qfrc_applied[:] = 0.0
    mujoco.mj_forward(model, data)
    robot._applied_torques = np.zeros(7)
    rs.process_commands()  # idle: franky-sim's hold command at its clock
    robot._post_step()  # finalise franky-sim's state bookkeeping at t = 0, no physics
    info = {"pid": os.getpid(), "host": args.host, "ports": [1337, 1338],
            "stepping": args.stepping, "miss_period": args.miss_period,
            "timestep": model.opt.timestep,
            "integrator": mujoco.mjtIntegrator(model.opt.integrator).name,
            "nq": model.nq, "nv": model.nv, "x_b0": [float(v) for v in x_b],
            "patches": PATCHES}
    print("READY " + json.dumps(info), flush=True)

    log = StepLog()
    cpu_start = time.process_time()  # this process's CPU from the first state on
    sent_at = {}  # message id -> (sim step, wall)
    stop = {"flag": False}

    def on_signal(*_):
        stop["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    def send():
        sent_at[rs.message_id] = (rs.sim_step, time.perf_counter())
        rs.send_state()

    def step(held: bool):
        if held:
            rs.missed += 1
        cmd_id = rs.last_command_message_id
        step_sent = sent_at.get(cmd_id, (rs.sim_step, 0.0))[0]
        tau_cmd = rs.current_tau
        applied = np.array(robot._applied_torques)
        gravity = np.array(robot._BaseRobot__data.g)
        sim.step()  # franky-sim: hand PD, mj_step, state bookkeeping
        rs.sim_step += 1
        log.add(step=rs.sim_step, wall=time.perf_counter(), cmd_message_id=cmd_id,
                held=held, tau_cmd=tau_cmd, tau_applied=applied, gravity=gravity,
                q=np.array(data.qpos[ad.arm_qpos]), dq=np.array(data.qvel[ad.arm_dof]),
                base_q=np.array(data.qpos[ad.base_qpos]),
                base_dq=np.array(data.qvel[ad.base_dof]),
                tool_pos=np.array(data.site_xpos[ad.tool_site]),
                tool_rot=np.array(data.site_xmat[ad.tool_site]), ncon=int(data.ncon),
                sent_message_id=rs.message_id, lateness_steps=rs.sim_step - 1 - step_sent,
                fingers=np.array(data.qpos[ad.finger_qpos]))
        send()

    rs.missed = 0
    rs.late_commands = 0
    had_client = had_motion = False
    started = False
    t_end = time.perf_counter() + args.max_wall
    next_idle = time.perf_counter()
    next_tick = time.perf_counter() + 1e-3
    last_event = time.perf_counter()
    overruns = 0
    reason = "max_wall"
    while not stop["flag"]:
        now = time.perf_counter()
        if now > t_end:
            break
        torque = rs.control_mode == "TORQUE"
        if args.stepping == "deadline":
            timeout = max(0.0, next_tick - now)
            time.sleep(timeout) if timeout > 0 else None
        else:
            if torque and started and args.miss_period > 0:
                timeout = max(0.0, last_event + args.miss_period - now)
            elif torque and started:
                timeout = 0.05
            else:
                timeout = max(0.0, min(next_idle - now, 0.02))
            try:
                select.select(rs.sockets(), [], [], timeout)
            except (OSError, ValueError):
                pass
        before = rs.new_commands
        rs.process_commands()
        new = rs.new_commands > before
        if rs.tcp_connected:
            had_client = True
        elif had_client and had_motion:
            reason = "client_disconnected"
            break
        torque = rs.control_mode == "TORQUE"
        had_motion |= torque
        now = time.perf_counter()
        if args.stepping == "deadline":
            if now < next_tick:
                continue
            if torque and (started or new):
                started = True
                step(held=not new)
            elif rs.udp_connected:
                send()
            next_tick += 1e-3
            if now > next_tick:  # the server itself is a tick late: skip, count
                missed_ticks = int((now - next_tick) / 1e-3) + 1
                overruns += missed_ticks
                next_tick += missed_ticks * 1e-3
            continue
        # On time: the command answers the latest state sent (before the first command
        # every state is the same frozen one). A late command (answering an older state,
        # after a stall) only replaces the held command: stepping on it would leave one
        # extra state in flight for good, since libfranka takes the newest state it has.
        on_time = new and rs.last_command_message_id == rs.message_id - 1
        if new and not on_time:
            rs.late_commands += 1
        if torque and on_time:
            started = True
            step(held=False)
            last_event = time.perf_counter()
        elif torque and started:
            if args.miss_period > 0 and now - last_event >= args.miss_period:
                step(held=True)
                last_event = time.perf_counter()
        elif rs.udp_connected and now >= next_idle:  # idle: the frozen state
            send()
            # Every 1 ms; after the torque motion's Move and before its first command every
            # 20 ms, so that the first command (libfranka's startMotion and first readOnce
            # take one or two states) almost surely answers the newest state: a command
            # answering an older one is not stepped (see on_time), and the client's clock
            # (its sum of libfranka's Durations, i.e. of message ids) would run ahead.
            next_idle = now + (IDLE_PERIOD_BEFORE_FIRST_COMMAND if torque else 1e-3)
        elif now >= next_idle:
            next_idle = now + 1e-3
    if stop["flag"]:
        reason = "signal"
    rec = rs.received
    out = log.arrays()
    out["recv_wall"] = np.array([r[0] for r in rec])
    out["recv_step"] = np.array([r[1] for r in rec])
    out["recv_message_id"] = np.array([r[2] for r in rec])
    out["recv_tau"] = np.array([r[3] for r in rec]).reshape(-1, 7)
    out["recv_finished"] = np.array([r[4] for r in rec])
    ids = sorted(sent_at)
    out["sent_id"] = np.array(ids)
    out["sent_step"] = np.array([sent_at[i][0] for i in ids])
    out["sent_wall"] = np.array([sent_at[i][1] for i in ids])
    np.savez(args.log, **out)
    cpu = time.process_time() - cpu_start
    summary = {"reason": reason, "steps": rs.sim_step, "commands": rs.new_commands,
               "cpu_s": cpu, "cpu_per_step_us": 1e6 * cpu / max(rs.sim_step, 1),
               "missed_cycles": rs.missed, "late_commands_superseded": rs.late_commands,
               "server_overrun_ticks": overruns,
               "max_ncon": int(max(out["ncon"])) if len(out["ncon"]) else 0}
    rs.cleanup()
    return summary


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--system", required=True, help="directory written by system.build")
    ap.add_argument("--log", required=True, help="output .npz")
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--stepping", choices=["lockstep", "deadline"], default="lockstep")
    ap.add_argument("--miss-period", type=float, default=0.05,
                    help="lockstep: wall seconds without a command that count as one "
                         "missed 1 ms cycle (stepped with the held command); 0: never")
    ap.add_argument("--max-wall", type=float, default=120.0)
    args = ap.parse_args()
    summary = serve(args)
    print("DONE " + json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
