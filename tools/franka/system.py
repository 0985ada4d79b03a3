"""The simulated system, twice: franky-sim's MuJoCo scene (edited in memory) and the same
system as flexbase's URDF + overlay + scenario, generated into a directory at run time.

The system: franky-sim's FR3 (its MJCF `assets/fr3.xml`, with the Franka Hand and its two
fingers) on the 80 kg platform of `models/panda_mobile_6dof.urdf`, whose tyres are six
spring-damper joints at the centre of the wheel contacts on the ground (z = 0): slide x,
slide y, slide z, hinge roll (x), pitch (y), yaw (z), with K_b and D_b of
`models/panda_mobile_6dof.overlay.toml`. The FR3's `link0` sits on the platform at
MOUNT = (0.2, 0, 0.5) m in the platform frame: on its top face (0.5 m above the ground),
0.2 m ahead of its centre, the mount of `panda_mobile_6dof.urdf`.

Nothing of franky-sim is copied into the repository: its MJCF and `fr3_clean.urdf` are read
from the installed package (site-packages) every time.

Scene edits (`edit_scene`, applied to franky-sim's `MujocoSimulator.scene` before
`start()`):
- the robot body is moved into a `platform` body (80 kg, CoM 0.325 m above the ground,
  principal inertia 3.216667, 5.083333, 6.666667 kg·m²) with the six base joints
  (`stiffness` = K_b, `damping` = D_b, `springref` 0, no armature, friction or limits);
- the arm joints' `damping` and `frictionloss` are set to 0 (flexbase models no joint
  friction); their `armature` (0.195 kg·m² joints 1-4, 0.074 joints 5-7) is kept;
- `fr3_link0` gets the inertial of `fr3_clean.urdf`'s `link0` (2.3966 kg): in fr3.xml it
  has none, and MuJoCo infers 2.82 kg from the visual meshes at water density. On a
  fixed base that mass never mattered; on the platform it does;
- a site `tool` at the Franka Hand TCP (hand frame, 0.1034 m along z: franky-sim's `tcp`).
The fingers (0.015 kg each, slide joints held by franky-sim's PD at 0.02 m) stay as they
are; flexbase gets them as rigid links at 0.02 m.
"""

from __future__ import annotations

import copy
import json
import math
import tomllib
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
MODELS = REPO / "models"
PLATFORM_URDF = MODELS / "panda_mobile_6dof.urdf"
PLATFORM_OVERLAY = MODELS / "panda_mobile_6dof.overlay.toml"

#: Where link0 sits in the platform frame (m): the platform's top, 0.2 m ahead.
MOUNT = (0.2, 0.0, 0.5)
#: The arm's initial posture θ0 (rad): the Panda/FR3 "ready" posture, tool pointing down.
THETA0 = (0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)
#: Franky-sim's TCP: 0.1034 m along the hand's z (RobotParameters.ee_tcp_xyz).
TOOL_IN_HAND = (0.0, 0.0, 0.1034)
#: Initial finger opening (m), franky-sim's DEFAULT_HAND_INITIAL_WIDTH / 2 per finger.
FINGER_Q = 0.02
GRAVITY = (0.0, 0.0, -9.81)
PREFIX = "robot0_"  # franky-sim's name prefix of the first robot
BASE_JOINTS = ("base_x", "base_y", "base_z", "base_roll", "base_pitch", "base_yaw")
ARM_JOINTS = tuple(f"fr3_joint{i}" for i in range(1, 8))

# The task (pose) and gains: scenarios/panda6_reach_proposed.toml's, and the projected
# null-space term of panda6_reach_nullspace.toml.
STIFFNESS = [1500.0, 1500.0, 1500.0, 100.0, 100.0, 100.0]
DAMPING = [150.0, 150.0, 150.0, 6.0, 6.0, 6.0]
NULLSPACE_STIFFNESS = [2.0] * 7
NULLSPACE_DAMPING = [1.0, 1.0, 0.5, 0.5, 0.3, 0.3, 0.1]
ITERATIONS = 5
#: The reach: +0.1 m in x and -0.05 m in z from the start pose, a quintic smoothstep from
#: REACH_START to REACH_END (s), then a hold.
REACH = (0.1, 0.0, -0.05)
REACH_START, REACH_END = 0.2, 1.2


def franky_assets() -> Path:
    import franky_sim

    return Path(franky_sim.__file__).parent / "assets"


# ----------------------------------------------------------------- base parameters ----


@dataclass
class BaseParameters:
    joints: list
    stiffness: list
    damping: list
    platform_mass: float
    platform_com: list
    platform_inertia: list  # ixx, iyy, izz (the URDF's off-diagonals are zero)


def base_parameters() -> BaseParameters:
    overlay = tomllib.loads(PLATFORM_OVERLAY.read_text())
    base = overlay["base"]
    assert tuple(base["joints"]) == BASE_JOINTS, base["joints"]
    root = ET.parse(PLATFORM_URDF).getroot()
    platform = next(l for l in root.findall("link") if l.get("name") == "platform")
    inertial = platform.find("inertial")
    i = inertial.find("inertia").attrib
    assert all(float(i[k]) == 0.0 for k in ("ixy", "ixz", "iyz"))
    assert inertial.find("origin").get("rpy", "0 0 0").split() == ["0", "0", "0"]
    return BaseParameters(
        joints=list(BASE_JOINTS),
        stiffness=[float(v) for v in base["stiffness"]],
        damping=[float(v) for v in base["damping"]],
        platform_mass=float(inertial.find("mass").get("value")),
        platform_com=[float(v) for v in inertial.find("origin").get("xyz").split()],
        platform_inertia=[float(i["ixx"]), float(i["iyy"]), float(i["izz"])],
    )


def link0_inertial() -> dict:
    """fr3_clean.urdf's link0 inertial (read from the installed franky-sim)."""
    root = ET.parse(franky_assets() / "fr3_clean.urdf").getroot()
    link = next(l for l in root.findall("link") if l.get("name") == "link0")
    inertial = link.find("inertial")
    i = {k: float(v) for k, v in inertial.find("inertia").attrib.items()}
    assert inertial.find("origin").get("rpy").split() == ["0", "0", "0"]
    return {
        "mass": float(inertial.find("mass").get("value")),
        "com": [float(v) for v in inertial.find("origin").get("xyz").split()],
        "inertia": i,
    }


# --------------------------------------------------------------------- MJCF edits ----


def edit_scene(scene: ET.Element, base: BaseParameters | None = None) -> None:
    """Edit franky-sim's scene tree (one robot, `add_robot()` done, not started)."""
    base = base or base_parameters()
    worldbody = scene.find("worldbody")
    robot = next(b for b in worldbody.findall("body") if b.get("name") == PREFIX + "base")
    worldbody.remove(robot)
    platform = ET.SubElement(worldbody, "body", name="platform", pos="0 0 0")
    ET.SubElement(
        platform,
        "inertial",
        pos=" ".join(repr(v) for v in base.platform_com),
        mass=repr(base.platform_mass),
        diaginertia=" ".join(repr(v) for v in base.platform_inertia),
    )
    kinds = [("slide", "1 0 0"), ("slide", "0 1 0"), ("slide", "0 0 1"),
             ("hinge", "1 0 0"), ("hinge", "0 1 0"), ("hinge", "0 0 1")]
    for name, (kind, axis), k, d in zip(base.joints, kinds, base.stiffness, base.damping):
        ET.SubElement(platform, "joint", name=name, type=kind, axis=axis, pos="0 0 0",
                      stiffness=repr(k), damping=repr(d), springref="0", armature="0",
                      frictionloss="0", limited="false")
    # A visual box only (no contacts, no mass): the platform body from 0.15 to 0.5 m.
    ET.SubElement(platform, "geom", type="box", size="0.4 0.3 0.175", pos="0 0 0.325",
                  contype="0", conaffinity="0", group="2", mass="0", rgba="0.3 0.3 0.35 1")
    robot.set("pos", " ".join(repr(v) for v in MOUNT))
    platform.append(robot)

    bodies = {b.get("name"): b for b in robot.iter("body")}
    link0 = bodies[PREFIX + "fr3_link0"]
    assert link0.find("inertial") is None, "fr3.xml's link0 now has an inertial: re-check"
    l0 = link0_inertial()
    i = l0["inertia"]
    link0.insert(0, ET.Element(
        "inertial", pos=" ".join(repr(v) for v in l0["com"]), mass=repr(l0["mass"]),
        fullinertia=" ".join(repr(i[k]) for k in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"))))
    for j in robot.iter("joint"):
        if j.get("name", "").startswith(PREFIX + "fr3_joint"):
            j.set("damping", "0")
            j.set("frictionloss", "0")
    ET.SubElement(bodies[PREFIX + "hand"], "site", name="tool",
                  pos=" ".join(repr(v) for v in TOOL_IN_HAND))


def build_mjmodel():
    """The edited scene compiled as franky-sim's `_start` does (timestep, gravity), without
    a server: for checks and the settled base."""
    import mujoco
    from franky_sim.mujoco_simulator import MujocoSimulator

    sim = MujocoSimulator()
    sim.init()
    sim.add_robot(initial_q=THETA0)
    edit_scene(sim.scene)
    xml = ET.tostring(sim.scene, encoding="unicode")
    model = mujoco.MjModel.from_xml_string(xml)
    model.opt.gravity[:] = GRAVITY
    model.opt.timestep = 0.001
    sim.cleanup()
    return model, xml


@dataclass
class Addresses:
    base_qpos: list
    base_dof: list
    arm_qpos: list
    arm_dof: list
    finger_qpos: list
    finger_dof: list
    tool_site: int


def addresses(model) -> Addresses:
    import mujoco

    def joint(name):
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        assert j >= 0, name
        return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])

    b = [joint(n) for n in BASE_JOINTS]
    a = [joint(PREFIX + n) for n in ARM_JOINTS]
    f = [joint(PREFIX + n) for n in ("finger_joint1", "finger_joint2")]
    return Addresses(
        base_qpos=[x[0] for x in b], base_dof=[x[1] for x in b],
        arm_qpos=[x[0] for x in a], arm_dof=[x[1] for x in a],
        finger_qpos=[x[0] for x in f], finger_dof=[x[1] for x in f],
        tool_site=int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "tool")),
    )


def set_configuration(model, data, x_b, theta, finger=FINGER_Q):
    import mujoco

    ad = addresses(model)
    data.qpos[:] = 0.0
    data.qvel[:] = 0.0
    data.qpos[ad.base_qpos] = x_b
    data.qpos[ad.arm_qpos] = theta
    data.qpos[ad.finger_qpos] = finger
    mujoco.mj_forward(model, data)


def settle_base(model, data, theta=THETA0, tol=1e-15, max_iter=500) -> np.ndarray:
    """The base's static equilibrium with the arm held rigid at θ (and the fingers at
    FINGER_Q): K_b x = −g_b(x, θ), by the contraction x ← −K_b⁻¹ g_b(x, θ) from 0
    with MuJoCo's qfrc_bias at zero velocity (gravity only). Leaves data at that state."""
    ad = addresses(model)
    k = np.array([model.jnt_stiffness[model.dof_jntid[d]] for d in ad.base_dof])
    x = np.zeros(6)
    for _ in range(max_iter):
        set_configuration(model, data, x, theta)
        x_new = -np.array(data.qfrc_bias[ad.base_dof]) / k
        if np.max(np.abs(x_new - x)) <= tol:
            x = x_new
            break
        x = x_new
    else:
        raise RuntimeError("base settle did not converge")
    set_configuration(model, data, x, theta)
    return x


def quat_wxyz(rotation: np.ndarray) -> list:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.asarray(rotation, dtype=float).reshape(9))
    if q[0] < 0:
        q = -q
    return [float(v) for v in q / np.linalg.norm(q)]


# ---------------------------------------------------------------- flexbase model ----


def _rpy(rotation: np.ndarray) -> tuple:
    """URDF rpy of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r = np.asarray(rotation)
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def _quat_to_mat(q) -> np.ndarray:
    import mujoco

    m = np.zeros(9)
    mujoco.mju_quat2Mat(m, np.asarray(q, dtype=float))
    return m.reshape(3, 3)


def _fmt(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _inertial_from_body(model, body) -> ET.Element:
    """A URDF <inertial> equal to MuJoCo's compiled body inertia (principal axes)."""
    el = ET.Element("inertial")
    rot = _quat_to_mat(model.body_iquat[body])
    ET.SubElement(el, "origin", xyz=_fmt(model.body_ipos[body]), rpy=_fmt(_rpy(rot)))
    ET.SubElement(el, "mass", value=repr(float(model.body_mass[body])))
    i = model.body_inertia[body]
    ET.SubElement(el, "inertia", ixx=repr(float(i[0])), iyy=repr(float(i[1])),
                  izz=repr(float(i[2])), ixy="0", ixz="0", iyz="0")
    return el


def make_urdf(model) -> str:
    """Our six base joints and the platform (from models/panda_mobile_6dof.urdf), the
    installed franky-sim fr3_clean.urdf (links renamed `fr3_…`, its accelerometer frames
    and non-standard joint elements dropped) on the platform at MOUNT, and the Franka Hand
    and fingers with MuJoCo's compiled inertias (fr3_clean.urdf has no hand)."""
    import mujoco

    robot = ET.Element("robot", name="fr3_mobile_6dof")
    src = ET.parse(PLATFORM_URDF).getroot()
    keep_links = {"world", "platform"} | {f"base_virtual{i}" for i in range(5)}
    for el in src:
        if el.tag == "link" and el.get("name") in keep_links:
            robot.append(copy.deepcopy(el))
        elif el.tag == "joint" and el.get("name") in BASE_JOINTS:
            robot.append(copy.deepcopy(el))

    fr3 = ET.parse(franky_assets() / "fr3_clean.urdf").getroot()
    rename = lambda n: "fr3_" + n  # noqa: E731
    skip = lambda n: "accelerometer" in n  # noqa: E731
    for el in fr3:
        name = el.get("name")
        if skip(name):
            continue
        if el.tag == "link":
            link = ET.SubElement(robot, "link", name=rename(name))
            if el.find("inertial") is not None:
                link.append(copy.deepcopy(el.find("inertial")))
        elif el.tag == "joint":
            if skip(el.find("child").get("link")):
                continue
            j = ET.SubElement(robot, "joint", name=rename(name), type=el.get("type"))
            for tag in ("origin", "parent", "child", "axis", "limit"):
                sub = el.find(tag)
                if sub is None:
                    continue
                sub = copy.deepcopy(sub)
                if tag in ("parent", "child"):
                    sub.set("link", rename(sub.get("link")))
                j.append(sub)
    mount = ET.SubElement(robot, "joint", name="fr3_mount", type="fixed")
    ET.SubElement(mount, "parent", link="platform")
    ET.SubElement(mount, "child", link="fr3_base")
    ET.SubElement(mount, "origin", xyz=_fmt(MOUNT), rpy="0 0 0")

    body = lambda n: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, PREFIX + n)  # noqa
    hand, link7 = body("hand"), body("fr3_link7")
    assert model.body_parentid[hand] == link7
    # fr3_link8 (the flange) is link7 shifted 0.107 m along z, as the MJCF's hand position.
    assert np.allclose(model.body_pos[hand], [0, 0, 0.107], atol=0, rtol=0)
    j = ET.SubElement(robot, "joint", name="fr3_hand_joint", type="fixed")
    ET.SubElement(j, "parent", link="fr3_link8")
    ET.SubElement(j, "child", link="fr3_hand")
    ET.SubElement(j, "origin", xyz="0 0 0", rpy=_fmt(_rpy(_quat_to_mat(model.body_quat[hand]))))
    link = ET.SubElement(robot, "link", name="fr3_hand")
    link.append(_inertial_from_body(model, hand))
    for finger, jname in (("left_finger", "finger_joint1"), ("right_finger", "finger_joint2")):
        b = body(finger)
        assert model.body_parentid[b] == hand
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, PREFIX + jname)
        rot = _quat_to_mat(model.body_quat[b])
        pos = model.body_pos[b] + rot @ (model.jnt_axis[jid] * FINGER_Q)
        j = ET.SubElement(robot, "joint", name=f"fr3_{finger}_joint", type="fixed")
        ET.SubElement(j, "parent", link="fr3_hand")
        ET.SubElement(j, "child", link=f"fr3_{finger}")
        ET.SubElement(j, "origin", xyz=_fmt(pos), rpy=_fmt(_rpy(rot)))
        link = ET.SubElement(robot, "link", name=f"fr3_{finger}")
        link.append(_inertial_from_body(model, b))
    ET.indent(robot)
    header = ("<?xml version=\"1.0\"?>\n<!-- Generated by tools/franka/system.py from "
              "models/panda_mobile_6dof.urdf and the installed franky-sim's fr3_clean.urdf "
              "and fr3.xml (hand, fingers). Not to be committed. -->\n")
    return header + ET.tostring(robot, encoding="unicode") + "\n"


def armature_values(model) -> dict:
    ad = addresses(model)
    return {n: float(model.dof_armature[d]) for n, d in zip(ARM_JOINTS, ad.arm_dof)}


def make_overlay(base: BaseParameters, armature: dict | None) -> str:
    lines = [
        "# Generated by tools/franka/system.py. Units SI.",
        f"gravity = [{', '.join(repr(v) for v in GRAVITY)}]",
        'tool_frame = "tool"',
        "",
        "[base]",
        f"joints = [{', '.join(repr(j) for j in base.joints)}]".replace("'", '"'),
        f"stiffness = [{', '.join(repr(v) for v in base.stiffness)}]",
        f"damping = [{', '.join(repr(v) for v in base.damping)}]",
        "",
        "[[frames]]",
        'name = "tool"',
        'link = "fr3_hand"',
        f"origin = {{ xyz = [{', '.join(repr(v) for v in TOOL_IN_HAND)}] }}",
    ]
    if armature:
        lines += ["", "# MuJoCo's dof_armature of the arm joints (kg·m²)", "[armature]"]
        lines += [f"{n} = {v!r}" for n, v in armature.items()]
    return "\n".join(lines) + "\n"


def _toml_list(v) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def make_scenario(variant: str, duration: float, x_b0, target0, *, hold_only=False,
                  nullspace=True) -> str:
    """The scenario both sides run: flexbase simulate (RK4, 1 ms, the law sampled at
    1 kHz with a zero-order hold) and the client (which takes the controller and the
    target signal from it)."""
    lines = [
        f'name = "fr3_mobile6_{"hold" if hold_only else "reach"}_{variant}"',
        'description = "FR3 (franky-sim MJCF) on the 6-DoF platform: pose task, '
        + ("hold" if hold_only else "reach +0.1 m x, -0.05 m z") + f', {variant}"',
        "",
        "[model]",
        'file = "system.urdf"',
        'overlay = "system.overlay.toml"',
        "",
        "[controller]",
        f'variant = "{variant}"',
        'task = "pose"',
        f"stiffness = {_toml_list(STIFFNESS)}",
        f"damping = {_toml_list(DAMPING)}",
        f"iterations = {ITERATIONS}",
    ]
    if nullspace:
        lines += [
            "",
            "[controller.nullspace]",
            f"stiffness = {_toml_list(NULLSPACE_STIFFNESS)}",
            f"damping = {_toml_list(NULLSPACE_DAMPING)}",
            'projection = "static"',
        ]
    lines += [
        "",
        "[initial]",
        f"theta = {_toml_list(THETA0)}",
        f"base_deflection = {_toml_list(x_b0)}",
        "",
        "[simulation]",
        f"duration = {float(duration)!r}",
        "step = 0.001",
        'integrator = "rk4"',
        'control = "sampled"',
        "control_rate = 1000.0",
        "",
        "[target]",
        f"offset = {_toml_list(target0)}",
    ]
    if not hold_only:
        lines.append("waypoints = [" + ", ".join([
            _toml_list([REACH_START] + [0.0] * 7),
            _toml_list([REACH_END, *REACH, 0.0, 0.0, 0.0, 0.0]),
        ]) + "]")
    lines += ["", "[output]", "figures = false"]
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------ build ----


@dataclass
class System:
    dir: str
    urdf: str
    overlay: str
    mjcf: str
    theta0: list
    x_b0: list
    target0: list  # tool pose at (x_b0, θ0): x, y, z, qw, qx, qy, qz
    mount: list
    armature: dict
    armature_in_flexbase: bool
    armature_note: str
    scenarios: dict = field(default_factory=dict)

    def save(self):
        Path(self.dir, "system.json").write_text(json.dumps(asdict(self), indent=1))

    @staticmethod
    def load(directory) -> "System":
        return System(**json.loads(Path(directory, "system.json").read_text()))


def flexbase_accepts_armature(urdf: str, overlay_with: str) -> tuple[bool, str]:
    import flexbase

    try:
        flexbase.Model.from_urdf(urdf, overlay_with)
        return True, "the overlay's [armature] table is read by this flexbase build"
    except ValueError as e:
        return False, f"this flexbase build rejects [armature]: {str(e).splitlines()[0]}"


def build(directory, *, armature: str = "auto", duration: float = 3.0,
          hold_duration: float = 1.5) -> System:
    """Writes system.urdf, system.overlay.toml, system.xml (the edited MJCF, for reading),
    the scenarios and system.json into `directory`. `armature`: "auto" (the [armature]
    table if this flexbase accepts it), "on", "off"."""
    import mujoco

    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    base = base_parameters()
    model, xml = build_mjmodel()
    data = mujoco.MjData(model)
    x_b0 = settle_base(model, data)
    ad = addresses(model)
    p0 = np.array(data.site_xpos[ad.tool_site])
    target0 = [float(v) for v in p0] + quat_wxyz(data.site_xmat[ad.tool_site].reshape(3, 3))
    urdf = make_urdf(model)
    arm = armature_values(model)
    with_arm = make_overlay(base, arm)
    accepted, note = flexbase_accepts_armature(urdf, with_arm)
    use = {"auto": accepted, "on": True, "off": False}[armature]
    if use and not accepted:
        raise ValueError(note)
    (d / "system.urdf").write_text(urdf)
    (d / "system.overlay.toml").write_text(make_overlay(base, arm if use else None))
    (d / "system.xml").write_text(xml)
    scenarios = {}
    for variant in ("proposed", "reference"):
        for hold, dur in ((False, duration), (True, hold_duration)):
            name = f"{'hold' if hold else 'reach'}_{variant}"
            (d / f"{name}.toml").write_text(
                make_scenario(variant, dur, x_b0, target0, hold_only=hold))
            scenarios[name] = str(d / f"{name}.toml")
    system = System(
        dir=str(d), urdf=str(d / "system.urdf"), overlay=str(d / "system.overlay.toml"),
        mjcf=str(d / "system.xml"), theta0=list(THETA0), x_b0=[float(v) for v in x_b0],
        target0=target0, mount=list(MOUNT), armature=arm, armature_in_flexbase=use,
        armature_note=note, scenarios=scenarios)
    system.save()
    return system


# ----------------------------------------------------------------------- checks ----


def firmware_gravity_model():
    """franky-sim's "firmware" gravity model, built as BaseRobot.__init__ does it:
    pinocchio from fr3_clean.urdf, fixed base, plus the end effector of RobotParameters
    (0.73 kg at (-0.01, 0, 0.03) m in the flange frame). Used only to check the server's
    logged gravity and to compare models."""
    import pinocchio as pin
    from franky_sim import RobotParameters

    p = RobotParameters()
    model = pin.buildModelFromUrdf(str(franky_assets() / "fr3_clean.urdf"))
    frame = model.frames[model.getFrameId("link8")]
    y = pin.Inertia(p.ee_mass, np.array(p.ee_com),
                    np.array(p.ee_inertia).reshape((3, 3), order="F"))
    model.inertias[frame.parentJoint] += frame.placement.act(y)
    model.gravity.linear = np.array(p.gravity)
    return model


def verify(system: System, samples: int = 8, seed: int = 3) -> dict:
    """MuJoCo (the edited MJCF) against flexbase (the generated URDF + overlay): tool pose,
    mass matrix (MuJoCo's minus its arm armature when flexbase has none), gravity torques,
    over random configurations around θ0 with base deflections of a few mm/mrad; the
    settled base against flexbase's converged estimate; the firmware's fixed-base gravity
    against the plant's at zero deflection."""
    import flexbase
    import mujoco
    import pinocchio as pin

    model, _ = build_mjmodel()
    data = mujoco.MjData(model)
    ad = addresses(model)
    fb = flexbase.Model.load(system.urdf, system.overlay)
    assert list(fb.joint_names) == list(BASE_JOINTS) + list(ARM_JOINTS), fb.joint_names
    idx = ad.base_dof + ad.arm_dof
    arm_armature = np.zeros(len(idx))
    if not system.armature_in_flexbase:
        arm_armature[6:] = [model.dof_armature[d] for d in ad.arm_dof]
    rng = np.random.default_rng(seed)
    worst = {"tool_position_m": 0.0, "tool_rotation": 0.0, "mass_matrix_rel": 0.0,
             "gravity_rel": 0.0}
    for s in range(samples):
        if s == 0:
            x_b, theta = np.zeros(6), np.array(THETA0)
        else:
            x_b = rng.uniform(-1, 1, 6) * np.array([0.01] * 3 + [0.01] * 3)
            theta = np.array(THETA0) + rng.uniform(-0.5, 0.5, 7)
        set_configuration(model, data, x_b, theta)
        q = np.concatenate([x_b, theta])
        p, r = fb.frame_pose(q, "tool")
        worst["tool_position_m"] = max(worst["tool_position_m"],
                                       float(np.max(np.abs(p - data.site_xpos[ad.tool_site]))))
        worst["tool_rotation"] = max(worst["tool_rotation"], float(np.max(np.abs(
            r - data.site_xmat[ad.tool_site].reshape(3, 3)))))
        m_full = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, data, m_full)
        m_mj = m_full[np.ix_(idx, idx)] - np.diag(arm_armature)
        m_fb = fb.mass_matrix(q)
        worst["mass_matrix_rel"] = max(worst["mass_matrix_rel"], float(
            np.max(np.abs(m_mj - m_fb)) / np.max(np.abs(m_fb))))
        g_mj = np.array(data.qfrc_bias[idx])
        g_fb = fb.gravity_torques(q)
        worst["gravity_rel"] = max(worst["gravity_rel"], float(
            np.max(np.abs(g_mj - g_fb)) / np.max(np.abs(g_fb))))
    # Settled base vs flexbase's converged estimate at θ0 (the target: the settled pose).
    ctl = flexbase.Controller(system.scenarios["hold_proposed"], iterations=200)
    out = ctl.step(np.array(THETA0), np.zeros(7), np.array(system.target0))
    estimate = np.array(out.base_estimate)
    # The firmware's gravity (fixed base, level) vs the plant's arm gravity at x_b = 0.
    fw = firmware_gravity_model()
    fwd = fw.createData()
    fw_gap = 0.0
    for s in range(samples):
        theta = np.array(THETA0) + (rng.uniform(-0.5, 0.5, 7) if s else 0.0)
        g_fw = pin.computeGeneralizedGravity(fw, fwd, theta)
        g_plant = fb.gravity_torques(np.concatenate([np.zeros(6), theta]))[6:]
        fw_gap = max(fw_gap, float(np.max(np.abs(g_fw - g_plant))))
    return {
        "samples": samples,
        "max_abs_tool_position_diff_m": worst["tool_position_m"],
        "max_abs_tool_rotation_entry_diff": worst["tool_rotation"],
        "max_rel_mass_matrix_diff": worst["mass_matrix_rel"],
        "max_rel_gravity_diff": worst["gravity_rel"],
        "mass_matrix_compared": ("MuJoCo qM (base + arm block) minus the arm armature"
                                 if not system.armature_in_flexbase else
                                 "MuJoCo qM (base + arm block), armature on both sides"),
        "settled_base_mujoco": system.x_b0,
        "settled_base_flexbase_estimate": [float(v) for v in estimate],
        "settled_base_max_abs_diff": float(np.max(np.abs(estimate - np.array(system.x_b0)))),
        "firmware_vs_plant_fixed_base_gravity_max_abs_nm": fw_gap,
        "total_mass_flexbase_kg": float(fb.total_mass),
        "total_mass_mujoco_kg": float(np.sum(model.body_mass)),
    }


if __name__ == "__main__":
    import argparse
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None, help="directory (default: a temporary one)")
    ap.add_argument("--armature", choices=["auto", "on", "off"], default="auto")
    args = ap.parse_args()
    out = args.out or tempfile.mkdtemp(prefix="fr3-system-")
    s = build(out, armature=args.armature)
    print(json.dumps({"dir": out, "x_b0": s.x_b0, "target0": s.target0,
                      "armature": s.armature_note, "verify": verify(s)}, indent=1))
