"""The batched MJX env: every env its own object instance, the paper's observation, reward,
initial states, termination and curriculum stages (SPEC.md; docs/env.md).

``env = Env(config, instances, num_envs)``; ``state = env.reset(rng)``;
``state = env.step(state, action)`` with ``action [num_envs, 11]`` in [-1, 1]. Both are pure and
jit-able (``jax.jit(env.step)``). Done envs are reset inside ``step`` with a fresh draw of instance,
mass, rotation, placement and hand pose: never a cached first state.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
from pathlib import Path
from typing import Any

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx
from mujoco.mjx._src import support as mjx_support

from fcg.config import CATEGORIES, Config
from fcg.env import observations as O
from fcg.env import rewards as R
from fcg.env import starts as S
from fcg.env.batching import instance_model, stack_models, with_object_mass
from fcg.env.math import (
    axis_angle_to_quat,
    euler_to_quat,
    point_to_frame,
    pose_from_frame,
    pose_in_frame,
    quat_conj,
    quat_distance,
    quat_mul,
    quat_normalize,
    quat_rotate,
    quat_to_mat,
    quat_to_rotvec,
    tilt,
    yaw_quat,
)
from fcg.env.scripted import closing_fingers, grasp_held, lift_goal, pose_action
from fcg.env.sdf import SdfBank, sdf_query, stack_sdfs
from fcg.env.starts import FINGERS
from fcg.errors import DatasetError, FcgError
from fcg.robot import hand, kinematics

PLACEMENTS = ("near", "far", "full", "upright")
ACTION_SIZE = 11  # hand position (3) and rotation (3) displacements, 5 actuated hand joints (SPEC "Robot")
FAR_OFFSET = (0.10, 0.20)  # m: stage "far", uniform (the near start is env.init.near_offset)
DROP_CLEARANCE = 0.002  # m: objects start this far above the table
ARM_BANK_SIZE = 4096  # random arm poses with the hand above the table, drawn by full-stage resets
RANDOM_STARTS = (PLACEMENTS.index("full"), PLACEMENTS.index("upright"))  # random position, yaw, arm
ARM_SPREAD = 0.15  # bank poses are uniform within neutral +- this fraction of each joint range
PLACE_CANDIDATES = 12  # object positions tried per reset for the >= 75 % workspace rule
MAX_QVEL = 1e3  # |qvel| beyond this is an exploding state (reset and counted as nan_reset)


def random_start(placement: jnp.ndarray) -> jnp.ndarray:
    """Whether a placement index starts at a random position, yaw and arm pose (full, upright)."""
    return (placement == RANDOM_STARTS[0]) | (placement == RANDOM_STARTS[1])


# ----------------------------------------------------------------------------- instances


@dataclasses.dataclass(frozen=True)
class Instance:
    """One object instance as the env needs it (all in the object frame)."""

    name: str
    category: str
    hulls: np.ndarray  # [K, V, 3]
    sdf: np.ndarray  # [nx, ny, nz], negative inside
    sdf_origin: np.ndarray  # [3]
    sdf_voxel: float
    grasp_explicit: np.ndarray | None  # [12] hand_pos (3), hand_quat (4), joints (5)
    grasp_constraint: np.ndarray | None  # [7] index_tip (3), hand_quat (4)
    split: str = ""  # 'train' or 'test' (meta.json); '' where the instance comes from no dataset


def grasp_arrays(grasps: dict, where: str) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The explicit ``[12]`` and constraint ``[7]`` targets; a kind the file lacks is None."""
    if not isinstance(grasps, dict) or not ({"explicit", "constraint"} & set(grasps)):
        raise DatasetError(f"{where}: expected 'explicit' and/or 'constraint' grasps (docs/architecture.md)")
    fields = {"explicit": (("hand_pos", 3), ("hand_quat", 4), ("joints", 5)),
              "constraint": (("index_tip", 3), ("hand_quat", 4))}  # fmt: skip
    out = []
    for kind, parts in fields.items():
        if kind not in grasps:
            out.append(None)
            continue
        try:
            vec = [np.asarray(grasps[kind][name], np.float32).reshape(size) for name, size in parts]
        except (KeyError, TypeError, ValueError) as exc:
            raise DatasetError(f"{where}: bad '{kind}' grasp ({exc!r}); see docs/architecture.md") from None
        out.append(np.concatenate(vec))
    return out[0], out[1]


def load_instance(folder: str | Path) -> Instance:
    """Read ``collision.npz``, ``sdf.npz``, ``meta.json`` and ``grasps.json`` of one instance."""
    folder = Path(folder)
    try:
        meta = json.loads((folder / "meta.json").read_text())
        grasps = json.loads((folder / "grasps.json").read_text())
        with np.load(folder / "collision.npz") as z:
            hulls = np.asarray(z["hulls"], dtype=np.float32)
        with np.load(folder / "sdf.npz") as z:
            sdf, origin, voxel = (
                np.asarray(z["sdf"], np.float32),
                np.asarray(z["origin"]),
                float(z["voxel_size"]),
            )
    except (OSError, KeyError, json.JSONDecodeError) as exc:
        raise DatasetError(f"{folder}: cannot read instance: {exc}") from None
    if hulls.ndim != 3 or hulls.shape[-1] != 3:
        raise DatasetError(f"{folder / 'collision.npz'}: hulls must be [K, V, 3], got {hulls.shape}")
    category = meta.get("category")
    if category not in CATEGORIES:
        raise DatasetError(f"{folder / 'meta.json'}: category {category!r} is not one of {CATEGORIES}")
    explicit, constraint = grasp_arrays(grasps, str(folder / "grasps.json"))
    split = str(meta.get("split", ""))
    return Instance(folder.name, category, hulls, sdf, origin.reshape(3), voxel, explicit, constraint, split)


def load_split(root: str | Path, split: str, categories=CATEGORIES) -> list[Instance]:
    """All instances of ``split`` ('train', 'test' or 'all') under ``root/<category>/<instance>``."""
    root = Path(root)
    out = []
    for meta_path in sorted(root.glob("*/*/meta.json")):
        meta = json.loads(meta_path.read_text())
        if meta.get("category") in categories and (split == "all" or meta.get("split") == split):
            out.append(load_instance(meta_path.parent))
    if not out:
        raise DatasetError(f"{root}: no instances of split '{split}' for categories {list(categories)}")
    return out


# ----------------------------------------------------------------------------- state


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class State:
    """Batched env state; every array has a leading ``num_envs`` axis."""

    data: mjx.Data
    obs: jnp.ndarray
    privileged_obs: jnp.ndarray
    reward: jnp.ndarray
    done: jnp.ndarray
    metrics: dict[str, jnp.ndarray]
    info: dict[str, Any]

    def replace(self, **kw) -> State:
        return dataclasses.replace(self, **kw)


# ----------------------------------------------------------------------------- env


def _apply_physics_options(spec: mujoco.MjSpec, cfg: Config) -> None:
    """Physics settings are the env's (EnvConfig), whatever the scene builder left in the spec."""
    e = cfg.env
    opt = spec.option
    opt.timestep = e.control_dt / e.substeps
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations = e.solver_iterations
    opt.ls_iterations = e.ls_iterations
    opt.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    for name, value in (("max_geom_pairs", e.max_geom_pairs), ("max_contact_points", e.max_contact_points)):
        if value >= 0:
            spec.add_numeric(name=name, data=[value])


START_SIDES = ("upright", "left side", "right side")  # a 'full' placement's object rolls (info['init_side'])


def _host_device():
    """The CPU device, where the env is built; the default device where no CPU backend is loaded
    (``JAX_PLATFORMS`` without ``cpu``)."""
    try:
        return jax.devices("cpu")[0]
    except RuntimeError:
        return jax.devices()[0]


def _on_default_device(attributes: dict) -> dict:
    """The attributes that hold JAX arrays (alone or in pytrees such as the MJX model), each array
    copied to the default device uncommitted, as an eager op there would have made it; NumPy leaves
    (MJX's static model fields) stay as they are."""
    moved = {k: v for k, v in attributes.items() if any(isinstance(x, jax.Array) for x in jax.tree.leaves(v))}
    return jax.tree.map(lambda x: jax.device_put(np.asarray(x)) if isinstance(x, jax.Array) else x, moved)


class Env:
    """The batched env over ``instances`` (all share K hulls of V vertices).

    ``mode='eval'`` is the paper's evaluation protocol (docs/env.md "Evaluation mode"): slot ``i``
    always holds instance ``i % num_instances``, episodes last ``eval.episode_steps``, resets
    default to the last curriculum stage, and the explicit representation runs the close-and-lift
    test once the pre-grasp is reached.
    """

    start_sides = START_SIDES  # what the eval's "by start pose" table names info['init_side'] by

    def __init__(self, config: Config, instances: list[Instance], num_envs: int, scene_fn=None, mode="train"):
        if mode not in ("train", "eval"):
            raise FcgError(f"env mode '{mode}': use 'train' or 'eval'")
        if scene_fn is None:
            from fcg.robot.scene import build_scene as scene_fn
        self.mode = mode
        self.episode_steps = config.eval.episode_steps if mode == "eval" else config.env.episode_steps
        # longest attempt: the step limit does not cut a close-and-lift test started on its last step
        test_steps = config.eval.close_steps + config.eval.lift_steps
        explicit_eval = mode == "eval" and config.env.representation == "explicit"
        self.attempt_steps = self.episode_steps + (test_steps if explicit_eval else 0)
        self.cfg = config
        self.num_envs = int(num_envs)
        self.representation = config.env.representation
        self.instances = list(instances)
        with jax.default_device(_host_device()):
            self._build(config, instances, scene_fn)
        self.__dict__.update(_on_default_device(self.__dict__))
        if mode == "eval":
            self.initial_stage = self.num_stages - 1
        self.obs_size = O.obs_size(self.representation, len(CATEGORIES))
        self.privileged_obs_size = O.privileged_obs_size(self.representation, len(CATEGORIES))
        self.action_size = ACTION_SIZE

    def _build(self, config: Config, instances: list[Instance], scene_fn) -> None:
        """The scene, the stacked instance models and every precomputed array, built on the host
        (``__init__``): its ~160 small eager ops (``mjx.put_model`` per instance, the stacking,
        the starts' kinematics) are a compile each, which a GPU does one by one (the env build took
        18.9 s of a resumed H100 call; docs/performance.md "Session 20")."""
        names = [f"{i.category}/{i.name}" for i in instances]
        models = []
        for inst in instances:
            spec = scene_fn(inst.hulls, config.robot)
            _apply_physics_options(spec, config)
            models.append(spec.compile())
        self.mj_model = models[0]
        self.model, self.model_axes, self.varying_fields = stack_models(models, names)
        self._index_model(self.mj_model)
        self._instance_arrays(instances)
        self._stage_arrays(config)
        self._start_arrays(self.mj_model)
        self.j_max = 0.15 * self._max_jacobian_det(self.mj_model)
        self.hold_d_max = self._hold_d_max(self.mj_model)
        self._data0 = mjx.make_data(self.mj_model)

    # ---------------------------------------------------------------- model bookkeeping

    def _index_model(self, m: mujoco.MjModel) -> None:
        def ident(kind, name):
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise FcgError(f"scene: no {kind.name.removeprefix('mjOBJ_').lower()} named '{name}'")
            return i

        self.object_body = ident(mujoco.mjtObj.mjOBJ_BODY, "object")
        free = ident(mujoco.mjtObj.mjOBJ_JOINT, "object_free")
        self.object_qpos = int(m.jnt_qposadr[free])
        self.object_dof = int(m.jnt_dofadr[free])
        self.chain = chain = S.arm_chain(m)
        self.hand_site, self.hand_body, self.tip_sites = chain.hand_site, chain.hand_body, chain.tip_sites
        self.mid_sites = np.array([ident(mujoco.mjtObj.mjOBJ_SITE, f"mid_{f}") for f in FINGERS])
        self.arm_qpos, self.arm_dof, self.arm_range = chain.arm_qpos, chain.arm_dof, chain.arm_range
        self.arm_act, self.hand_act, self.hand_qpos = chain.arm_act, chain.hand_act, chain.hand_qpos
        self.hand_ctrl_range = m.actuator_ctrlrange[self.hand_act].astype(np.float32)
        self.neutral_arm = self._neutral_arm(m)
        self.table_height = float(self.cfg.robot.table_height)
        self.base_pos = np.asarray(self.cfg.robot.base_pos, dtype=np.float32)
        # IK and |det J| in the UR5e's closed form when it is this scene's arm (fcg bench env says which)
        self.analytic_arm = self.cfg.robot.closed_form_ik and S.is_ur5e_arm(m, self.chain, self.base_pos)

    def _neutral_arm(self, m: mujoco.MjModel) -> np.ndarray:
        """The arm's neutral (high-manipulability) configuration: the scene's keyframe 'neutral'
        or 'home' if it has one, else the robot package's ``NEUTRAL_ARM_Q``."""
        for key in ("neutral", "home"):
            k = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, key)
            if k >= 0:
                return np.asarray(m.key_qpos[k][self.arm_qpos], dtype=np.float32)
        from fcg.robot.model import NEUTRAL_ARM_Q

        return np.asarray(NEUTRAL_ARM_Q, dtype=np.float32)

    def _instance_arrays(self, instances: list[Instance]) -> None:
        shapes = {i.hulls.shape for i in instances}
        if len(shapes) != 1:
            raise DatasetError(f"instances differ in hull array shape: {sorted(shapes)}")
        self.vertices = jnp.asarray(np.stack([i.hulls.reshape(-1, 3) for i in instances]))
        self.bbox_min = jnp.min(self.vertices, axis=1)
        self.bbox_max = jnp.max(self.vertices, axis=1)
        self.sdf: SdfBank = stack_sdfs(
            [i.sdf for i in instances], [i.sdf_origin for i in instances], [i.sdf_voxel for i in instances],
            [f"{i.category}/{i.name}" for i in instances],
        )  # fmt: skip
        self.category_of = jnp.asarray([CATEGORIES.index(i.category) for i in instances], jnp.int32)
        self.instance_splits = [i.split for i in instances]  # eval reports train and test of one env
        explicit = self.representation == "explicit"
        targets = [i.grasp_explicit if explicit else i.grasp_constraint for i in instances]
        lacking = [f"{i.category}/{i.name}" for i, t in zip(instances, targets, strict=True) if t is None]
        if lacking:
            raise DatasetError(f"grasps.json of {', '.join(lacking)}: no '{self.representation}' grasp")
        self.targets = jnp.asarray(np.stack(targets))
        self.index_targets = jnp.asarray(np.stack([self._index_target(i) for i in instances]), jnp.float32)
        mass = self.cfg.env.mass
        self.mass_mean = jnp.asarray([mass.mean[c] for c in CATEGORIES], jnp.float32)
        self.mass_std = jnp.asarray([mass.std[c] for c in CATEGORIES], jnp.float32)
        self.num_instances = len(instances)

    def _stage_arrays(self, cfg: Config) -> None:
        stages = cfg.curriculum.stages
        self.terms = R.terms_for(self.representation)
        base_off = R.expand_disabled(cfg.reward.disabled)
        mask = []
        for s in stages:
            off = base_off | R.expand_disabled(s.disabled_terms)
            mask.append([0.0 if t in off else 1.0 for t in self.terms])
        self.stage_enabled = jnp.asarray(mask, jnp.float32)  # [S, T]
        self.stage_placement = jnp.asarray([PLACEMENTS.index(s.placement) for s in stages], jnp.int32)
        self.stage_lift = jnp.asarray([s.lift_required for s in stages])
        self.stage_max_tilt = jnp.asarray([math.inf if s.max_tilt is None else s.max_tilt for s in stages])
        self.stage_end_tipped = jnp.asarray([s.end_when_tipped for s in stages])
        self.num_stages = len(stages)
        self.initial_stage = 0 if cfg.curriculum.enabled else self.num_stages - 1

    def _start_arrays(self, m: mujoco.MjModel) -> None:
        """Nominal starts per instance and the bank of random arm poses (``starts.py``)."""
        chain = self.chain
        tip = S.index_tip_in_hand(m, chain, int(self.tip_sites[FINGERS.index("index")]))
        hand_targets = [self._start_hand_target(inst, tip) for inst in self.instances]
        approaches = self._start_approaches(hand_targets)
        self.start_back = jnp.asarray(np.stack([a.back for a in approaches]), jnp.float32)
        self.start_fingers = jnp.asarray(np.stack([a.joints for a in approaches]), jnp.float32)
        nominal = S.nominal_starts(
            m, chain, self.neutral_arm, self.base_pos, self.table_height, DROP_CLEARANCE,
            [np.asarray(v) for v in self.vertices], hand_targets, self.cfg.env.init.near_offset,
            [a.back for a in approaches],
        )  # fmt: skip
        self.nominal = nominal
        self.nominal_arm = jnp.asarray(nominal.arm_q)
        self.nominal_obj_pos = jnp.asarray(nominal.obj_pos)
        self.nominal_obj_quat = jnp.asarray(nominal.obj_quat)
        self.nominal_approach = jnp.asarray(nominal.approach)
        # r_orient's yaw offset: the nominal start's (base reference), or the one that puts D_or at 0
        # with the hand at the target grasp (hand reference: the grasp's hand-to-object direction)
        self.orient_from_hand = self.cfg.reward.orient_reference == "hand"
        if self.orient_from_hand:
            offset = R.grasp_facing_offset(np.stack([pos for pos, _ in hand_targets]))
        else:
            offset = nominal.yaw_offset
        self.orient_yaw_offset = jnp.asarray(offset, jnp.float32)
        init = self.cfg.env.init
        self.arm_bank = jnp.asarray(
            S.arm_bank(
                m, chain, self.neutral_arm, self.table_height, init.hand_height, ARM_SPREAD, ARM_BANK_SIZE
            )
        )

    def _start_approaches(self, hand_targets) -> list:
        """Per instance, how the near/far starts back away from the grasp and with which hand
        (``fcg.dataset_tools.grasps.start_approach``: along the palm normal or its horizontal
        part, the open hand or a pre-shaped thumb, or for a hook grasp out along the fingers
        with the grasp's hand, whichever starts clear of the object)."""
        import dataclasses

        from fcg.dataset_tools.grasps import start_approach

        out = []
        for inst, (pos, quat) in zip(self.instances, hand_targets, strict=True):
            shape = None if inst.grasp_explicit is None else np.asarray(inst.grasp_explicit[7:12])
            opposition = 0.0 if shape is None else float(shape[0])
            a = start_approach(inst.hulls, pos, quat, opposition, self.cfg.env.init.near_offset, shape)
            joints = np.clip(a.joints, self.hand_ctrl_range[:, 0], self.hand_ctrl_range[:, 1])
            out.append(dataclasses.replace(a, joints=joints))
        return out

    @staticmethod
    def _index_target(inst: Instance) -> np.ndarray:
        """Where the grasp puts the index fingertip (object frame): on the trigger, or through the
        mug's handle. The constraint grasp's target point; without one, the explicit grasp's
        fingertip (forward kinematics of its hand pose and joints)."""
        if inst.grasp_constraint is not None:
            return np.asarray(inst.grasp_constraint[:3], np.float64)
        g = np.asarray(inst.grasp_explicit, np.float64)
        return hand.index_tip(g[:3], g[3:7], g[7:12])

    @staticmethod
    def _start_hand_target(inst: Instance, tip_in_hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The hand pose (object frame) the nominal start backs away from: the explicit grasp's
        hand pose whenever the instance has one (also for the constraint representation: the
        open hand placed by its straight index tip alone sits inside drills and spray bottles,
        measured by ``fcg.dataset_tools.grasp_reach``), else the pose that puts the open hand's
        index tip on the constraint's target point."""
        if inst.grasp_explicit is not None:
            g = np.asarray(inst.grasp_explicit, np.float64)
            return g[:3], g[3:7]
        g = np.asarray(inst.grasp_constraint, np.float64)
        return g[:3] - np.asarray(quat_rotate(g[3:7], tip_in_hand)), g[3:7]

    def _max_jacobian_det(self, m: mujoco.MjModel, samples: int = 2000) -> float:
        """Largest |det J| (6x6 hand-site Jacobian over the arm dofs) seen over random arm poses."""
        rng = np.random.default_rng(0)
        d = mujoco.MjData(m)
        jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
        best = 0.0
        lo, hi = self.arm_range[:, 0], self.arm_range[:, 1]
        for _ in range(samples):
            d.qpos[:] = m.qpos0
            d.qpos[self.arm_qpos] = rng.uniform(lo, hi)
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_jacSite(m, d, jacp, jacr, self.hand_site)
            jac = np.vstack([jacp[:, self.arm_dof], jacr[:, self.arm_dof]])
            best = max(best, abs(float(np.linalg.det(jac))))
        return best

    def _hold_d_max(self, m: mujoco.MjModel, finger: str = "middle") -> jnp.ndarray:
        """d_k_max of r_hold: hold-point clearance to the fingers at the open hand, where the
        thumb-``finger`` segments are longest (closing only brings the points closer to the
        fingers). r_hold uses the middle finger, as the paper does."""
        d = mujoco.MjData(m)
        d.qpos[:] = m.qpos0
        d.qpos[self.hand_qpos] = self.hand_ctrl_range[:, 0]
        mujoco.mj_kinematics(m, d)
        radius = self._finger_radius(m)
        thumb, other = FINGERS.index("thumb"), FINGERS.index(finger)
        clear = R.hold_point_clearance(
            jnp.asarray(d.site_xpos[self.tip_sites[thumb]]),
            jnp.asarray(d.site_xpos[self.tip_sites[other]]),
            jnp.asarray(d.site_xpos[self.mid_sites[other]]),
            radius,
        )
        return jnp.maximum(clear, 1e-3)

    def _finger_radius(self, m: mujoco.MjModel) -> float:
        body = int(m.site_bodyid[self.tip_sites[FINGERS.index("middle")]])
        round_types = {
            int(t)
            for t in (
                mujoco.mjtGeom.mjGEOM_CAPSULE,
                mujoco.mjtGeom.mjGEOM_SPHERE,
                mujoco.mjtGeom.mjGEOM_CYLINDER,
            )
        }
        radii = [
            m.geom_size[g, 0]
            for g in range(m.ngeom)
            if m.geom_bodyid[g] == body and int(m.geom_type[g]) in round_types
        ]
        return float(min(radii)) if radii else 0.0

    # ---------------------------------------------------------------- per-env pieces

    def _model_of(self, instance, mass) -> mjx.Model:
        model = instance_model(self.model, self.model_axes, instance)
        return with_object_mass(model, self.object_body, self.object_dof, mass)

    def _hand_pose(self, d: mjx.Data):
        return d.site_xpos[self.hand_site], quat_mul(d.xquat[self.hand_body], self._site_quat())

    def _site_quat(self):
        return jnp.asarray(self.mj_model.site_quat[self.hand_site], jnp.float32)

    def _quantities(self, model: mjx.Model, d: mjx.Data, info: dict) -> dict:
        """Everything obs, reward and termination need, from a data whose kinematics are current."""
        inst = info["instance_id"]
        hand_pos, hand_quat = self._hand_pose(d)
        obj_pos = d.xpos[self.object_body]
        obj_quat = d.xquat[self.object_body]
        tips = d.site_xpos[self.tip_sites]
        mids = d.site_xpos[self.mid_sites]
        points = jnp.concatenate([tips, mids])
        point_sdf = sdf_query(self.sdf, inst, point_to_frame(obj_pos, obj_quat, points))
        thumb, middle, index = FINGERS.index("thumb"), FINGERS.index("middle"), FINGERS.index("index")
        hold = R.hold_points(tips[thumb], tips[middle], mids[middle])
        hold_sdf = sdf_query(self.sdf, inst, point_to_frame(obj_pos, obj_quat, hold))
        hand_pos_o, hand_quat_o = pose_in_frame(obj_pos, obj_quat, hand_pos, hand_quat)
        joints = d.qpos[self.hand_qpos]
        target = self.targets[inst]
        dhr = quat_distance(hand_quat_o, target[3:7])
        index_local = point_to_frame(obj_pos, obj_quat, tips[index])
        if self.representation == "explicit":
            dpos = jnp.linalg.norm(hand_pos_o - target[:3])
            dhj = jnp.mean(jnp.abs(joints - target[7:12]))
        else:
            dpos = jnp.linalg.norm(index_local - target[:3])
            dhj = jnp.zeros(())
        verts_z = obj_pos[2] + quat_rotate(obj_quat, self.vertices[inst])[:, 2]
        clearance = jnp.min(verts_z) - self.table_height
        origin = hand_pos[:2] if self.orient_from_hand else self.base_pos[:2]  # docs/env.md
        nominal = yaw_quat(R.nominal_yaw(obj_pos[:2], origin, self.orient_yaw_offset[inst]))
        if self.analytic_arm:
            jac_det = kinematics.manipulability(d.qpos[self.arm_qpos])  # |det J|: r_MP takes the abs
        else:
            jacp, jacr = mjx_support.jac(model, d, hand_pos, self.hand_body)
            jac_det = jnp.linalg.det(jnp.concatenate([jacp[self.arm_dof].T, jacr[self.arm_dof].T]))
        return {
            "hand_pos": hand_pos,
            "hand_quat": hand_quat,
            "joints": joints,
            "obj_pos": obj_pos,
            "obj_quat": obj_quat,
            "index_local": index_local,
            "point_sdf": point_sdf,
            "hold_sdf": hold_sdf,
            "dpos": dpos,
            "dhr": dhr,
            "dhj": dhj,
            "dor": quat_distance(obj_quat, nominal),
            "tilt": tilt(obj_quat),
            "clearance": clearance,
            "jac_det": jac_det,
        }

    def _observe(self, rng, q: dict, d: mjx.Data, info: dict):
        inst = info["instance_id"]
        x = O.ObsInputs(
            hand_pos=q["hand_pos"],
            hand_quat=q["hand_quat"],
            hand_joints=q["joints"],
            obj_pos=q["obj_pos"],
            obj_quat=q["obj_quat"],
            bbox_min=self.bbox_min[inst],
            bbox_max=self.bbox_max[inst],
            point_sdf=q["point_sdf"],
            category=jax.nn.one_hot(info["category"], len(CATEGORIES)),
            target=self.targets[inst],
        )
        obs, clean = O.observe(rng, x, self.cfg.env.noise)
        obj_vel = d.qvel[self.object_dof : self.object_dof + 6]
        privileged = jnp.concatenate([clean, obj_vel, info["mass"][None], q["clearance"][None]])
        return obs, privileged

    def _prev(self, q: dict) -> dict:
        return {k: q[k] for k in ("dpos", "dhr", "dhj", "dor", "hold_sdf")}

    def _rewards(self, prev: dict, q: dict, info: dict):
        r, dt = self.cfg.reward, self.cfg.env.control_dt
        hp_prox = self.cfg.robot.hand_length
        stage = info["stage"]
        terms = {}
        if self.representation == "explicit":
            terms["r_hp"] = R.r_hp(prev["dpos"], q["dpos"], r.v_hand_linear, dt)
            terms["r_hr"] = R.r_hr(prev["dhr"], q["dhr"], r.v_hand_angular, dt)
            lam = R.lam(q["dpos"], q["dhr"], hp_prox, r.hr_prox)
            terms["r_hj"] = lam * R.r_hj(prev["dhj"], q["dhj"], r.v_finger, dt)
            success = R.r_T_explicit(
                q["dpos"], q["dhr"], q["dhj"], r.threshold_position, r.threshold_rotation, r.threshold_joints
            )
        else:
            terms["r_ip"] = R.r_ip(prev["dpos"], q["dpos"], r.v_hand_linear, r.v_fingertip_rel, dt)
            terms["r_hr"] = R.r_hr(prev["dhr"], q["dhr"], r.v_hand_angular, dt)
            terms["r_lift"] = R.r_lift(q["clearance"], r.lift_offset)
            success = R.r_T_constraint(
                q["dpos"], q["dhr"], q["clearance"], self.stage_lift[stage],
                r.threshold_position, r.threshold_rotation, r.lift_offset,
            )  # fmt: skip
        # the stage's upright rule (StageConfig.max_tilt): r_T on a knocked-over object is no success
        success = success * (q["tilt"] <= self.stage_max_tilt[stage])
        terms["r_reach"] = R.r_reach(prev["hold_sdf"], q["hold_sdf"], r.v_hand_linear * dt)
        terms["r_hold"] = R.r_hold(q["hold_sdf"], r.hold_rho, self.hold_d_max)
        terms["r_orient"] = R.r_orient(prev["dor"], q["dor"])
        terms["r_MP"] = R.r_MP(q["jac_det"], self.j_max)
        terms["r_T"] = success
        enabled = {t: self.stage_enabled[stage, i] for i, t in enumerate(self.terms)}
        total, contributions = R.combine(terms, r.scales, enabled)
        return total, contributions, success > 0

    # ---------------------------------------------------------------- resets

    def _sample_object_pose(self, rng, inst, placement):
        """Object pose for the stage's placement (see docs/env.md)."""
        init = self.cfg.env.init
        k_rot, k_yaw, k_xy, k_far = jax.random.split(rng, 4)
        # full: 20/40/40 upright / on its left side (+y down) / on its right side (+y up)
        side = jax.random.choice(k_rot, 3, p=jnp.array([init.p_upright, init.p_left, init.p_right]))
        side = jnp.where(placement == PLACEMENTS.index("upright"), 0, side)
        roll = jnp.array([0.0, -math.pi / 2, math.pi / 2])[side]
        base = axis_angle_to_quat(jnp.array([1.0, 0.0, 0.0]) * roll)
        yaw = jax.random.uniform(k_yaw, (), minval=-math.pi, maxval=math.pi)
        q_full = quat_mul(yaw_quat(yaw), base)
        verts_full = quat_rotate(q_full[None], self.vertices[inst])
        xy_full = self._workspace_xy(k_xy, verts_full, init)
        z_full = self.table_height - jnp.min(verts_full[:, 2]) + DROP_CLEARANCE
        # near: the nominal start (target grasp init.near_offset before the hand); far: the object moved
        # further along the hand's approach direction, FAR_OFFSET in all
        extra = jnp.where(
            placement == PLACEMENTS.index("near"),
            0.0,
            jax.random.uniform(k_far, (), minval=FAR_OFFSET[0], maxval=FAR_OFFSET[1]) - init.near_offset,
        )
        pos_nom = self.nominal_obj_pos[inst].at[:2].add(extra * self.nominal_approach[inst])
        full = random_start(placement)  # 'upright' is 'full' with the object standing (side 0)
        pos = jnp.where(full, jnp.array([xy_full[0], xy_full[1], z_full]), pos_nom)
        quat = jnp.where(full, q_full, self.nominal_obj_quat[inst])
        return pos, quat, jnp.where(full, side, 0)

    def _workspace_xy(self, rng, verts_rotated, init):
        """Uniform position with >= min_bbox_in_workspace of the footprint inside the workspace
        (rejection over PLACE_CANDIDATES draws; the workspace centre if none passes)."""
        lo_ws, hi_ws = jnp.asarray(init.workspace_min), jnp.asarray(init.workspace_max)
        lo_b, hi_b = jnp.min(verts_rotated[:, :2], axis=0), jnp.max(verts_rotated[:, :2], axis=0)
        size = jnp.maximum(hi_b - lo_b, 1e-6)
        cand = jax.random.uniform(rng, (PLACE_CANDIDATES, 2), minval=lo_ws - hi_b, maxval=hi_ws - lo_b)
        overlap = jnp.clip(jnp.minimum(cand + hi_b, hi_ws) - jnp.maximum(cand + lo_b, lo_ws), 0.0, None)
        frac = jnp.prod(overlap / size, axis=-1)
        ok = frac >= init.min_bbox_in_workspace
        first = jnp.argmax(ok)
        centre = 0.5 * (lo_ws + hi_ws) - 0.5 * (lo_b + hi_b)
        return jnp.where(ok[first], cand[first], centre)

    def _sample_arm(self, rng, inst, placement):
        """The nominal start's arm for near/far; for full and upright a random pose of the arm bank."""
        random_q = self.arm_bank[jax.random.randint(rng, (), 0, self.arm_bank.shape[0])]
        return jnp.where(random_start(placement), random_q, self.nominal_arm[inst])

    def _draw_one(self, rng, stage, slot_instance):
        """A fresh episode's data and info, its kinematics not yet computed (:meth:`_settle` does
        that); its instance is drawn at random (train) or ``slot_instance`` (eval). Returns
        ``(data, info, observation key)``."""
        k_inst, k_mass, k_arm, k_obj, k_obs, k_next = jax.random.split(rng, 6)
        if self.mode == "eval":
            inst = slot_instance
        else:
            inst = jax.random.randint(k_inst, (), 0, self.num_instances)
        cat = self.category_of[inst]
        clip = self.cfg.env.mass.clip_sigma
        mass = self.mass_mean[cat] + self.mass_std[cat] * jnp.clip(jax.random.normal(k_mass), -clip, clip)
        placement = self.stage_placement[stage]
        qpos = jnp.asarray(self.mj_model.qpos0, jnp.float32)
        # near/far: the instance's start hand (open, or a pre-shaped thumb); full/upright: the open hand
        fingers = jnp.where(
            random_start(placement), jnp.asarray(self.hand_ctrl_range[:, 0]), self.start_fingers[inst]
        )
        qpos = qpos.at[self.hand_qpos].set(fingers)
        arm_q = self._sample_arm(k_arm, inst, placement)
        qpos = qpos.at[self.arm_qpos].set(arm_q)
        obj_pos, obj_quat, side = self._sample_object_pose(k_obj, inst, placement)
        qpos = qpos.at[self.object_qpos : self.object_qpos + 3].set(obj_pos)
        qpos = qpos.at[self.object_qpos + 3 : self.object_qpos + 7].set(obj_quat)
        ctrl = jnp.zeros(self.mj_model.nu).at[self.arm_act].set(arm_q)
        ctrl = ctrl.at[self.hand_act].set(fingers)
        info = {
            "rng": k_next,
            "instance_id": inst,
            "category": cat,
            "stage": stage,
            "step": jnp.zeros((), jnp.int32),
            "mass": mass,
            "finger_target": ctrl[self.hand_act],
            "truncated": jnp.zeros((), bool),
            "init_side": side,  # index into START_SIDES (a 'full' placement's; the others stand upright)
            **self._grasp_test_info(),
        }
        return self._data0.replace(qpos=qpos, ctrl=ctrl), info, k_obs

    def _settle(self, d, info, k_obs):
        """Kinematics, quantities and observation of a data whose positions are new (a physics step
        or a fresh draw). Kinematics only: the next ``mjx.step`` runs the full forward pass
        (collisions) itself. The step runs it once over the pair (stepped, fresh draw), so XLA
        compiles this code once, not twice (docs/performance.md, session 14)."""
        model = self._model_of(info["instance_id"], info["mass"])
        d = mjx.com_pos(model, mjx.kinematics(model, d))
        q = self._quantities(model, d, info)
        obs, privileged = self._observe(k_obs, q, d, info)
        return d, q, obs, privileged

    @staticmethod
    def _settle_info(info: dict) -> dict:
        """The info fields :meth:`_settle` reads (the pair it runs over stacks only these)."""
        return {k: info[k] for k in ("instance_id", "category", "mass")}

    def _reset_one(self, rng, stage, slot_instance):
        """A fresh episode: ``(data, obs, privileged obs, info)``."""
        d, info, k_obs = self._draw_one(rng, stage, slot_instance)
        d, q, obs, privileged = self._settle(d, info, k_obs)
        info["prev"] = self._prev(q)
        return d, obs, privileged, info

    # ---------------------------------------------------------------- public API

    def reset(self, rng: jax.Array, stage: int | jnp.ndarray | None = None) -> State:
        """Fresh episodes for all envs; ``stage`` (int or ``[num_envs]``) defaults to the
        curriculum's first stage (the last one when the curriculum is disabled)."""
        stage = self.initial_stage if stage is None else stage
        stages = jnp.broadcast_to(jnp.asarray(stage, jnp.int32), (self.num_envs,))
        keys = jax.random.split(rng, self.num_envs)
        slots = jnp.arange(self.num_envs, dtype=jnp.int32) % self.num_instances
        d, obs, privileged, info = jax.vmap(self._reset_one)(keys, stages, slots)
        info["final_obs"] = obs
        info["final_privileged_obs"] = privileged
        info["final_instance_id"] = info["instance_id"]
        zeros = jnp.zeros(self.num_envs)
        metrics = {f"reward/{t}": zeros for t in self.terms}
        names = (
            "success",
            "fell",
            "tipped",
            "timeout",
            "nan_reset",
            "episode_done",
            "lambda",
            "lift_clearance",
        )
        names += ("pregrasp",) if self.mode == "eval" else ()
        names += ("index_error",) if self._runs_grasp_test() else ()
        for name in names + ("dist/pos", "dist/rot", "dist/joints", "dist/tilt", "dist/target"):
            metrics[name] = zeros
        return State(d, obs, privileged, zeros, jnp.zeros(self.num_envs, bool), metrics, info)

    def _ik(self, model, d, target_pos, target_quat):
        """Damped least-squares IK of the hand site over the 6 arm joints, from the current pose:
        the UR5e's closed form (``fcg.robot.kinematics.solve_ik``, joint steps capped) when it is
        the scene's arm, else MJX's Jacobian. In the MJX form the first iteration uses ``d``'s
        kinematics; the rest run in a ``fori_loop`` so the kinematics are traced (and compiled)
        once, whatever ``ik_iterations`` is."""
        damping = self.cfg.robot.ik_damping
        if self.analytic_arm:
            q = kinematics.solve_ik(
                d.qpos[self.arm_qpos], target_pos, quat_to_mat(target_quat), self.cfg.robot.ik_iterations,
                damping, self.base_pos,
            )  # fmt: skip
            return jnp.clip(q, self.arm_range[:, 0], self.arm_range[:, 1])

        def update(dk, q):
            pos, quat = self._hand_pose(dk)
            err = jnp.concatenate([target_pos - pos, quat_to_rotvec(quat_mul(target_quat, quat_conj(quat)))])
            jacp, jacr = mjx_support.jac(model, dk, pos, self.hand_body)
            jac = jnp.concatenate([jacp[self.arm_dof].T, jacr[self.arm_dof].T])
            dq = jac.T @ jnp.linalg.solve(jac @ jac.T + damping**2 * jnp.eye(6), err)
            return q.at[self.arm_qpos].add(dq)

        def iterate(_, q):
            return update(mjx.com_pos(model, mjx.kinematics(model, d.replace(qpos=q))), q)

        q = jax.lax.fori_loop(1, self.cfg.robot.ik_iterations, iterate, update(d, d.qpos))
        return jnp.clip(q[self.arm_qpos], self.arm_range[:, 0], self.arm_range[:, 1])

    def _off_table(self, obj_pos):
        """Centre beyond the table's extent (when the robot config has one: a plane table is
        infinite in MuJoCo, so leaving it sideways is only seen here)."""
        lo, hi = getattr(self.cfg.robot, "table_min", None), getattr(self.cfg.robot, "table_max", None)
        if lo is None or hi is None:
            return jnp.zeros((), bool)
        return jnp.any(obj_pos[:2] < jnp.asarray(lo)) | jnp.any(obj_pos[:2] > jnp.asarray(hi))

    def _step_one(self, d, info, action):
        r = self.cfg.reward
        dt = self.cfg.env.control_dt
        model = self._model_of(info["instance_id"], info["mass"])
        action = jnp.clip(action, -1.0, 1.0)
        action, info = self._grasp_test_action(d, info, action)
        hand_pos, hand_quat = self._hand_pose(d)
        target_pos = hand_pos + action[:3] * r.v_hand_linear * dt
        target_quat = quat_normalize(quat_mul(euler_to_quat(action[3:6] * r.v_hand_angular * dt), hand_quat))
        arm_q = self._ik(model, d, target_pos, target_quat)
        fingers = jnp.clip(
            info["finger_target"] + action[6:11] * r.v_finger * dt,
            self.hand_ctrl_range[:, 0],
            self.hand_ctrl_range[:, 1],
        )
        ctrl = d.ctrl.at[self.arm_act].set(arm_q).at[self.hand_act].set(fingers)
        d = d.replace(ctrl=ctrl)
        d = jax.lax.fori_loop(0, self.cfg.env.substeps, lambda _, x: mjx.step(model, x), d)
        info = {**info, "finger_target": fingers, "step": info["step"] + 1}
        k_obs, k_reset, k_next = jax.random.split(info["rng"], 3)
        # the auto-reset's fresh draw (kept where the episode ends), settled in one call with the
        # stepped state: their kinematics, quantities and observations are compiled once
        d_new, info_new, k_obs_new = self._draw_one(k_reset, info["stage"], info["instance_id"])
        pair = jax.tree_util.tree_map(
            lambda old, new: jnp.stack([old, new]),
            (d, self._settle_info(info), k_obs),
            (d_new, self._settle_info(info_new), k_obs_new),
        )
        settled = jax.vmap(self._settle)(*pair)
        d, q, obs, privileged = jax.tree_util.tree_map(lambda x: x[0], settled)
        d_new, q_new, obs_new, priv_new = jax.tree_util.tree_map(lambda x: x[1], settled)
        info_new["prev"] = self._prev(q_new)
        total, contributions, success = self._rewards(info["prev"], q, info)
        success, finished, testing, outcome_metrics, test_info = self._outcome(success, q, info)
        bad = ~(
            jnp.all(jnp.isfinite(d.qpos))
            & jnp.all(jnp.isfinite(d.qvel))
            & jnp.all(jnp.abs(d.qvel) < MAX_QVEL)
        )
        fell = (q["obj_pos"][2] < self.table_height + self.cfg.env.fall_height) | self._off_table(
            q["obj_pos"]
        )
        stage = info["stage"]  # knocked over in a stage that needs the object standing: a failure
        tipped = self.stage_end_tipped[stage] & (q["tilt"] > self.stage_max_tilt[stage]) & ~testing
        timeout = (info["step"] >= self.episode_steps) & ~testing
        success = success & ~bad
        finished = finished & ~bad
        fell = fell & ~bad
        tipped = tipped & ~(finished | fell | bad)
        done = finished | fell | tipped | timeout | bad
        truncated = timeout & ~(finished | fell | tipped | bad)
        safe = lambda x: jnp.where(bad, 0.0, x)  # noqa: E731 (no NaN leaks into the learner)
        metrics = {f"reward/{t}": safe(v) for t, v in contributions.items()}
        metrics.update(
            success=success.astype(jnp.float32),
            fell=fell.astype(jnp.float32),
            tipped=tipped.astype(jnp.float32),
            timeout=truncated.astype(jnp.float32),
            nan_reset=bad.astype(jnp.float32),
            episode_done=done.astype(jnp.float32),
            **{"lambda": safe(R.lam(q["dpos"], q["dhr"], self.cfg.robot.hand_length, r.hr_prox))},
            **{
                "dist/pos": safe(q["dpos"]),
                "dist/rot": safe(q["dhr"]),
                "dist/joints": safe(q["dhj"]),
                "dist/tilt": safe(q["tilt"]),
                "dist/target": safe(self._target_gap(q)),
            },
            lift_clearance=safe(q["clearance"]),
            **{k: jnp.where(bad, 0.0, v.astype(jnp.float32)) for k, v in outcome_metrics.items()},
        )
        info = {**info, **test_info, "prev": self._prev(q), "rng": k_next, "truncated": truncated}
        # auto-reset: the fresh draw for done envs (the step's own obs is kept as final_obs)
        pick = lambda new, old: jnp.where(done, new, old)  # noqa: E731
        d_out = jax.tree_util.tree_map(pick, d_new, d)
        info_out = jax.tree_util.tree_map(pick, info_new, {k: info[k] for k in info_new})
        info_out["truncated"] = truncated
        info_out["final_instance_id"] = info["instance_id"]
        info_out["final_obs"] = jnp.where(bad, 0.0, obs)
        info_out["final_privileged_obs"] = jnp.where(bad, 0.0, privileged)
        return d_out, pick(obs_new, obs), pick(priv_new, privileged), safe(total), done, metrics, info_out

    def step(self, state: State, action: jnp.ndarray) -> State:
        """One control step for every env (physics substeps, IK, obs, reward, auto-reset)."""
        info = {k: v for k, v in state.info.items() if not k.startswith("final_")}
        d, obs, privileged, reward, done, metrics, info = jax.vmap(self._step_one)(state.data, info, action)
        return State(d, obs, privileged, reward, done, metrics, info)

    # ---------------------------------------------------------------- evaluation mode

    def _runs_grasp_test(self) -> bool:
        return self.mode == "eval" and self.representation == "explicit"

    def _grasp_test_info(self) -> dict:
        """Per-env state of the close-and-lift test (explicit eval only): phase 0 policy, 1 closing,
        2 lifting; steps into the phase; hand pose and finger targets at the pre-grasp."""
        if not self._runs_grasp_test():
            return {}
        return {
            "test_phase": jnp.zeros((), jnp.int32),
            "test_count": jnp.zeros((), jnp.int32),
            "hold_pos": jnp.zeros(3),
            "hold_quat": jnp.array([1.0, 0.0, 0.0, 0.0]),
            "hold_fingers": jnp.zeros(5),
        }

    def _grasp_test_action(self, d, info, action):
        """During the test the policy's action is replaced: the hand holds its pre-grasp pose
        (closing) or rises straight up by eval.lift_height (lifting) through the IK, and the finger
        targets ramp to their closed limit over eval.close_steps."""
        if not self._runs_grasp_test():
            return action, info
        e, r, dt = self.cfg.eval, self.cfg.reward, self.cfg.env.control_dt
        phase, count = info["test_phase"], info["test_count"]
        hand_pos, hand_quat = self._hand_pose(d)
        goal = jnp.where(
            phase == 2, lift_goal(info["hold_pos"], count, e.lift_steps, e.lift_height), info["hold_pos"]
        )
        pose = pose_action(
            hand_pos, hand_quat, goal, info["hold_quat"], r.v_hand_linear * dt, r.v_hand_angular * dt
        )
        scripted = jnp.concatenate([pose, jnp.zeros(5)])
        closed = jnp.asarray(self.hand_ctrl_range[:, 1])
        ramp = closing_fingers(info["hold_fingers"], closed, count, e.close_steps)
        fingers = jnp.where(phase == 1, ramp, info["finger_target"])
        return jnp.where(phase > 0, scripted, action), {**info, "finger_target": fingers}

    def _target_gap(self, q):
        """:func:`fcg.env.rewards.target_gap` of this representation's pose conditions."""
        r = self.cfg.reward
        dhj = q["dhj"] if self.representation == "explicit" else None
        return R.target_gap(
            q["dpos"], q["dhr"], dhj, r.threshold_position, r.threshold_rotation, r.threshold_joints
        )

    def _outcome(self, reached, q, info):
        """``(success, finished, testing, metrics, info updates)`` of one env's step, given the
        r_T condition ``reached``. Train: success = finished = r_T. Eval, constraint: the same, and
        ``pregrasp`` = the constraint met (lifted or not). Eval, explicit: r_T is the pre-grasp; it
        starts the close-and-lift test, and the attempt finishes when the lift does, successful
        iff :func:`fcg.env.scripted.grasp_held` (``index_error``, from the pre-grasp on: the index
        fingertip's distance from the grasp's index target, object frame); the step limit does not
        cut a running test."""
        no = jnp.zeros((), bool)
        if self.mode == "train":
            return reached, reached, no, {}, {}
        r = self.cfg.reward
        if not self._runs_grasp_test():
            met = R.r_T_constraint(q["dpos"], q["dhr"], q["clearance"], False, r.threshold_position,
                                   r.threshold_rotation, r.lift_offset) > 0  # fmt: skip
            return reached, reached, no, {"pregrasp": met}, {}
        e = self.cfg.eval
        phase, count = info["test_phase"], info["test_count"]
        pregrasp = reached & (phase == 0)
        closed = (phase == 1) & (count + 1 >= e.close_steps)
        lifted = (phase == 2) & (count + 1 >= e.lift_steps)
        index_target = self.index_targets[info["instance_id"]]
        index_error = jnp.where(pregrasp | (phase > 0), jnp.linalg.norm(q["index_local"] - index_target), 0.0)
        held = grasp_held(index_error, q["clearance"], e.lift_height, e.lift_fraction, e.index_tolerance)
        updates = {
            "test_phase": jnp.where(pregrasp, 1, jnp.where(closed, 2, phase)),
            "test_count": jnp.where(pregrasp | closed, 0, count + 1),
            "hold_pos": jnp.where(pregrasp, q["hand_pos"], info["hold_pos"]),
            "hold_quat": jnp.where(pregrasp, q["hand_quat"], info["hold_quat"]),
            "hold_fingers": jnp.where(pregrasp, info["finger_target"], info["hold_fingers"]),
        }
        metrics = {"pregrasp": pregrasp, "index_error": index_error}
        return lifted & held, lifted, pregrasp | (phase > 0), metrics, updates

    def trace_frame(self, state: State, slots: jnp.ndarray) -> dict[str, jnp.ndarray]:
        """What a recorded step of the env slots ``slots`` needs (world frame, ``[len(slots), ...]``):
        every body's pose, qpos, the target grasp (hand pose, or index tip + hand orientation, and
        the target joints), the 10 SDF query points with their distances, the 6 hold points."""
        d = jax.tree_util.tree_map(lambda x: x[slots], state.data)
        inst = state.info["instance_id"][slots]
        obj_pos, obj_quat = d.xpos[:, self.object_body], d.xquat[:, self.object_body]
        target = self.targets[inst]
        target_pos, target_quat = pose_from_frame(obj_pos, obj_quat, target[:, :3], target[:, 3:7])
        tips, mids = d.site_xpos[:, self.tip_sites], d.site_xpos[:, self.mid_sites]
        points = jnp.concatenate([tips, mids], axis=1)
        local = point_to_frame(obj_pos[:, None], obj_quat[:, None], points)
        thumb, middle = FINGERS.index("thumb"), FINGERS.index("middle")
        return {
            "xpos": d.xpos,
            "xquat": d.xquat,
            "qpos": d.qpos,
            "target_pos": target_pos,
            "target_quat": target_quat,
            "target_joints": target[:, 7:12]
            if self.representation == "explicit"
            else jnp.zeros((len(slots), 0)),
            "sdf_points": points,
            "sdf_distances": jax.vmap(lambda i, p: sdf_query(self.sdf, i, p))(inst, local),
            "hold_points": R.hold_points(tips[:, thumb], tips[:, middle], mids[:, middle]),
            "stage": state.info["stage"][slots],
        }

    def recording_model(self, instance: int, scene_fn=None) -> mujoco.MjModel:
        """The MuJoCo model of one instance's scene (its own object hulls), for recordings."""
        if scene_fn is None:
            from fcg.robot.scene import build_scene as scene_fn
        spec = scene_fn(self.instances[instance].hulls, self.cfg.robot)
        _apply_physics_options(spec, self.cfg)
        return spec.compile()

    # ---------------------------------------------------------------- the jitted update's arguments

    def shared_arrays(self) -> dict:
        """The large read-only arrays every env reads, for a jitted update to take as an argument
        (:meth:`with_shared` reads them back): closed over, XLA embeds them in the program, and the
        default dataset's SDF bank (25 MB) then sat in every compiled update and exported trace,
        too large for a GPU call to carry its cache (docs/performance.md, "The warm start")."""
        return {"sdf": self.sdf}

    def with_shared(self, shared: dict) -> Env:
        """This env reading ``shared`` (tracers inside ``jit``) instead of its own arrays."""
        env = copy.copy(self)
        env.sdf = shared["sdf"]
        return env

    # ---------------------------------------------------------------- curriculum helpers

    def set_stage(self, state: State, stage: int | jnp.ndarray) -> State:
        """Switch the curriculum stage (int or per env); it applies from each env's next reset,
        and immediately to reward switches and the success criterion."""
        stages = jnp.broadcast_to(jnp.asarray(stage, jnp.int32), (self.num_envs,))
        return state.replace(info={**state.info, "stage": stages})

    def episode_stats(self, state: State) -> tuple[jnp.ndarray, jnp.ndarray]:
        """Per-instance ``(episodes_finished, successes)`` of this step, ``[num_instances]`` each,
        counted on the instance of each episode that just ended (``info['final_instance_id']``)."""
        ids = state.info["final_instance_id"]
        done = state.done.astype(jnp.float32)
        success = state.metrics["success"]
        n = self.num_instances
        return jax.ops.segment_sum(done, ids, n), jax.ops.segment_sum(success, ids, n)
