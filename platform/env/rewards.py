"""Every reward term of the paper (SPEC.md, Pavlichenko & Behnke 2025, Sec. III-C and IV-B) as its
own pure function, named after the paper's symbol. Each returns the unscaled term, in [-1, 1] or
[0, 1] for motions within the velocity limits; scales and switches are applied by :func:`combine`.

Differential terms take the distance at t-1 and at t: r_x = (D_x(t-1) - D_x(t)) / D_x_max with
D_x_max = v_max * dt, so moving towards the target at the speed limit earns 1 per step.
"""

from __future__ import annotations

import jax.numpy as jnp


def differential(d_prev: jnp.ndarray, d_now: jnp.ndarray, d_max: float) -> jnp.ndarray:
    return (d_prev - d_now) / d_max


def r_hp(dhp_prev, dhp, v_max: float, dt: float):
    """Hand position reward; D_hp = ||h_p^O - g_p^O|| (object frame), v_max 1 m/s."""
    return differential(dhp_prev, dhp, v_max * dt)


def r_hr(dhr_prev, dhr, v_max: float, dt: float):
    """Hand rotation reward; D_hr = phi(h_r^O, g_r^O), v_max pi rad/s."""
    return differential(dhr_prev, dhr, v_max * dt)


def r_hj(dhj_prev, dhj, v_max: float, dt: float):
    """Hand joint reward; D_hj = mean_i |h_j_i - g_j_i| over the actuated joints, v_max pi rad/s."""
    return differential(dhj_prev, dhj, v_max * dt)


def lam(dhp, dhr, hp_prox: float, hr_prox: float):
    """Joint importance lambda in [0, 1]: the finger term matters only near the target pose."""
    return (1.0 - jnp.minimum(hp_prox, dhp) / hp_prox) * (1.0 - jnp.minimum(hr_prox, dhr) / hr_prox)


def r_ip(dip_prev, dip, v_hand: float, v_tip_rel: float, dt: float):
    """Index fingertip reward (constraint representation); D_ip_max = (v_hand + v_tip_rel) * dt."""
    return differential(dip_prev, dip, (v_hand + v_tip_rel) * dt)


def r_reach(sdf_prev, sdf_now, dhp_max: float):
    """Reach reward: sum over the K hold points of their approach to the object surface / D_hp_max.

    ``sdf_*`` are the points' signed distances ``[..., K]``. Distances are floored at 0: the term
    rewards motion towards the surface; what happens inside the object is r_hold's business
    (otherwise pushing a point deeper would also count as "reaching").
    """
    d_prev = jnp.maximum(sdf_prev, 0.0)
    d_now = jnp.maximum(sdf_now, 0.0)
    return jnp.sum(d_prev - d_now, axis=-1) / dhp_max


def r_hold(sdf_points, rho: float, d_max):
    """Hold reward: (1/K) sum_k clip((depth_k - rho) / d_k_max, 0, 1), with depth_k = -sdf(H_k).

    Sign convention: the SDF is negative inside the object, so the paper's d(H_k) is read as the
    *penetration depth* of the hold point (positive inside). A hold point earns reward once its
    sphere of radius rho lies wholly inside the object, growing with depth up to d_k_max, the
    deepest a point can be while the object is still outside the fingers (from the hand geometry).
    A point outside the object earns 0 (the paper: all r_man terms are positive), so an object
    held between thumb and middle finger pays more than a hand hovering next to it.
    ``sdf_points`` ``[..., K]``; ``d_max`` ``[K]``.
    """
    depth = -sdf_points
    return jnp.mean(jnp.clip((depth - rho) / d_max, 0.0, 1.0), axis=-1)


def nominal_yaw(obj_xy, origin_xy, offset):
    """r_orient's nominal yaw (object z up): object x pointing horizontally away from ``origin``
    (the robot base, or the hand: ``reward.orient_reference``), turned by ``offset``."""
    away = obj_xy - origin_xy
    return jnp.arctan2(away[..., 1], away[..., 0]) + offset


def grasp_facing_offset(hand_pos_object):
    """The ``offset`` of :func:`nominal_yaw` around the hand that makes the nominal yaw the object's
    own when the hand is at ``hand_pos_object`` (the target grasp's hand position, object frame):
    D_or is then 0 at the grasp whatever the object's yaw, and r_orient pays for the hand's going
    round to the grasp's side as much as for turning the object."""
    to_object = -hand_pos_object[..., :2]
    return -jnp.arctan2(to_object[..., 1], to_object[..., 0])


def r_orient(dor_prev, dor):
    """Orient reward; D_or = phi(o_r, o_r_nominal), normalised by pi."""
    return differential(dor_prev, dor, jnp.pi)


def r_MP(jac_det, j_max: float):  # noqa: N802 (the paper's symbol)
    """Manipulability penalty in [-1, 0]: -1 at a singularity, 0 from |J| >= J_max on."""
    x = jnp.minimum(jnp.abs(jac_det), j_max) / j_max
    return 1.0 - 2.0 / (1.0 + x**3)


def r_lift(clearance, z_offset: float):
    """Lift reward clip(height / z_offset, 0, 1), not differential.

    ``clearance`` is the object's lowest point above the table top: the paper's o_pz - z_table,
    measured at the bottom of the object so that 15 cm means 15 cm off the table whatever the
    object's size and orientation (the centre of a lying drill or an upright bottle is already
    several cm above the table at rest).
    """
    return jnp.clip(clearance / z_offset, 0.0, 1.0)


def r_T_explicit(dhp, dhr, dhj, t_p: float, t_r: float, t_j: float):  # noqa: N802
    """Target reward (explicit): 1 if D_hp < T_p and D_hr < T_r and D_hj < T_j, else 0."""
    return ((jnp.asarray(dhp) < t_p) & (jnp.asarray(dhr) < t_r) & (jnp.asarray(dhj) < t_j)).astype(
        jnp.float32
    )


def r_T_constraint(dip, dhr, clearance, lift_required, t_p: float, t_r: float, z_offset: float):  # noqa: N802
    """Target reward (constraint): D_ip < T_p and D_hr < T_r and, where the curriculum stage
    requires lifting, the object's lowest point more than z_offset above the table."""
    lifted = jnp.logical_or(jnp.logical_not(lift_required), clearance > z_offset)
    return ((jnp.asarray(dip) < t_p) & (jnp.asarray(dhr) < t_r) & lifted).astype(jnp.float32)


def target_gap(dpos, dhr, dhj, t_p: float, t_r: float, t_j: float):
    """How many of its tolerances the pose is from r_T's pose conditions: the largest of D/T over
    them (explicit: D_hp, D_hr, D_hj; constraint: D_ip and D_hr, ``dhj`` None; the lift is not a
    pose). Below 1 exactly where they all hold, so one number says how near an attempt came."""
    gap = jnp.maximum(jnp.asarray(dpos) / t_p, jnp.asarray(dhr) / t_r)
    return gap if dhj is None else jnp.maximum(gap, jnp.asarray(dhj) / t_j)


TERMS_EXPLICIT = ("r_hp", "r_hr", "r_hj", "r_reach", "r_hold", "r_orient", "r_MP", "r_T")
TERMS_CONSTRAINT = ("r_ip", "r_hr", "r_lift", "r_reach", "r_hold", "r_orient", "r_MP", "r_T")
MAN_TERMS = ("r_reach", "r_hold", "r_orient")


def terms_for(representation: str) -> tuple[str, ...]:
    return TERMS_EXPLICIT if representation == "explicit" else TERMS_CONSTRAINT


def expand_disabled(disabled) -> set[str]:
    """``r_man`` in a disabled list stands for its three parts."""
    out = set(disabled)
    if "r_man" in out:
        out.discard("r_man")
        out.update(MAN_TERMS)
    return out


def combine(terms: dict[str, jnp.ndarray], scales: dict[str, float], enabled: dict[str, jnp.ndarray]):
    """Scaled, switched contributions and their sum.

    ``enabled[name]`` is 1/0 (per env: the curriculum stage can switch terms off). In the explicit
    representation r_hj enters multiplied by lambda (``terms['r_hj']`` is expected to be
    lambda * r_hj already). Returns ``(total, contributions)``.
    """
    contributions = {name: scales[name] * enabled[name] * value for name, value in terms.items()}
    total = sum(contributions.values())
    return total, contributions


# ----------------------------------------------------------------------------- hold points


HOLD_FRACTIONS = (0.25, 0.5, 0.75)  # 3 equidistant interior points per segment


def hold_points(thumb_tip, middle_tip, middle_mid):
    """The K = 6 hold points H: 3 equidistant on thumb tip -> middle fingertip, then 3 on thumb
    tip -> middle-finger middle. Inputs ``[..., 3]``, output ``[..., 6, 3]``."""
    t = jnp.asarray(HOLD_FRACTIONS)[:, None]
    thumb = thumb_tip[..., None, :]
    to_tip = thumb + t * (middle_tip - thumb_tip)[..., None, :]
    to_mid = thumb + t * (middle_mid - thumb_tip)[..., None, :]
    return jnp.concatenate([to_tip, to_mid], axis=-2)


def hold_point_clearance(thumb_tip, middle_tip, middle_mid, finger_radius: float):
    """Distance from each hold point to the closest finger surface (the two finger points its
    segment joins, less the finger radius), ``[..., 6]``. Its maximum over hand configurations is
    d_k_max of r_hold: an object cannot reach deeper than this around a point without
    penetrating a finger."""
    points = hold_points(thumb_tip, middle_tip, middle_mid)
    ends = jnp.stack([middle_tip, middle_tip, middle_tip, middle_mid, middle_mid, middle_mid], axis=-2)
    to_thumb = jnp.linalg.norm(points - thumb_tip[..., None, :], axis=-1)
    to_other = jnp.linalg.norm(points - ends, axis=-1)
    return jnp.maximum(jnp.minimum(to_thumb, to_other) - finger_radius, 0.0)
