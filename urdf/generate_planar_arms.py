"""Write the paper's two planar 2R arms (Table 1 of Moosavian & Papadopoulos) as URDF files with yourdfpy.

Each link is 1.0 m long with its centre of mass 0.5 m from its joint; joints turn about z; the end-effector frame
``ee`` sits at the tip of link 2. Masses: arm 1 10 / 6 kg, arm 2 10 / 8 kg; link inertias about z at the CoM
1.5 / 0.8 kg m^2; torque limits 100 N m. The small inertia about the link axis (x) and the equal one about y keep the
inertia tensors physical (triangle inequality) and play no role in planar motion.

Run ``python urdf/generate_planar_arms.py`` to rewrite ``urdf/planar_arm_{1,2}.urdf``; a test checks that the
committed files equal this script's output.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import yourdfpy as yd

LINK_LENGTH = 1.0  # [m]
COM_DISTANCE = 0.5  # [m] joint to centre of mass
TORQUE_LIMIT = 100.0  # [N m]
AXIAL_INERTIA = 0.01  # [kg m^2] about the link axis (irrelevant in the plane)
ARMS: dict[str, dict[str, tuple[float, float]]] = {
    "planar_arm_1": {"mass": (10.0, 6.0), "izz": (1.5, 0.8)},
    "planar_arm_2": {"mass": (10.0, 8.0), "izz": (1.5, 0.8)},
}


def _origin(x: float) -> np.ndarray:
    T = np.eye(4)
    T[0, 3] = x
    return T


def build(name: str) -> yd.URDF:
    """The URDF of one planar arm of Table 1."""
    masses, izz = ARMS[name]["mass"], ARMS[name]["izz"]
    links = [yd.Link(name="base")]
    joints = []
    parent = "base"
    for k in range(2):
        link = f"link{k + 1}"
        inertia = np.diag([AXIAL_INERTIA, izz[k], izz[k]])
        visual = yd.Visual(
            name=f"{link}_visual",
            origin=_origin(COM_DISTANCE),
            geometry=yd.Geometry(box=yd.Box(size=np.array([LINK_LENGTH, 0.06, 0.04]))),
        )
        links.append(
            yd.Link(
                name=link,
                inertial=yd.Inertial(origin=_origin(COM_DISTANCE), mass=masses[k], inertia=inertia),
                visuals=[visual],
                collisions=[
                    yd.Collision(name=f"{link}_collision", origin=_origin(COM_DISTANCE), geometry=visual.geometry)
                ],
            )
        )
        joints.append(
            yd.Joint(
                name=f"joint{k + 1}",
                type="revolute",
                parent=parent,
                child=link,
                origin=_origin(0.0 if k == 0 else LINK_LENGTH),
                axis=np.array([0.0, 0.0, 1.0]),
                limit=yd.Limit(effort=TORQUE_LIMIT, velocity=10.0, lower=-2 * np.pi, upper=2 * np.pi),
            )
        )
        parent = link
    links.append(yd.Link(name="ee"))
    joints.append(yd.Joint(name="ee_joint", type="fixed", parent="link2", child="ee", origin=_origin(LINK_LENGTH)))
    return yd.URDF(robot=yd.Robot(name=name, links=links, joints=joints), load_meshes=False)


def render(name: str) -> str:
    """The URDF text of one arm, exactly as written to disk."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        path = Path(d) / f"{name}.urdf"
        build(name).write_xml_file(str(path))
        return path.read_text()


def main(out_dir: Path | None = None) -> list[Path]:
    """Write both arms into ``out_dir`` (default: this folder)."""
    out = Path(out_dir) if out_dir is not None else Path(__file__).resolve().parent
    written = []
    for name in ARMS:
        path = out / f"{name}.urdf"
        path.write_text(render(name))
        written.append(path)
    return written


if __name__ == "__main__":
    for p in main(Path(sys.argv[1]) if len(sys.argv) > 1 else None):
        print(p)
