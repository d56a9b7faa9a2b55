"""Load the exported model in MuJoCo (MJCF, loops closed) and PyBullet (URDF), and compare.

Needs the ``interop`` extra (``pip install 'biped_pin[interop]'``). Writes
``load_in_mujoco_and_pybullet/``.

    python examples/load_in_mujoco_and_pybullet.py
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import pybullet as p

import biped_pin as bp

design = bp.paper_design()
out = Path("load_in_mujoco_and_pybullet")
bp.write_model_files(design, out, force=True)
mjcf = bp.write_mjcf(design, out / "paper_biped.xml", force=True)

# MuJoCo: the MJCF's qpos = 0 is the assembled double-support pose; the loops are <connect> equalities.
model = mujoco.MjModel.from_xml_path(str(mjcf))
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
print(f"MuJoCo: {model.nbody} bodies, {model.neq} loop closures, mass {sum(model.body_mass):.3f} kg")
for _ in range(100):  # 10 ms at the shipped 1e-4 s RK4 step
    mujoco.mj_step(model, data)
closures = data.efc_type[: data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
print(f"MuJoCo: largest closure violation after 10 ms {abs(data.efc_pos[: data.nefc][closures]).max():.1e} m")

# PyBullet: the open-tree URDF; the inertia flag makes it use the file's inertials.
client = p.connect(p.DIRECT)
robot = p.loadURDF(str(out / "paper_biped.urdf"), useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE)
masses = [p.getDynamicsInfo(robot, link)[0] for link in range(-1, p.getNumJoints(robot))]
print(f"PyBullet: {p.getNumJoints(robot)} joints, mass {sum(masses):.3f} kg")
p.disconnect(client)
