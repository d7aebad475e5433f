"""Peg and hole geometry of the four shapes, and the generator of their URDFs and meshes.

Conventions (one for every shape):
  - A polygon of n sides is given by its circumradius R = peg_size / 2 and has a flat side facing +x
    of its own frame, so its inradius (centre to flat) is R cos(pi/n). It is mirror-symmetric about
    x, so the flipped gripper frame (z down) sees the same footprint at the same yaw.
  - The hole is the same polygon grown by `clearance` on every flat, with a flat facing +x of the
    world: the peg fits when its yaw is a multiple of the shape's symmetry angle (SYMMETRY).
  - A circle peg is an implicit cylinder; its hole is a polygon of `circle_sides` sides.

PyBullet collision margins (measured, see tests/test_sim.py): a box's margin lies inside its extents
(distances to a box are exact), an implicit cylinder is exact, but a convex mesh is inflated by
MARGIN on every face. So polygon peg meshes are written shrunk by MARGIN, and holes are built of
boxes (one per polygon edge, plus a floor), which makes the clearance in the simulation the one in
params.yaml.

Each geometry's files live in a folder <shape>_<hash of the geometry>/. The default geometry's
folders are committed in mprrl/domains/peg/assets/ and only read (a read-only checkout works). Any other
geometry (e.g. env.clearance=0.0005) is generated into a cache outside the repository, CACHE
($MPRRL_ASSET_CACHE, else $XDG_CACHE_HOME/mprrl-kit/assets, else ~/.cache/mprrl-kit/assets), with
its own copy of the Panda meshes beside it. Files are written once, atomically (temp file then
rename): parallel workers that load the same assets never see a half-written file.
`python -m mprrl.domains.peg.shapes` writes the default geometry's folders into ASSETS (after a change of the
generator or of ASSET_VERSION; then commit them).
"""
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pybullet_data

SHAPES = ("circle", "hexagon", "square", "triangle")
SIDES = {"hexagon": 6, "square": 4, "triangle": 3}           # circle: env.circle_sides (hole only)
SYMMETRY = {"circle": 0.0, "hexagon": 2 * math.pi / 6,        # rotational symmetry angle (rad);
            "square": 2 * math.pi / 4, "triangle": 2 * math.pi / 3}  # 0 = any angle
MARGIN = 0.001            # PyBullet's collision margin around convex meshes (m), a fact of Bullet
ASSETS = Path(__file__).resolve().parent / "assets"   # committed, read only: the default geometry
_USER_CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
CACHE = Path(os.environ.get("MPRRL_ASSET_CACHE") or _USER_CACHE / "mprrl-kit" / "assets")  # generated: any other geometry
PANDA_DIR = Path(pybullet_data.getDataPath()) / "franka_panda"
FINGERTIP_Z = 0.105       # panda_hand frame to the fingertip centre (the URDF's grasp target), m
PEG_MASS = 0.1            # kg

ASSET_VERSION = 1         # bump when the generator's output changes (the folder name includes it)
GEOMETRY_KEYS = ("peg_size", "peg_length", "peg_protrusion", "clearance", "hole_depth",
                 "hole_wall", "hole_floor", "circle_sides")
MOUNT_KEY = "peg_mount_yaw"   # hashed only when not 0, so v1/v2's standard mount keeps its folders


def sides(shape, circle_sides):
    return circle_sides if shape == "circle" else SIDES[shape]


def inradius(shape, peg_size, circle_sides):
    """Peg centre to flat side (m); for the circle, its radius."""
    R = peg_size / 2
    return R if shape == "circle" else R * math.cos(math.pi / SIDES[shape])


def hole_inradius(shape, geo):
    """Hole centre to its walls (m): the peg's inradius plus the clearance."""
    return inradius(shape, geo["peg_size"], geo["circle_sides"]) + geo["clearance"]


def polygon(n, inr):
    """Vertices (n, 2) of a regular polygon with inradius `inr` and a flat facing +x."""
    R = inr / math.cos(math.pi / n)
    ang = (2 * np.arange(n) + 1) * math.pi / n
    return np.stack([R * np.cos(ang), R * np.sin(ang)], 1)


def peg_tip_z(geo):
    """panda_hand frame to the peg tip along the hand's z axis (m)."""
    return FINGERTIP_Z + geo["peg_protrusion"]


# ----------------------------------------------------------------------------------------------
# File writers (atomic)
# ----------------------------------------------------------------------------------------------
def _write_once(path, text):
    if path.exists():
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _prism_obj(n, inr, z0, z1):
    """OBJ text of a convex polygonal prism between z0 and z1 (closed, outward faces)."""
    v = polygon(n, inr)
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for z in (z0, z1) for x, y in v]
    lines.append("f " + " ".join(str(i + 1) for i in reversed(range(n))))
    lines.append("f " + " ".join(str(n + i + 1) for i in range(n)))
    for i in range(n):
        j = (i + 1) % n
        lines.append(f"f {i + 1} {j + 1} {n + j + 1} {n + i + 1}")
    return "\n".join(lines) + "\n"


_INERTIA = '<inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/>'


def _robot_urdf(shape, geo):
    """The Panda with the fingers fixed around the peg and the peg as a fixed link of the hand.

    The peg link's frame is at the peg tip with z along the hand's z (pointing down when the
    gripper points down), turned by peg_mount_yaw about it; its inertial frame is at the peg's centre.
    A massless link `peg_tip` at the tip (inertial frame = link frame) is what the controller reads, so its
    pose, its Jacobian at local position 0 and IK all refer to the same point without frame bookkeeping.
    Fingers become fixed joints (they hold the peg rigidly), so the arm has exactly 7 movable joints.
    """
    text = (PANDA_DIR / "panda.urdf").read_text()
    # The visual meshes are 9 MB; the collision meshes (444 kB, copied beside the assets) serve both.
    text = re.sub(r'package://meshes/(visual|collision)/(\w+)\.obj', r'../panda_meshes/\2.obj', text)
    half_open = min(0.04, inradius(shape, geo["peg_size"], geo["circle_sides"]))
    for name, sign in (("panda_finger_joint1", 1), ("panda_finger_joint2", -1)):
        start = text.index(f'<joint name="{name}" type="prismatic">')
        end = text.index("</joint>", start) + len("</joint>")
        child = "panda_leftfinger" if sign > 0 else "panda_rightfinger"
        text = text[:start] + (
            f'<joint name="{name}" type="fixed">\n    <parent link="panda_hand"/>\n'
            f'    <child link="{child}"/>\n'
            f'    <origin rpy="0 0 0" xyz="0 {sign * half_open:.5f} 0.0584"/>\n  </joint>') + text[end:]
    L, tip = geo["peg_length"], peg_tip_z(geo)
    if shape == "circle":
        r = geo["peg_size"] / 2
        geom = f'<cylinder radius="{r:.6f}" length="{L:.6f}"/>'   # loaded with IMPLICIT_CYLINDER
        origin = f'<origin rpy="0 0 0" xyz="0 0 {-L / 2:.6f}"/>'
    else:
        geom = '<mesh filename="peg.obj"/>'                          # shrunk by MARGIN already
        origin = '<origin rpy="0 0 0" xyz="0 0 0"/>'
    peg = f"""
  <link name="peg">
    <inertial><origin rpy="0 0 0" xyz="0 0 {-L / 2:.6f}"/><mass value="{PEG_MASS}"/>{_INERTIA}</inertial>
    <visual>{origin}<geometry>{geom}</geometry><material name="peg_blue"><color rgba="0.2 0.4 0.9 1"/></material></visual>
    <collision>{origin}<geometry>{geom}</geometry></collision>
  </link>
  <joint name="peg_joint" type="fixed">
    <parent link="panda_hand"/><child link="peg"/>
    <origin rpy="0 0 {geo.get(MOUNT_KEY, 0.0):.7f}" xyz="0 0 {tip:.6f}"/>
  </joint>
  <link name="peg_tip">
    <inertial><origin rpy="0 0 0" xyz="0 0 0"/><mass value="0"/>{_INERTIA}</inertial>
  </link>
  <joint name="peg_tip_joint" type="fixed">
    <parent link="peg"/><child link="peg_tip"/><origin rpy="0 0 0" xyz="0 0 0"/>
  </joint>
</robot>
"""
    return text[:text.rindex("</robot>")] + peg


def _hole_urdf(shape, geo):
    """A static block with the hole: one box per polygon edge (walls) and a floor box.

    All boxes are collision shapes of one link (a compound shape: the 16-shape limit of
    createCollisionShapeArray does not apply to URDF links). The hole frame is at the centre of the
    hole's top opening (the rim plane); the block sits below z = 0 of that frame.
    """
    n, a, t, d = sides(shape, geo["circle_sides"]), hole_inradius(shape, geo), geo["hole_wall"], geo["hole_depth"]
    boxes = []
    half_len = (a + t) * math.tan(math.pi / n)      # long enough to close the polygon's corners
    for k in range(n):
        phi = 2 * math.pi * k / n
        c = (a + t / 2) * np.array([math.cos(phi), math.sin(phi)])
        boxes.append(((c[0], c[1], -d / 2), phi, (t, 2 * half_len, d)))
    f, outer = geo["hole_floor"], a + t
    boxes.append(((0.0, 0.0, -d - f / 2), 0.0, (2 * outer, 2 * outer, f)))
    parts = []
    for (x, y, z), yaw, (sx, sy, sz) in boxes:
        o = f'<origin rpy="0 0 {yaw:.7f}" xyz="{x:.7f} {y:.7f} {z:.7f}"/>'
        g = f'<geometry><box size="{sx:.7f} {sy:.7f} {sz:.7f}"/></geometry>'
        parts.append(f'    <visual>{o}{g}<material name="wood"><color rgba="0.75 0.6 0.4 1"/></material></visual>\n'
                     f'    <collision>{o}{g}</collision>')
    return (f'<?xml version="1.0"?>\n<robot name="hole_{shape}">\n  <link name="block">\n'
            f'    <inertial><mass value="0"/>{_INERTIA}</inertial>\n' + "\n".join(parts) +
            "\n  </link>\n</robot>\n")


def asset_dir(shape, env_cfg, root=None):
    """The folder with robot.urdf and hole.urdf for this shape's geometry: the committed one in
    ASSETS if there is one, else written once under `root` (default CACHE)."""
    if shape not in SHAPES:
        raise ValueError(f"unknown shape {shape!r}; expected one of {SHAPES}")
    geo = {k: env_cfg[k] for k in GEOMETRY_KEYS}
    if env_cfg.get(MOUNT_KEY, 0.0):
        geo[MOUNT_KEY] = env_cfg[MOUNT_KEY]
    key = hashlib.sha1(json.dumps([ASSET_VERSION, shape, geo], sort_keys=True).encode()).hexdigest()[:8]
    if root is None and (ASSETS / f"{shape}_{key}" / "robot.urdf").exists():
        return ASSETS / f"{shape}_{key}"
    root = Path(root or CACHE)
    folder = root / f"{shape}_{key}"
    meshes = root / "panda_meshes"  # copy of the Panda's collision meshes (Apache-2.0), used for visuals too
    if not (meshes / "LICENSE.txt").exists():
        for src in sorted((PANDA_DIR / "meshes" / "collision").glob("*.obj")) + [PANDA_DIR / "LICENSE.txt"]:
            _write_once(meshes / src.name, src.read_text())
    if shape != "circle":
        inr = inradius(shape, geo["peg_size"], geo["circle_sides"]) - MARGIN
        _write_once(folder / "peg.obj", _prism_obj(SIDES[shape], inr, -geo["peg_length"], -MARGIN))
    _write_once(folder / "hole.urdf", _hole_urdf(shape, geo))
    _write_once(folder / "robot.urdf", _robot_urdf(shape, geo))   # last: its presence means complete
    return folder


if __name__ == "__main__":  # maintainers: write the default geometry's folders into ASSETS (committed)
    from mprrl.domains.peg.env import env_config
    for name in SHAPES:
        print(asset_dir(name, env_config({}), root=ASSETS))
