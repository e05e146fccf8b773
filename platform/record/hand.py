"""Forward kinematics of the hand subtree of any MuJoCo model, placed by the pose of its ``hand`` site.

Used for the ghost hand at an explicit target grasp (recorder) and for the annotation UI. It needs
only a model with a ``hand`` site: the actuated hand joints are the actuator-driven joints in that
site's body subtree (actuator order), and joint-equality couplings (``polycoef``) are applied so
coupled phalanges follow, as they would in simulation.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from fcg.errors import RecordingError
from fcg.record.poses import compose, mat_to_quat, relative


@dataclass(frozen=True)
class HandPose:
    """World poses of the hand's bodies and sites for one hand pose + joint vector."""

    body_names: list[str]
    body_pos: np.ndarray  # [B, 3]
    body_quat: np.ndarray  # [B, 4]
    sites: dict[str, np.ndarray]  # name -> [3]


def _subtree(model: Any, root: int) -> list[int]:
    inside = {root}
    for b in range(root + 1, model.nbody):
        if int(model.body_parentid[b]) in inside:
            inside.add(b)
    return sorted(inside)


class MjHand:
    """The hand of ``model`` as a function ``(hand_pos, hand_quat, joints) -> HandPose``."""

    def __init__(self, model: Any, site: str = "hand", joint_names: Sequence[str] | None = None):
        import mujoco

        try:
            site_id = model.site(site).id
        except KeyError as exc:
            raise RecordingError(f"model has no site {site!r}: the hand is placed by that site") from exc
        self.model = model
        self.data = mujoco.MjData(model)
        self.site_id = site_id
        self.bodies = _subtree(model, int(model.site_bodyid[site_id]))
        body_set = set(self.bodies)
        if joint_names is None:
            joints = [
                int(model.actuator_trnid[a, 0])
                for a in range(model.nu)
                if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                and int(model.jnt_bodyid[model.actuator_trnid[a, 0]]) in body_set
            ]
        else:
            joints = [model.joint(name).id for name in joint_names]
        self.joint_ids = joints
        self.joint_names = [model.joint(j).name for j in joints]
        # unlimited hinges (range 0 0) get one turn either way, so sliders stay usable
        self.joint_range = np.array(
            [model.jnt_range[j] if model.jnt_limited[j] else (-np.pi, np.pi) for j in joints],
            dtype=np.float64,
        ).reshape(-1, 2)
        self.qpos_adr = np.array([model.jnt_qposadr[j] for j in joints], dtype=np.int64)
        self.couplings = [
            (
                int(model.jnt_qposadr[model.eq_obj1id[e]]),
                int(model.jnt_qposadr[model.eq_obj2id[e]]),
                np.array(model.eq_data[e, :5], dtype=np.float64),
            )
            for e in range(model.neq)
            if model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT and model.eq_obj2id[e] >= 0
        ]
        self.site_ids = [s for s in range(model.nsite) if int(model.site_bodyid[s]) in body_set]
        self.body_names = [model.body(b).name or f"body{b}" for b in self.bodies]

    @property
    def n_joints(self) -> int:
        return len(self.joint_ids)

    def pose(
        self, hand_pos: Sequence[float], hand_quat: Sequence[float], joints: Sequence[float]
    ) -> HandPose:
        """Bodies and sites of the hand with its ``hand`` site at ``(hand_pos, hand_quat)`` (world)."""
        import mujoco

        joints = np.asarray(joints, dtype=np.float64)
        if joints.shape != (self.n_joints,):
            raise RecordingError(f"hand joints: expected {self.n_joints} values, got shape {joints.shape}")
        m, d = self.model, self.data
        d.qpos[:] = m.qpos0
        d.qpos[self.qpos_adr] = joints
        for _ in range(2):  # a coupling may feed another one
            for adr1, adr2, c in self.couplings:
                x = d.qpos[adr2] - m.qpos0[adr2]
                d.qpos[adr1] = m.qpos0[adr1] + c[0] + c[1] * x + c[2] * x**2 + c[3] * x**3 + c[4] * x**4
        mujoco.mj_kinematics(m, d)
        site_pos = np.array(d.site_xpos[self.site_id])
        site_quat = mat_to_quat(d.site_xmat[self.site_id])
        rel_pos, rel_quat = relative(site_pos, site_quat, d.xpos[self.bodies], d.xquat[self.bodies])
        target_pos, target_quat = (
            np.asarray(hand_pos, dtype=np.float64),
            np.asarray(hand_quat, dtype=np.float64),
        )
        body_pos, body_quat = compose(target_pos, target_quat, rel_pos, rel_quat)
        rel_site, _ = relative(
            site_pos, site_quat, d.site_xpos[self.site_ids], np.tile(site_quat, (len(self.site_ids), 1))
        )
        site_world, _ = compose(
            target_pos, target_quat, rel_site, np.tile(target_quat, (len(self.site_ids), 1))
        )
        sites = {m.site(s).name: site_world[i] for i, s in enumerate(self.site_ids) if m.site(s).name}
        return HandPose(self.body_names, body_pos, body_quat, sites)
