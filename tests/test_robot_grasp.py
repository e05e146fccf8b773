"""Scripted grasp in CPU MuJoCo: the hand closes around an upright 6 cm cylinder and lifts it 20 cm.

Side grasp: palm facing the cylinder (hand z = world +x), fingers horizontal (hand x = world -y),
thumb up (hand y = world -z). The thumb is opposed (pi/2) before the approach, so it stands in
front of the palm on the wrist side of the cylinder; the fingers close first and wrap the
cylinder against the palm and thumb, then the thumb flexes; the arm lifts through IK at 30 Hz.
"""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from fcg.config import RobotConfig
from fcg.robot import hand
from fcg.robot import kinematics as K
from fcg.robot import model as M
from fcg.robot import scene as S

HAND_ROT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # columns: hand x, y, z in world
RADIUS, HALF_HEIGHT = 0.03, 0.06
CONTROL_DT = 1 / 30
_ik = jax.jit(K.solve_ik, static_argnums=(3,))


def scripted_grasp(center_in_hand, mass: float, lift: float = 0.20) -> dict:
    """Run the grasp; returns the cylinder's rise, its drift relative to the hand while held, and
    how many hand geoms touch it at the start (must be none)."""
    cfg = RobotConfig()
    spec = S.build_scene(None, cfg)
    cyl_pos = np.array([np.asarray(cfg.base_pos)[0] + 0.55, 0.0, cfg.table_height + HALF_HEIGHT])
    body = spec.worldbody.add_body(name="cylinder", pos=cyl_pos)
    body.add_freejoint(name="cylinder_free")
    body.add_geom(
        name="cylinder", type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[RADIUS, HALF_HEIGHT, 0], mass=mass,
        contype=M.OBJECT_BIT, conaffinity=M.TABLE_BIT | M.HAND_BIT, friction=[S.OBJECT_FRICTION, 0.005, 0.0001],
    )  # fmt: skip
    model = spec.compile()
    data = mujoco.MjData(model)
    base = jnp.asarray(cfg.base_pos)
    hand_pos = cyl_pos - HAND_ROT @ np.asarray(center_in_hand)
    q_arm = np.asarray(_ik(jnp.asarray(M.NEUTRAL_ARM_Q), jnp.asarray(hand_pos), jnp.asarray(HAND_ROT), 100, 0.02, base))
    open5 = np.array([np.pi / 2, 0.0, 0.0, 0.0, 0.0])
    closed5 = np.array([np.pi / 2, hand.ACTUATED_RANGE[1, 1], *hand.ACTUATED_RANGE[2:, 1]])
    data.qpos[:6] = data.ctrl[:6] = q_arm
    data.qpos[6:17] = hand.expand_joints(open5)
    data.ctrl[6:] = open5
    mujoco.mj_forward(model, data)
    cyl_geom = model.geom("cylinder").id
    start_contacts = sum(cyl_geom in (c.geom1, c.geom2) and model.geom_bodyid[c.geom1] * model.geom_bodyid[c.geom2] != 0
                         for c in data.contact[: data.ncon])  # fmt: skip
    adr = model.joint("cylinder_free").qposadr[0]
    hand_site = model.site("hand").id
    z0 = data.qpos[adr + 2]
    substeps = round(CONTROL_DT / model.opt.timestep)
    target_q = q_arm
    offsets = []
    for step in range(int(5.0 / CONTROL_DT)):
        t = step * CONTROL_DT
        fingers, thumb = min(1.0, t / 0.4), min(1.0, max(0.0, (t - 0.4) / 0.3))
        data.ctrl[6:] = open5 + (closed5 - open5) * np.array([0.0, thumb, fingers, fingers, fingers])
        if 1.0 <= t < 2.5:  # lift over 1.2 s, then hold
            target = hand_pos + np.array([0.0, 0.0, lift * min(1.0, (t - 1.0) / 1.2)])
            target_q = np.asarray(_ik(jnp.asarray(target_q), jnp.asarray(target), jnp.asarray(HAND_ROT), 3, 0.02, base))
            data.ctrl[:6] = target_q
        for _ in range(substeps):
            mujoco.mj_step(model, data)
        if t >= 2.5:
            offsets.append(data.qpos[adr : adr + 3] - data.site_xpos[hand_site])
    offsets = np.array(offsets)
    return {
        "start_contacts": start_contacts,
        "rise": data.qpos[adr + 2] - z0,
        "drift_while_held": np.linalg.norm(offsets[-1] - offsets[0]),
    }


@pytest.mark.parametrize(("center_x", "mass"), [(0.02, 0.3), (0.03, 0.5), (0.025, 0.8)])
def test_scripted_grasp_lifts_cylinder_without_dropping(center_x, mass):
    result = scripted_grasp((center_x, 0.015, RADIUS + 0.002), mass)
    print(f"grasp at hand x {center_x} m, {mass} kg: rise {result['rise']:.3f} m, "
          f"drift while held 2.5 s {result['drift_while_held'] * 1000:.1f} mm")  # fmt: skip
    assert result["start_contacts"] == 0
    assert result["rise"] > 0.15  # lifted (the arm goes up 0.20 m) and not dropped by the end
    assert result["drift_while_held"] < 0.01  # no slow slide out of the hand
