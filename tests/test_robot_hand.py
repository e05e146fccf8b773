"""Hand geometry (numpy): dimensions, couplings, forward kinematics against hand-computed values."""

import math

import numpy as np
import pytest

from fcg.robot import hand


def test_hand_length_is_wrist_to_extended_middle_tip():
    tips = hand.finger_points(np.zeros(5))["tip"]
    assert hand.HAND_LENGTH == pytest.approx(tips[2, 0] - hand.WRIST_POS[0])
    assert hand.HAND_LENGTH == pytest.approx(0.19)


def test_coupling_matrix_expands_the_ratios():
    q5 = np.array([0.3, 0.5, 0.7, 0.9, 1.1])
    q11 = dict(zip(hand.JOINT_NAMES, hand.expand_joints(q5), strict=True))
    assert q11["thumb_opposition"] == pytest.approx(0.3)
    assert q11["thumb_distal"] == pytest.approx(0.5 * 1.0)
    assert q11["index_distal"] == pytest.approx(0.7 * 1.045)
    assert q11["middle_proximal"] == pytest.approx(0.9)
    assert q11["little_proximal"] == pytest.approx(1.1)
    assert q11["little_distal"] == pytest.approx(1.1 * 1.045)
    assert len(hand.COUPLINGS) == 6 and len(hand.JOINT_NAMES) == 11


def test_open_hand_tips_lie_along_x_and_thumb_on_minus_y():
    pts = hand.finger_points(np.zeros(5))
    for i, d in enumerate(hand.DIGITS[1:], start=1):
        expected = np.array(d.base_pos) + [d.proximal_length + d.distal_length, 0, 0]
        np.testing.assert_allclose(pts["tip"][i], expected, atol=1e-12)
        np.testing.assert_allclose(
            pts["mid"][i], np.array(d.base_pos) + [d.proximal_length, 0, 0], atol=1e-12
        )
    thumb_dir = pts["tip"][0] - np.array(hand.THUMB.base_pos)
    assert thumb_dir[1] < -0.05 and abs(thumb_dir[2]) < 1e-12  # spread in the palm plane, -y side


def test_finger_flexion_curls_towards_palm_normal():
    # index MCP at 90 deg: proximal link along +z, distal continues curling back towards -x
    q5 = np.array([0.0, 0.0, math.pi / 2, 0.0, 0.0])
    pts = hand.finger_points(q5)
    d = hand.INDEX
    mid = np.array(d.base_pos) + [0, 0, d.proximal_length]
    np.testing.assert_allclose(pts["mid"][1], mid, atol=1e-12)
    a = math.pi / 2 * (1 + 1.045)  # absolute distal angle
    tip = mid + d.distal_length * np.array([math.cos(a), 0, math.sin(a)])
    np.testing.assert_allclose(pts["tip"][1], tip, atol=1e-12)


def test_opposition_brings_thumb_in_front_of_palm():
    tip0 = hand.finger_points(np.zeros(5))["tip"][0]
    tip1 = hand.finger_points(np.array([math.pi / 2, 0, 0, 0, 0]))["tip"][0]
    base = np.array(hand.THUMB.base_pos)
    length = hand.THUMB.proximal_length + hand.THUMB.distal_length
    np.testing.assert_allclose(np.linalg.norm(tip1 - base), length, atol=1e-12)
    assert tip1[2] - base[2] == pytest.approx(-(tip0[1] - base[1]))  # -y swung onto +z
    assert tip1[1] == pytest.approx(base[1])


def test_pinch_is_reachable():
    """Some in-range configuration brings thumb tip and index tip within a finger width."""
    rng = np.random.default_rng(0)
    lo, hi = hand.ACTUATED_RANGE.T
    q = lo + (hi - lo) * rng.random((20000, 5))
    tips = hand.finger_points(q)["tip"]
    gap = np.linalg.norm(tips[:, 0] - tips[:, 1], axis=-1)
    assert gap.min() < hand.THUMB.radius + hand.INDEX.radius


def test_batched_equals_single():
    rng = np.random.default_rng(1)
    q = rng.random((3, 4, 5))
    batch = hand.finger_points(q)
    single = hand.finger_points(q[2, 1])
    np.testing.assert_allclose(batch["tip"][2, 1], single["tip"])
    np.testing.assert_allclose(batch["mid"][2, 1], single["mid"])


def test_hold_points_are_equidistant_on_the_segments():
    tips = np.zeros((5, 3))
    mids = np.zeros((5, 3))
    tips[2] = [0.4, 0, 0]
    mids[2] = [0, 0.8, 0]
    tips[0] = [0, 0, 0]
    h = hand.hold_points(tips, mids)
    np.testing.assert_allclose(h[:3, 0], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(h[3:, 1], [0.2, 0.4, 0.6])


def test_distal_capsule_surface_reaches_tip():
    q = np.array([0.4, 0.6, 0.8, 1.0, 1.2])
    start, end, radius = hand.phalanx_capsules(q)
    tips = hand.finger_points(q)["tip"]
    for i in range(5):
        np.testing.assert_allclose(np.linalg.norm(tips[i] - end[2 * i + 1]), radius[2 * i + 1], atol=1e-12)
        np.testing.assert_allclose(start[2 * i + 1], hand.finger_points(q)["mid"][i], atol=1e-12)


def test_palm_slab_fills_the_palm_box_outline():
    radius, segments = hand.palm_slab(5)
    hx, hy, hz = hand.PALM_HALF_SIZE
    starts, ends = np.array([s for s, _ in segments]), np.array([e for _, e in segments])
    assert radius == hz and len(segments) == 5
    np.testing.assert_allclose(starts[:, 2] + radius, 0.0, atol=1e-12)  # crests on the palm surface
    np.testing.assert_allclose([starts[:, 0].min() - radius, ends[:, 0].max() + radius], [-hx, hx])
    np.testing.assert_allclose([starts[:, 1].min() - radius, starts[:, 1].max() + radius], [-hy, hy])
    spacing = np.diff(starts[:, 1])
    groove = radius - np.sqrt(radius**2 - (spacing / 2) ** 2)
    assert np.all(groove < 0.002), groove  # 1.7 mm between neighbours
