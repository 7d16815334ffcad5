"""controllers/tsid.toml <-> TsidConfig."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

from wbc_dmp.control import (
    DEFAULT_TSID_TOML,
    OrientationConfig,
    PostureConfig,
    SolverConfig,
    TaskWeights,
    TsidConfig,
    load_tsid_config,
)

SHIPPED = Path(__file__).resolve().parents[1] / "controllers" / "tsid.toml"


def test_shipped_file_equals_code_defaults():
    assert SHIPPED.exists()
    assert DEFAULT_TSID_TOML == SHIPPED
    assert load_tsid_config(SHIPPED) == TsidConfig()


def test_every_field_is_in_the_shipped_file():
    """A default added in code but not in the file would make the file incomplete."""
    import dataclasses
    import tomllib
    import typing

    data = tomllib.loads(SHIPPED.read_text())
    hints = typing.get_type_hints(TsidConfig)
    for f in dataclasses.fields(TsidConfig):
        assert f.name in data, f"{f.name} missing from tsid.toml"
        t = hints[f.name]
        if dataclasses.is_dataclass(t):
            for g in dataclasses.fields(t):
                assert g.name in data[f.name], f"[{f.name}] {g.name} missing from tsid.toml"


def test_unknown_key_is_an_error(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(SHIPPED.read_text().replace("[pid]", "[pid]\nkpp = 1.0"))
    with pytest.raises(ValueError, match="kpp"):
        load_tsid_config(p)
    p.write_text(SHIPPED.read_text() + "\n[extra]\na = 1\n")
    with pytest.raises(ValueError, match="extra"):
        load_tsid_config(p)


def test_bad_value_in_file_names_file_and_key(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(SHIPPED.read_text().replace("posture = 1e-3", "posture = 0.0"))
    with pytest.raises(ValueError, match=r"TaskWeights\.posture") as ei:
        load_tsid_config(p)
    assert str(p) in str(ei.value)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: TsidConfig(dt=0.0), "TsidConfig.dt"),
        (lambda: TsidConfig(dt=1.0), "TsidConfig.dt"),
        (lambda: TaskWeights(position=0.0), "TaskWeights.position"),
        (lambda: TaskWeights(orientation=-1.0), "TaskWeights.orientation"),
        (lambda: TaskWeights(posture=0.0), "TaskWeights.posture"),
        (lambda: PostureConfig(kp=-1.0), "PostureConfig.kp"),
        (lambda: OrientationConfig(kd=float("inf")), "OrientationConfig.kd"),
        (lambda: SolverConfig(eps_abs=0.0), "SolverConfig.eps_abs"),
        (lambda: SolverConfig(max_iter=0), "SolverConfig.max_iter"),
        (lambda: SolverConfig(max_iter=True), "SolverConfig.max_iter"),
        (lambda: replace(TsidConfig(), pid="fast"), "TsidConfig.pid"),
    ],
)
def test_bad_values_raise_naming_the_argument(make, name):
    with pytest.raises(ValueError, match=name.replace(".", r"\.")):
        make()
