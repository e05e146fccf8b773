"""fcg.env.contacts replays MJX's two contact culls on an uncapped state: checked against MJX's own
capped collision on a scene where the bounding-sphere cull drops a touching capsule."""

import jax
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from fcg.env.cli import parse_caps
from fcg.env.contacts import cap_losses, slot_groups
from fcg.errors import FcgError

# A long bar-shaped hull at z = 0.5 and three horizontal capsules (radius 1 cm) above it: A touches
# its far end (3 mm deep), C touches it 15 cm from the centre (2 mm deep) and B floats 5 mm above
# the centre. B has by far the smallest bounding-sphere gap to the bar, A the largest.
BAR = " ".join(f"{x} {y} {z}" for x in (-0.2, 0.2) for y in (-0.025, 0.025) for z in (-0.025, 0.025))
TOP = 0.5 + 0.025 + 0.01


def _capsule(name: str, x: float, z: float) -> str:
    return (f'<body name="{name}" pos="{x} 0 {z}"><freejoint/><geom name="{name}" type="capsule" size="0.01"'
            f' fromto="0 -0.02 0 0 0.02 0" contype="2" conaffinity="0"/></body>')  # fmt: skip


def _model(max_geom_pairs: int, max_contact_points: int) -> mujoco.MjModel:
    numerics = "".join(
        f'<numeric name="{n}" data="{v}"/>'
        for n, v in (("max_geom_pairs", max_geom_pairs), ("max_contact_points", max_contact_points))
        if v > -1
    )
    return mujoco.MjModel.from_xml_string(f"""
    <mujoco><custom>{numerics}</custom>
      <asset><mesh name="bar" vertex="{BAR}"/></asset>
      <worldbody>
        <body name="bar" pos="0 0 0.5"><freejoint/><geom name="bar" type="mesh" mesh="bar" contype="1" conaffinity="2"/></body>
        {_capsule("a", 0.19, TOP - 0.003)}{_capsule("b", 0.0, TOP + 0.005)}{_capsule("c", -0.15, TOP - 0.002)}
      </worldbody>
    </mujoco>""")


def _forward(m: mujoco.MjModel):
    d = jax.jit(mjx.forward)(mjx.put_model(m), mjx.make_data(m))
    c = d._impl.contact
    return np.asarray(c.geom), np.asarray(c.dist), np.asarray(c.includemargin), np.asarray(d.geom_xpos)


def _active_pairs(geom, dist, margin) -> list[tuple[int, int]]:
    return sorted(map(tuple, geom[dist < margin].tolist()))


@pytest.mark.parametrize("caps", [(1, -1), (2, -1), (-1, 1), (2, 3), (3, 6)])
def test_replayed_culls_drop_what_mjx_drops(caps):
    m = _model(-1, -1)
    geom, dist, margin, xpos = _forward(m)
    groups = slot_groups(m, geom)
    loss = cap_losses(groups, dist, margin, xpos, np.asarray(m.geom_rbound), *caps)
    capped = _active_pairs(*_forward(_model(*caps))[:3])
    assert loss["active"] == len(_active_pairs(geom, dist, margin)) == 4  # A and C, 2 points each
    assert len(capped) == loss["active"] - loss["dropped_by_pairs"] - loss["dropped_by_points"]
    if caps == (1, -1):  # the bounding-sphere cull keeps the floating B, drops both touching capsules
        assert loss == {"active": 4, "dropped_by_pairs": 4, "dropped_by_points": 0} and capped == []
    if caps == (2, -1):  # B and C kept: A's touching contacts go
        names = {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) for pair in capped for g in pair}
        assert loss["dropped_by_pairs"] == 2 and names == {"bar", "c"}
    if caps == (-1, 1):  # only the deepest point survives the point cull
        assert loss["dropped_by_points"] == 3


def test_caps_option_parses_and_names_bad_items():
    assert parse_caps("12/48, -1/32") == [(12, 48), (-1, 32)]
    with pytest.raises(FcgError, match="'12x48' is not PAIRS/POINTS"):
        parse_caps("12/48,12x48")
    with pytest.raises(FcgError, match="-1 \\(none\\) or >= 0"):
        parse_caps("-2/48")
