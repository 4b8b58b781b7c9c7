#!/usr/bin/env python3
"""Writes panda.urdf: the Franka Emika Panda from its published kinematic and dynamic parameters.

Kinematics: the modified (Craig) Denavit-Hartenberg parameters of the Panda datasheet. Joint i's
origin is Rot_x(alpha_{i-1}) Trans_x(a_{i-1}) Trans_z(d_i), i.e. xyz = (a, -sin(alpha) d, cos(alpha) d),
rpy = (alpha, 0, 0), axis z. Flange 0.107 m along z7; the hand is turned -45 deg about the flange z;
fingers slide along +-y of the hand 0.0584 m below it; the TCP is 0.1034 m below the hand.
Limits: datasheet joint position, velocity and torque limits.
Inertia: masses and centres of mass from published dynamic identification of the Panda (rounded);
inertia tensors are diagonal approximations. Collision and visual geometry: primitives only
(cylinders, spheres, boxes) sized to the real links.

Run: python3 make_panda_urdf.py > panda.urdf

Mesh variant: python3 make_panda_urdf.py --mesh DIR writes DIR/panda_mesh_description/ as robot
descriptions users bring are laid out: urdf/panda.urdf with package://panda_mesh_description/...
meshes, meshes/collision/<link>.obj and meshes/visual/<link>.obj, one OBJ per link holding each of
the link's primitives as its own object (a link made of a cylinder and a sphere is not convex: its
parts are). The TCP link is named panda_grasptarget, as in the Panda URDF that ships with PyBullet's
data. Collision meshes circumscribe the primitives (polygon vertices at r / cos(pi / n)), so that they
hold the solid they stand for; visual meshes are inscribed, as renderers take them.
"""
import math
import os
import sys

PI = math.pi
# (a_{i-1}, d_i, alpha_{i-1}) for joints 1..7, metres and radians.
DH = [(0.0, 0.333, 0.0), (0.0, 0.0, -PI / 2), (0.0, 0.316, PI / 2), (0.0825, 0.0, PI / 2),
      (-0.0825, 0.384, -PI / 2), (0.0, 0.0, PI / 2), (0.088, 0.0, PI / 2)]
FLANGE_D = 0.107
Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
DQ_MAX = [2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61]
TAU_MAX = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
FINGER_JOINT_Z = 0.0584
TCP_Z = 0.1034

# mass (kg), centre of mass (m, link frame), diagonal inertia about the COM (kg m^2)
INERTIA = {
    "panda_link0": (2.92, (-0.025, 0.0, 0.06), (0.025, 0.03, 0.03)),
    "panda_link1": (4.97, (0.0039, 0.0021, -0.0476), (0.0703, 0.0707, 0.0091)),
    "panda_link2": (0.647, (-0.0031, -0.0287, 0.0035), (0.0079, 0.0028, 0.0259)),
    "panda_link3": (3.23, (0.0275, 0.0393, -0.0665), (0.0372, 0.0361, 0.0108)),
    "panda_link4": (3.59, (-0.0532, 0.1044, 0.0275), (0.0259, 0.0195, 0.0283)),
    "panda_link5": (1.23, (-0.0120, 0.0411, -0.0384), (0.0355, 0.0294, 0.0086)),
    "panda_link6": (1.67, (0.0601, -0.0141, -0.0105), (0.0020, 0.0043, 0.0054)),
    "panda_link7": (0.735, (0.0105, -0.0043, 0.0616), (0.0125, 0.0100, 0.0048)),
    "panda_hand": (0.73, (0.0, 0.0, 0.03), (0.0025, 0.0005, 0.0025)),
    "panda_leftfinger": (0.015, (0.0, 0.0075, 0.027), (2.3e-6, 2.3e-6, 7.5e-7)),
    "panda_rightfinger": (0.015, (0.0, -0.0075, 0.027), (2.3e-6, 2.3e-6, 7.5e-7)),
}

# Geometry per link: ("cylinder", r, length, xyz, rpy) | ("sphere", r, xyz) | ("box", (sx,sy,sz), xyz)
ALONG_Y = (PI / 2, 0.0, 0.0)
ALONG_X = (0.0, PI / 2, 0.0)
GEOMETRY = {
    "panda_link0": [("cylinder", 0.09, 0.15, (-0.02, 0.0, 0.075), (0, 0, 0))],
    "panda_link1": [("cylinder", 0.06, 0.20, (0.0, 0.0, -0.10), (0, 0, 0)),
                    ("sphere", 0.06, (0.0, 0.0, 0.0))],
    "panda_link2": [("cylinder", 0.06, 0.20, (0.0, -0.12, 0.0), ALONG_Y),
                    ("sphere", 0.06, (0.0, 0.0, 0.0))],
    "panda_link3": [("cylinder", 0.06, 0.15, (0.0, 0.0, -0.075), (0, 0, 0)),
                    ("sphere", 0.06, (0.0825, 0.0, 0.0))],
    "panda_link4": [("cylinder", 0.055, 0.12, (0.0, 0.06, 0.0), ALONG_Y),
                    ("sphere", 0.06, (0.0, 0.0, 0.0))],
    "panda_link5": [("cylinder", 0.05, 0.22, (0.0, 0.0, -0.15), (0, 0, 0)),
                    ("cylinder", 0.04, 0.10, (0.0, 0.07, -0.24), ALONG_Y)],
    "panda_link6": [("cylinder", 0.05, 0.09, (0.044, 0.0, 0.0), ALONG_X),
                    ("sphere", 0.055, (0.0, 0.0, 0.0))],
    "panda_link7": [("cylinder", 0.05, 0.10, (0.0, 0.0, 0.03), (0, 0, 0))],
    "panda_hand": [("box", (0.06, 0.2, 0.058), (0.0, 0.0, 0.029))],
    "panda_leftfinger": [("box", (0.02, 0.015, 0.054), (0.0, 0.0075, 0.027))],
    "panda_rightfinger": [("box", (0.02, 0.015, 0.054), (0.0, -0.0075, 0.027))],
}
COLORS = {"panda_hand": "0.15 0.15 0.15 1", "panda_leftfinger": "0.25 0.25 0.25 1",
          "panda_rightfinger": "0.25 0.25 0.25 1", "panda_link0": "0.9 0.9 0.9 1"}


def f(x):
    return repr(float(x))


def vec(v):
    return " ".join(f(x) for x in v)


def geometry_xml(g):
    if g[0] == "cylinder":
        _, r, length, xyz, rpy = g
        return (f'<origin xyz="{vec(xyz)}" rpy="{vec(rpy)}"/>'
                f'<geometry><cylinder radius="{f(r)}" length="{f(length)}"/></geometry>')
    if g[0] == "sphere":
        _, r, xyz = g
        return f'<origin xyz="{vec(xyz)}" rpy="0 0 0"/><geometry><sphere radius="{f(r)}"/></geometry>'
    _, size, xyz = g
    return f'<origin xyz="{vec(xyz)}" rpy="0 0 0"/><geometry><box size="{vec(size)}"/></geometry>'


def inertial_xml(name):
    m, com, (ixx, iyy, izz) = INERTIA[name]
    return (f'    <inertial><origin xyz="{vec(com)}" rpy="0 0 0"/><mass value="{f(m)}"/>'
            f'<inertia ixx="{f(ixx)}" ixy="0" ixz="0" iyy="{f(iyy)}" iyz="0" izz="{f(izz)}"/></inertial>')


def link_xml(name):
    out = [f'  <link name="{name}">']
    if name in INERTIA:
        out.append(inertial_xml(name))
    color = COLORS.get(name, "0.92 0.92 0.92 1")
    for g in GEOMETRY.get(name, []):
        out.append(f'    <visual>{geometry_xml(g)}<material name="{name}_material"><color rgba="{color}"/></material></visual>')
        out.append(f'    <collision>{geometry_xml(g)}</collision>')
    out.append("  </link>")
    return "\n".join(out)


def joint_xml(name, kind, parent, child, xyz, rpy, axis=None, limit=None, mimic=None):
    out = [f'  <joint name="{name}" type="{kind}">', f'    <parent link="{parent}"/>',
           f'    <child link="{child}"/>', f'    <origin xyz="{vec(xyz)}" rpy="{vec(rpy)}"/>']
    if axis:
        out.append(f'    <axis xyz="{vec(axis)}"/>')
    if limit:
        lo, hi, effort, velocity = limit
        out.append(f'    <limit lower="{f(lo)}" upper="{f(hi)}" effort="{f(effort)}" velocity="{f(velocity)}"/>')
    if mimic:
        out.append(f'    <mimic joint="{mimic}" multiplier="1" offset="0"/>')
    out.append("  </joint>")
    return "\n".join(out)


MESH_PACKAGE = "panda_mesh_description"
SEGMENTS = 24  # around a cylinder or a sphere; 12 rings from pole to pole


def rpy_matrix(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]


def primitive_mesh(g, grow):
    """Vertices (link frame) and outward triangles of one primitive; `grow` circumscribes it."""
    if g[0] == "box":
        _, size, xyz = g
        rpy = (0, 0, 0)
        hx, hy, hz = (0.5 * s for s in size)
        verts = [(sx * hx, sy * hy, sz * hz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]
        faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1),
                 (2, 3, 7), (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    elif g[0] == "cylinder":
        _, r, length, xyz, rpy = g
        n = SEGMENTS
        rr = r / math.cos(math.pi / n) if grow else r
        verts = [(rr * math.cos(2 * math.pi * k / n), rr * math.sin(2 * math.pi * k / n), z)
                 for z in (-0.5 * length, 0.5 * length) for k in range(n)]
        verts += [(0.0, 0.0, -0.5 * length), (0.0, 0.0, 0.5 * length)]
        faces = []
        for k in range(n):
            a, b = k, (k + 1) % n
            faces += [(a, b, n + b), (a, n + b, n + a), (2 * n, b, a), (2 * n + 1, n + a, n + b)]
    else:
        _, r, xyz = g
        rpy = (0, 0, 0)
        n, rings = SEGMENTS, SEGMENTS // 2
        rr = r / math.cos(math.pi / n) ** 2 if grow else r
        verts = [(0.0, 0.0, -rr)]
        for i in range(1, rings):
            theta = math.pi * i / rings - math.pi / 2
            verts += [(rr * math.cos(theta) * math.cos(2 * math.pi * k / n),
                       rr * math.cos(theta) * math.sin(2 * math.pi * k / n), rr * math.sin(theta)) for k in range(n)]
        verts.append((0.0, 0.0, rr))
        top = len(verts) - 1
        faces = [(0, 1 + (k + 1) % n, 1 + k) for k in range(n)]
        for i in range(rings - 2):
            for k in range(n):
                a, b = 1 + i * n + k, 1 + i * n + (k + 1) % n
                faces += [(a, b, b + n), (a, b + n, a + n)]
        last = 1 + (rings - 2) * n
        faces += [(top, last + k, last + (k + 1) % n) for k in range(n)]
    R = rpy_matrix(rpy)
    placed = [tuple(sum(R[i][j] * v[j] for j in range(3)) + xyz[i] for i in range(3)) for v in verts]
    return placed, faces


def write_obj(path, link, grow):
    lines = [f"# {link}: generated by make_panda_urdf.py --mesh; one object per primitive, link frame, metres"]
    first = 1
    for k, g in enumerate(GEOMETRY[link]):
        verts, faces = primitive_mesh(g, grow)
        lines.append(f"o {link}_part{k + 1}_{g[0]}")
        lines += [f"v {v[0]:.9f} {v[1]:.9f} {v[2]:.9f}" for v in verts]
        lines += [f"f {a + first} {b + first} {c + first}" for a, b, c in faces]
        first += len(verts)
    with open(path, "w") as out:
        out.write("\n".join(lines) + "\n")


def mesh_link_xml(name):
    out = [f'  <link name="{name}">']
    if name in INERTIA:
        out.append(inertial_xml(name))
    if name in GEOMETRY:
        color = COLORS.get(name, "0.92 0.92 0.92 1")
        for kind in ("visual", "collision"):
            mesh = f'<geometry><mesh filename="package://{MESH_PACKAGE}/meshes/{kind}/{name}.obj"/></geometry>'
            material = f'<material name="{name}_material"><color rgba="{color}"/></material>' if kind == "visual" else ""
            out.append(f'    <{kind}><origin xyz="0 0 0" rpy="0 0 0"/>{mesh}{material}</{kind}>')
    out.append("  </link>")
    return "\n".join(out)


def write_mesh_variant(root):
    package = os.path.join(root, MESH_PACKAGE)
    for sub in ("urdf", "meshes/collision", "meshes/visual"):
        os.makedirs(os.path.join(package, sub), exist_ok=True)
    for link in GEOMETRY:
        write_obj(os.path.join(package, "meshes/collision", link + ".obj"), link, True)
        write_obj(os.path.join(package, "meshes/visual", link + ".obj"), link, False)
    with open(os.path.join(package, "urdf/panda.urdf"), "w") as out:
        out.write(urdf_text(mesh_link_xml, "panda_grasptarget") + "\n")


def urdf_text(link_writer, tcp_name):
    parts = ['<?xml version="1.0"?>',
             "<!-- Generated by make_panda_urdf.py from the Panda's published modified-DH parameters. -->",
             '<robot name="panda">']
    links = [f"panda_link{i}" for i in range(9)] + ["panda_hand", tcp_name,
                                                     "panda_leftfinger", "panda_rightfinger"]
    parts += [link_writer(n) for n in links]
    for i, (a, d, alpha) in enumerate(DH):
        xyz = (a, -math.sin(alpha) * d, math.cos(alpha) * d)
        parts.append(joint_xml(f"panda_joint{i + 1}", "revolute", f"panda_link{i}", f"panda_link{i + 1}",
                               xyz, (alpha, 0.0, 0.0), (0, 0, 1), (Q_MIN[i], Q_MAX[i], TAU_MAX[i], DQ_MAX[i])))
    parts.append(joint_xml("panda_joint8", "fixed", "panda_link7", "panda_link8", (0, 0, FLANGE_D), (0, 0, 0)))
    parts.append(joint_xml("panda_hand_joint", "fixed", "panda_link8", "panda_hand", (0, 0, 0), (0, 0, -PI / 4)))
    parts.append(joint_xml(tcp_name + "_joint", "fixed", "panda_hand", tcp_name, (0, 0, TCP_Z), (0, 0, 0)))
    parts.append(joint_xml("panda_finger_joint1", "prismatic", "panda_hand", "panda_leftfinger",
                           (0, 0, FINGER_JOINT_Z), (0, 0, 0), (0, 1, 0), (0.0, 0.04, 100.0, 0.2)))
    parts.append(joint_xml("panda_finger_joint2", "prismatic", "panda_hand", "panda_rightfinger",
                           (0, 0, FINGER_JOINT_Z), (0, 0, 0), (0, -1, 0), (0.0, 0.04, 100.0, 0.2),
                           mimic="panda_finger_joint1"))
    parts.append("</robot>")
    return "\n".join(parts)


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--mesh":
        write_mesh_variant(sys.argv[2])
    elif len(sys.argv) == 1:
        print(urdf_text(link_xml, "panda_hand_tcp"))
    else:
        sys.exit("usage: make_panda_urdf.py [--mesh DIR]")


if __name__ == "__main__":
    main()
