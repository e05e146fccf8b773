"""Every reward term against hand-computed values, including r_hold's sign convention."""

import jax.numpy as jnp
import numpy as np
import pytest

from fcg.env import rewards as R

DT = 1 / 30


def test_differential_terms_hand_computed():
    # hand moves 2 cm closer in one step at 1 m/s limit: 0.02 / (1 * 1/30) = 0.6
    assert float(R.r_hp(0.10, 0.08, 1.0, DT)) == pytest.approx(0.6)
    assert float(R.r_hp(0.08, 0.10, 1.0, DT)) == pytest.approx(-0.6)
    # rotation 0.05 rad closer at pi rad/s: 0.05 / (pi/30)
    assert float(R.r_hr(0.30, 0.25, np.pi, DT)) == pytest.approx(0.05 * 30 / np.pi)
    assert float(R.r_hj(0.2, 0.2 - np.pi / 30, np.pi, DT)) == pytest.approx(1.0)
    # index tip: D_max = (1 + 1) m/s * dt
    assert float(R.r_ip(0.1, 0.1 - 2 / 30, 1.0, 1.0, DT)) == pytest.approx(1.0)
    assert float(R.r_orient(np.pi, 0.0)) == pytest.approx(1.0)
    assert float(R.r_orient(0.1, 0.2)) == pytest.approx(-0.1 / np.pi)


def test_nominal_yaw_around_the_base_and_around_the_hand():
    from fcg.env.math import quat_distance, quat_rotate, yaw_quat

    # around the base: object at (1, 1) seen from the origin points 45 deg, plus the offset
    assert float(R.nominal_yaw(jnp.array([1.0, 1.0]), jnp.zeros(2), 0.1)) == pytest.approx(np.pi / 4 + 0.1)
    # around the hand with the grasp-facing offset: D_or is 0 with the hand at the grasp, any yaw
    rng = np.random.default_rng(0)
    for _ in range(20):
        grasp = jnp.asarray(rng.uniform(-0.15, 0.15, 3), jnp.float32)  # hand position, object frame
        yaw, obj = rng.uniform(-np.pi, np.pi), jnp.asarray(rng.uniform(-0.5, 0.5, 3), jnp.float32)
        hand = obj + quat_rotate(yaw_quat(jnp.float32(yaw)), grasp)
        nominal = R.nominal_yaw(obj[:2], hand[:2], R.grasp_facing_offset(grasp))
        assert float(quat_distance(yaw_quat(jnp.float32(yaw)), yaw_quat(nominal))) < 1e-3
    # and it grows as the hand goes round the object away from the grasp's side: a quarter turn
    grasp = jnp.array([-0.1, 0.0, 0.05])
    side = jnp.array([0.0, -0.1])  # the hand at the object's -y side, the object unturned
    nominal = R.nominal_yaw(jnp.zeros(2), side, R.grasp_facing_offset(grasp))
    assert float(quat_distance(yaw_quat(jnp.float32(0.0)), yaw_quat(nominal))) == pytest.approx(
        np.pi / 2, abs=1e-5
    )


def test_lambda():
    assert float(R.lam(0.0, 0.0, 0.2, 1.0)) == pytest.approx(1.0)
    assert float(R.lam(0.1, 0.5, 0.2, 1.0)) == pytest.approx(0.5 * 0.5)
    assert float(R.lam(0.3, 0.0, 0.2, 1.0)) == 0.0  # beyond hp_prox: no joint reward
    assert float(R.lam(0.0, 2.0, 0.2, 1.0)) == 0.0


def test_r_reach_sums_approach_and_floors_inside():
    prev = jnp.array([0.05, 0.04, 0.03, 0.02, 0.01, 0.0])
    now = jnp.array([0.04, 0.04, 0.03, 0.02, 0.01, -0.01])  # one point 1 cm closer, one goes deeper
    assert float(R.r_reach(prev, now, 1 / 30)) == pytest.approx(0.01 * 30)
    assert float(R.r_reach(now, prev, 1 / 30)) == pytest.approx(-0.01 * 30)


def _sphere_sdf(points, radius=0.04):
    return jnp.linalg.norm(points, axis=-1) - radius


def test_r_hold_holding_pays_more_than_hovering():
    """Thumb and middle finger on both sides of a 4 cm sphere vs. the same hand 6 cm beside it."""
    thumb = jnp.array([-0.045, 0.0, 0.0])
    tip = jnp.array([0.045, 0.0, 0.0])
    mid = jnp.array([0.045, 0.0, 0.03])
    d_max = jnp.full(6, 0.045)
    rho = 0.01
    held = R.hold_points(thumb, tip, mid)
    hovering = held + jnp.array([0.0, 0.0, 0.1])
    r_held = float(R.r_hold(_sphere_sdf(held), rho, d_max))
    r_hover = float(R.r_hold(_sphere_sdf(hovering), rho, d_max))
    assert r_hover == 0.0
    assert r_held > 0.2
    # hand-computed: point at the sphere centre has depth 0.04 -> (0.04 - 0.01) / 0.045
    centre_only = R.r_hold(jnp.array([-0.04, 0.1, 0.1, 0.1, 0.1, 0.1]), rho, d_max)
    assert float(centre_only) == pytest.approx((0.03 / 0.045) / 6)
    # bounded to [0, 1]
    assert float(R.r_hold(jnp.full(6, -1.0), rho, d_max)) == 1.0


def test_hold_points_positions_and_clearance():
    thumb = jnp.zeros(3)
    tip = jnp.array([0.08, 0.0, 0.0])
    mid = jnp.array([0.0, 0.04, 0.0])
    pts = np.asarray(R.hold_points(thumb, tip, mid))
    assert np.allclose(pts[:3, 0], [0.02, 0.04, 0.06]) and np.allclose(pts[3:, 1], [0.01, 0.02, 0.03])
    clear = np.asarray(R.hold_point_clearance(thumb, tip, mid, 0.01))
    assert np.allclose(clear, [0.01, 0.03, 0.01, 0.0, 0.01, 0.0])


def test_r_MP_range():
    assert float(R.r_MP(0.0, 0.02)) == pytest.approx(-1.0)
    assert float(R.r_MP(0.02, 0.02)) == pytest.approx(0.0)
    assert float(R.r_MP(1.0, 0.02)) == pytest.approx(0.0)
    assert float(R.r_MP(-0.01, 0.02)) == pytest.approx(1 - 2 / (1 + 0.5**3))


def test_r_lift_and_targets():
    assert float(R.r_lift(-0.01, 0.15)) == 0.0
    assert float(R.r_lift(0.075, 0.15)) == pytest.approx(0.5)
    assert float(R.r_lift(0.3, 0.15)) == 1.0
    assert float(R.r_T_explicit(0.009, 0.14, 0.09, 0.01, 0.15, 0.1)) == 1.0
    for dhp, dhr, dhj in [(0.011, 0.1, 0.05), (0.005, 0.16, 0.05), (0.005, 0.1, 0.11)]:
        assert float(R.r_T_explicit(dhp, dhr, dhj, 0.01, 0.15, 0.1)) == 0.0
    assert float(R.r_T_constraint(0.005, 0.1, 0.0, False, 0.01, 0.15, 0.15)) == 1.0
    assert float(R.r_T_constraint(0.005, 0.1, 0.0, True, 0.01, 0.15, 0.15)) == 0.0
    assert float(R.r_T_constraint(0.005, 0.1, 0.16, True, 0.01, 0.15, 0.15)) == 1.0


def test_target_gap_counts_tolerances_and_agrees_with_r_T():
    assert float(R.target_gap(0.03, 0.15, 0.05, 0.01, 0.15, 0.1)) == pytest.approx(3.0)  # D_hp rules
    assert float(R.target_gap(0.005, 0.45, 0.05, 0.01, 0.15, 0.1)) == pytest.approx(3.0)  # D_hr rules
    assert float(R.target_gap(0.005, 0.03, 0.25, 0.01, 0.15, 0.1)) == pytest.approx(2.5)  # D_hj rules
    assert float(R.target_gap(0.005, 0.03, 0.25, 0.01, 0.15, 1.0)) == pytest.approx(0.5)  # a wider T_j
    assert float(R.target_gap(0.005, 0.03, None, 0.01, 0.15, 0.1)) == pytest.approx(
        0.5
    )  # constraint: no D_hj
    rng = np.random.default_rng(0)
    d = rng.uniform(0, 2, (3, 1000)) * np.array([[0.01], [0.15], [0.1]])
    below = np.asarray(R.target_gap(*d, 0.01, 0.15, 0.1)) < 1
    np.testing.assert_array_equal(below, np.asarray(R.r_T_explicit(*d, 0.01, 0.15, 0.1)) == 1)
    lifted = np.asarray(R.r_T_constraint(d[0], d[1], 0.0, False, 0.01, 0.15, 0.15)) == 1
    np.testing.assert_array_equal(np.asarray(R.target_gap(d[0], d[1], None, 0.01, 0.15, 0.1)) < 1, lifted)


def test_combine_scales_and_switches():
    terms = {"r_hp": jnp.array([1.0, 1.0]), "r_T": jnp.array([1.0, 0.0])}
    enabled = {"r_hp": jnp.array([1.0, 0.0]), "r_T": jnp.array([1.0, 1.0])}
    total, contrib = R.combine(terms, {"r_hp": 1.0, "r_T": 5000.0}, enabled)
    assert np.allclose(np.asarray(total), [5001.0, 0.0])
    assert np.allclose(np.asarray(contrib["r_hp"]), [1.0, 0.0])
    assert R.expand_disabled(["r_man", "r_MP"]) == {"r_reach", "r_hold", "r_orient", "r_MP"}
