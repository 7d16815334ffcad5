"""models/ur5.toml <-> RobotConfig, and load_ur5."""

from __future__ import annotations

import dataclasses
import tomllib
import typing
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from wbc_dmp.robot import (
    DEFAULT_ROBOT_TOML,
    BrakingConfig,
    LimitMargins,
    PlantConfig,
    RobotConfig,
    load_robot_config,
    load_ur5,
)

SHIPPED = Path(__file__).resolve().parents[1] / "models" / "ur5.toml"


def test_shipped_file_equals_code_defaults():
    assert SHIPPED.exists() and DEFAULT_ROBOT_TOML == SHIPPED
    assert load_robot_config(SHIPPED) == RobotConfig()


def test_every_field_is_in_the_shipped_file():
    data = tomllib.loads(SHIPPED.read_text())
    hints = typing.get_type_hints(RobotConfig)
    for f in dataclasses.fields(RobotConfig):
        assert f.name in data, f"{f.name} missing from ur5.toml"
        if dataclasses.is_dataclass(hints[f.name]):
            for g in dataclasses.fields(hints[f.name]):
                assert g.name in data[f.name], f"[{f.name}] {g.name} missing from ur5.toml"


def test_unknown_key_is_an_error(tmp_path):
    p = tmp_path / "r.toml"
    p.write_text(SHIPPED.read_text().replace("[margins]", "[margins]\nacceleration = 0.1"))
    with pytest.raises(ValueError, match="acceleration"):
        load_robot_config(p)
    p.write_text("tool = 'tool0'\n")
    with pytest.raises(ValueError, match="tool"):
        load_robot_config(p)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: LimitMargins(position=0.5), "LimitMargins.position"),
        (lambda: LimitMargins(velocity=-0.1), "LimitMargins.velocity"),
        (lambda: LimitMargins(effort=1.0), "LimitMargins.effort"),
        (lambda: LimitMargins(effort="0.1"), "LimitMargins.effort"),
        (lambda: BrakingConfig(safety=0.0), "BrakingConfig.safety"),
        (lambda: BrakingConfig(n_samples=5), "BrakingConfig.n_samples"),
        (lambda: PlantConfig(dt=0.0), "PlantConfig.dt"),
        (lambda: PlantConfig(dt=0.1), "PlantConfig.dt"),
        (lambda: PlantConfig(integrator="euler"), "PlantConfig.integrator"),
        (lambda: PlantConfig(viscous=(1.0,) * 5), "PlantConfig.viscous"),
        (lambda: PlantConfig(coulomb=(-1.0,) * 6), r"PlantConfig.coulomb\[0\]"),
        (lambda: RobotConfig(q0=(0.0,) * 7), "RobotConfig.q0"),
        (lambda: RobotConfig(tool_frame=""), "RobotConfig.tool_frame"),
    ],
)
def test_bad_values_raise_naming_the_argument(make, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.") if "\\" not in name else name):
        make()


def test_load_ur5_bad_arguments():
    with pytest.raises(ValueError, match="LimitMargins.position"):
        load_ur5(margins={"position": 0.7})
    with pytest.raises(ValueError, match="unknown"):
        load_ur5(margins={"jerk": 0.1})
    with pytest.raises(ValueError, match="tool_frame"):
        load_ur5(config=RobotConfig(tool_frame="gripper"))
    with pytest.raises(ValueError, match="brake_accel"):
        load_ur5(brake_accel=-1.0)
    with pytest.raises(ValueError, match="q0"):
        load_ur5(config=RobotConfig(q0=(0.0, 0.0, 3.1, 0.0, 0.0, 0.0)))  # elbow inside the margin
    with pytest.raises(ValueError, match="config"):
        load_ur5(config=42)


def test_ur5_limits_come_from_the_model():
    r = load_ur5()
    H = r.hard_limits
    np.testing.assert_allclose(H.tau_max, [150, 150, 150, 28, 28, 28])
    np.testing.assert_allclose(H.v_max, [3.15, 3.15, 3.15, 3.2, 3.2, 3.2])
    np.testing.assert_allclose(H.q_max, [2 * np.pi] * 2 + [np.pi] + [2 * np.pi] * 3)
    np.testing.assert_allclose(H.q_min, -H.q_max)
    assert r.tool_frame == "tool0" and r.model.frames[r.tool_frame_id].name == "tool0"
    # margins applied as documented
    m = r.config.margins
    np.testing.assert_allclose(r.limits.tau_max, (1 - m.effort) * H.tau_max)
    np.testing.assert_allclose(r.limits.v_max, (1 - m.velocity) * H.v_max)
    np.testing.assert_allclose(r.limits.q_max, H.q_max - m.position * (H.q_max - H.q_min))
    assert np.all(r.brake_accel > 0)
    with pytest.raises(ValueError):
        r.q0[0] = 1.0  # read-only
    r2 = load_ur5(margins=LimitMargins(effort=0.3))
    np.testing.assert_allclose(r2.limits.tau_max, 0.7 * H.tau_max)
    assert np.all(r2.brake_accel < r.brake_accel), "less torque, less braking"
    assert r2.model is not r.model


def test_home_pose_is_well_inside_the_workspace():
    r = load_ur5()
    x = r.tool_position(r.q0)
    assert 0.4 < np.hypot(x[0], x[1]) < 0.75 and 0.1 < x[2] < 0.5
    data = r.create_data()
    pin.computeJointJacobians(r.model, data, r.q0)
    pin.updateFramePlacements(r.model, data)
    J = pin.getFrameJacobian(r.model, data, r.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
    assert np.linalg.svd(J, compute_uv=False).min() > 0.15, "home pose too close to a singularity"
    assert np.linalg.svd(J[:3], compute_uv=False).min() > 0.2
    # well inside the margined joint limits
    L = r.limits
    assert np.all(np.minimum(r.q0 - L.q_min, L.q_max - r.q0) > 1.0)
