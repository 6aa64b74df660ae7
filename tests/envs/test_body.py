"""Table 1 and the stature rules, read back from the compiled MuJoCo model."""

import mujoco
import numpy as np
import pytest

from research.envs.body import (
    BMI_KG_PER_M2,
    DEVICE_SEGMENTS,
    MAX_HEIGHT_M,
    MIN_HEIGHT_M,
    TABLE_1,
    HeightOutOfRangeError,
    body_spec,
    paper_size_to_model,
    paper_to_model,
)
from research.envs.mjcf import load_model

HEIGHTS = (1.3, 1.4, 1.6, 1.8, 2.0, 2.2, 2.3)
SEGMENT_BODIES = {"torso": "torso", "backpack": "backpack"} | {
    s: f"{side}_{s}" for s in ("thigh", "shank", "foot", "exo_thigh", "exo_shank") for side in ("left",)
}


def _readback(model, segment, side="left"):
    body = SEGMENT_BODIES[segment].replace("left", side)
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
    gid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, body)
    return float(model.body_mass[bid]), 2 * model.geom_size[gid], bid


@pytest.mark.parametrize("side", ["left", "right"])
def test_table_1_reproduced_at_1_8_m(side):
    model = load_model(1.8)
    for segment, (mass, size_paper, _) in TABLE_1.items():
        m, size, _ = _readback(model, segment, side)
        assert m == pytest.approx(mass, abs=1e-12), segment
        np.testing.assert_allclose(size, paper_size_to_model(size_paper), atol=1e-12, err_msg=segment)


def test_table_1_offsets_at_1_8_m():
    model = load_model(1.8)
    # backpack: paper (0, -0.1, 0) = 0.1 m behind the torso centre.
    np.testing.assert_allclose(model.body("backpack").pos, paper_to_model(TABLE_1["backpack"][2]), atol=1e-12)
    np.testing.assert_allclose(model.body("backpack").pos, (-0.1, 0, 0), atol=1e-12)
    # exoskeleton links: 0.05 m in front of the segment centre they are strapped to.
    for exo, seg in (("exo_thigh", "thigh"), ("exo_shank", "shank")):
        exo_pos = model.body(f"left_{exo}").pos + model.geom(f"left_{exo}").pos
        seg_pos = model.geom(f"left_{seg}").pos
        np.testing.assert_allclose(exo_pos - seg_pos, (0.05, 0, 0), atol=1e-12)


def test_human_mass_is_table_1_at_1_8_m():
    spec = body_spec(1.8)
    assert spec.human_mass_kg == pytest.approx(77.825, abs=1e-9)
    assert spec.device_mass_kg == pytest.approx(13.0, abs=1e-12)
    assert BMI_KG_PER_M2 == pytest.approx(24.02, abs=0.01)


@pytest.mark.parametrize("height", HEIGHTS)
def test_statures_scale_lengths_masses_and_keep_the_device(height):
    model, nominal = load_model(height), load_model(1.8)
    scale = height / 1.8
    human = 0.0
    for segment in TABLE_1:
        m, size, _ = _readback(model, segment)
        m0, size0, _ = _readback(nominal, segment)
        np.testing.assert_allclose(size, scale * size0, rtol=1e-12, err_msg=segment)
        if segment in DEVICE_SEGMENTS:
            assert m == pytest.approx(m0, rel=1e-12), segment
        else:
            assert m == pytest.approx(m0 * (height / 1.8) ** 2, rel=1e-12), segment
            human += m * (1 if segment == "torso" else 2)
    assert human == pytest.approx(BMI_KG_PER_M2 * height**2, rel=1e-12)
    # Joint positions scale too: the knee sits one thigh length below the hip.
    assert model.body("left_shank").pos[2] == pytest.approx(-0.441 * scale, rel=1e-12)


@pytest.mark.parametrize("bad", [MIN_HEIGHT_M - 0.01, MAX_HEIGHT_M + 0.01, float("nan"), -1.8])
def test_out_of_range_stature_is_a_clear_error(bad):
    with pytest.raises(HeightOutOfRangeError, match=r"supported range \[1\.3, 2\.3\]"):
        body_spec(bad)
