"""Write ``iras_trainer.urdf``: two 5-joint laparoscopic instruments about two trocars.

Run ``python models/urdf/generate_urdf.py`` after changing a number here; the URDF is committed.

Chain per arm (joint axes chosen so the tip pose equals eq 3.1, R = Ry(q2) Rx(q1) Rz(q3)):
world -(fixed, trocar pose)- trocar -(yaw q2, y)- yaw_link -(pitch q1, x)- pitch_link
-(roll q3, z)- roll_link -(translation q4, z)- instrument (frame at the tip) -(grasp q5, x)- jaw

Masses and inertias (about the centre of mass, kg and kg*m^2), chosen for a 5 mm laparoscopic
instrument with its handle on a compact spherical mechanism (Fig 3-4):
- yaw_link, the outer arc of the spherical mechanism: 0.25 kg at the centre of motion,
  I = (1.0, 1.5, 1.0)e-3.
- pitch_link, the inner arc with the sliding block: 0.15 kg at the centre, I = 5e-4 each axis.
- roll_link, the roller carrier round the shaft at the trocar: 0.05 kg, I = 2e-5 each axis.
- instrument: a 0.40 m stainless shaft (0.08 kg, its centre 0.20 m behind the tip) plus the
  handle (0.22 kg, 0.42 m behind the tip): 0.30 kg with its centre of mass 0.3613 m behind the tip,
  Ixx = Iyy = 4.2e-3 (rod m L^2/12 + handle box, both moved to the common centre), Izz = 2.0e-4.
- jaw: the moving handle ring and the jaw it drives, lumped on the grasp joint: 0.02 kg,
  I = 2e-5 each axis (0.02 kg at a 30 mm lever).
Joint damping (N*m*s/rad or N*s/m): pitch, yaw 0.002; roll 1e-4; translation 0.5; grasp 1e-4.
Effort limits: pitch, yaw 5 N*m; roll 0.5 N*m; translation 20 N (3.2.1: 17 N pull); grasp 1 N*m
(16 N at a 30 mm lever, 3.2.1).
"""

from __future__ import annotations

from pathlib import Path

TROCARS = {"left": (-0.05, 0.0, 0.0), "right": (0.05, 0.0, 0.0)}
COLOURS = {"left": "0.10 0.35 0.95 1", "right": "0.95 0.50 0.05 1"}
PI = 3.141592653589793
LIMITS = {
    "pitch": (-PI / 3, PI / 3, 5.0, 3.0, 0.002),
    "yaw": (-PI / 3, PI / 3, 5.0, 3.0, 0.002),
    "roll": (-PI, PI, 0.5, 6.0, 1e-4),
    "translation": (0.0, 0.35, 20.0, 0.5, 0.5),
    "grasp": (0.0, PI / 3, 1.0, 6.0, 1e-4),
}


def inertial(m, xyz, i):
    return (
        f'    <inertial><origin xyz="{xyz}"/><mass value="{m}"/>'
        f'<inertia ixx="{i[0]}" ixy="0" ixz="0" iyy="{i[1]}" iyz="0" izz="{i[2]}"/></inertial>\n'
    )


def visual(geom, xyz, material, rpy="0 0 0"):
    return (
        f'    <visual><origin xyz="{xyz}" rpy="{rpy}"/><geometry>{geom}</geometry>'
        f'<material name="{material}"/></visual>\n'
    )


def joint(name, kind, parent, child, axis, arm):
    lo, hi, eff, vel, damp = LIMITS[name]
    return (
        f'  <joint name="{arm}_{name}" type="{kind}">\n'
        f'    <parent link="{parent}"/><child link="{child}"/>\n'
        f'    <origin xyz="0 0 0"/><axis xyz="{axis}"/>\n'
        f'    <limit lower="{lo:.12g}" upper="{hi:.12g}" effort="{eff}" velocity="{vel}"/>\n'
        f'    <dynamics damping="{damp}"/>\n'
        f"  </joint>\n"
    )


def arm_links(arm):
    p = arm
    x, y, z = TROCARS[arm]
    s = f"  <!-- ===== {arm} instrument ===== -->\n"
    s += f'  <link name="{p}_trocar">\n'
    s += visual('<cylinder radius="0.008" length="0.02"/>', "0 0 0", "trocar_grey")
    s += "  </link>\n"
    s += f'  <joint name="{p}_trocar_mount" type="fixed"><parent link="world"/>'
    s += f'<child link="{p}_trocar"/><origin xyz="{x} {y} {z}" rpy="{PI} 0 0"/></joint>\n'
    s += f'  <link name="{p}_yaw_link">\n' + inertial(0.25, "0 0 0", (1.0e-3, 1.5e-3, 1.0e-3))
    s += visual('<box size="0.006 0.006 0.12"/>', "0.05 0 -0.06", "arc_grey")
    s += "  </link>\n"
    s += f'  <link name="{p}_pitch_link">\n' + inertial(0.15, "0 0 0", (5e-4, 5e-4, 5e-4))
    s += visual('<box size="0.10 0.006 0.006"/>', "0 0.045 -0.06", "arc_grey")
    s += "  </link>\n"
    s += f'  <link name="{p}_roll_link">\n' + inertial(0.05, "0 0 0", (2e-5, 2e-5, 2e-5))
    s += visual('<cylinder radius="0.006" length="0.012"/>', "0 0 -0.01", "arc_grey")
    s += "  </link>\n"
    s += f'  <link name="{p}_instrument">\n'
    s += inertial(0.30, "0 0 -0.3613", (4.2e-3, 4.2e-3, 2.0e-4))
    s += visual('<cylinder radius="0.0025" length="0.40"/>', "0 0 -0.20", f"{p}_colour")
    s += visual('<box size="0.022 0.030 0.09"/>', "0 0 -0.43", f"{p}_colour")
    s += visual('<box size="0.008 0.060 0.010"/>', "0 0.03 -0.46", f"{p}_colour")
    s += visual('<box size="0.004 0.004 0.012"/>', "0 0.0015 -0.006", "jaw_steel")
    s += "  </link>\n"
    s += f'  <link name="{p}_jaw">\n' + inertial(0.02, "0 0 0.006", (2e-5, 2e-5, 2e-5))
    s += visual('<box size="0.004 0.004 0.012"/>', "0 -0.0015 0.006", "jaw_steel")
    s += "  </link>\n"
    s += joint("yaw", "revolute", f"{p}_trocar", f"{p}_yaw_link", "0 1 0", p)
    s += joint("pitch", "revolute", f"{p}_yaw_link", f"{p}_pitch_link", "1 0 0", p)
    s += joint("roll", "revolute", f"{p}_pitch_link", f"{p}_roll_link", "0 0 1", p)
    s += joint("translation", "prismatic", f"{p}_roll_link", f"{p}_instrument", "0 0 1", p)
    s += joint("grasp", "revolute", f"{p}_instrument", f"{p}_jaw", "1 0 0", p)
    return s


def transmissions():
    s = "  <!-- actuators in project order: per arm pitch, yaw, roll, translation, grasp -->\n"
    for arm in TROCARS:
        for j in ("pitch", "yaw", "roll", "translation", "grasp"):
            s += (
                f'  <transmission name="{arm}_{j}_transmission" type="SimpleTransmission">'
                f'<joint name="{arm}_{j}"/><actuator name="{arm}_{j}_motor"/></transmission>\n'
            )
    return s


def main() -> None:
    out = '<?xml version="1.0"?>\n'
    out += "<!-- Generated by generate_urdf.py: the numbers are documented there. -->\n"
    out += '<robot name="iras_trainer">\n'
    out += '  <material name="trocar_grey"><color rgba="0.5 0.5 0.5 1"/></material>\n'
    out += '  <material name="arc_grey"><color rgba="0.7 0.7 0.72 1"/></material>\n'
    out += '  <material name="jaw_steel"><color rgba="0.8 0.8 0.85 1"/></material>\n'
    for arm, c in COLOURS.items():
        out += f'  <material name="{arm}_colour"><color rgba="{c}"/></material>\n'
    out += '  <link name="world"/>\n'
    for arm in TROCARS:
        out += arm_links(arm)
    out += transmissions()
    out += "</robot>\n"
    path = Path(__file__).with_name("iras_trainer.urdf")
    path.write_text(out)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
