"""Typed configs: shipped defaults, unknown keys, wrong types."""

from __future__ import annotations

from pathlib import Path

import pytest
from armcap.configs import (
    STAGES,
    ArmcapConfig,
    ArmcapError,
    BoardConfig,
    ConfigError,
    SyntheticConfig,
    config_from_mapping,
    default_toml_path,
    load_config,
    read_toml,
    write_config,
)


@pytest.mark.parametrize("stage", STAGES)
def test_shipped_toml_equals_the_code_defaults(stage: str) -> None:
    path = default_toml_path(stage)
    assert path.exists(), f"{path} missing: run tests/regenerate_configs.py"
    loaded = load_config(path)
    assert getattr(loaded, stage) == getattr(ArmcapConfig(), stage), (
        f"{path.name} disagrees with the code defaults: run tests/regenerate_configs.py"
    )


def test_no_file_gives_the_defaults() -> None:
    assert load_config(None) == ArmcapConfig()


def test_partial_file_overrides_only_what_it_names(tmp_path: Path) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("[synthetic]\nseed = 7\n[synthetic.kinect]\nrate_hz = 15\n")
    cfg = load_config(path)
    assert cfg.synthetic.seed == 7
    assert cfg.synthetic.kinect.rate_hz == 15.0 and isinstance(cfg.synthetic.kinect.rate_hz, float)
    assert cfg.synthetic.leap == ArmcapConfig().synthetic.leap
    assert cfg.processing == ArmcapConfig().processing


def test_unknown_key_names_key_and_file(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[synthetic]\nsede = 7\n")
    with pytest.raises(ConfigError, match=r"bad\.toml.*unknown key 'synthetic\.sede'") as info:
        load_config(path)
    assert info.value.key == "synthetic.sede" and info.value.path == str(path)
    assert "did you mean 'seed'?" in str(info.value)


def test_unknown_table(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[procesing]\narm = 'left'\n")
    with pytest.raises(ConfigError, match="unknown key 'procesing' .did you mean 'processing'"):
        load_config(path)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[synthetic]\nseed = 'seven'\n", r"'synthetic\.seed': expected int, got str"),
        ("[synthetic]\nduration_s = true\n", r"'synthetic\.duration_s': expected float, got bool"),
        (
            "[synthetic]\nreach_duration_s = [1.0]\n",
            r"'synthetic\.reach_duration_s': expected 2 values",
        ),
        ("[synthetic.kinect]\nrate_hz = 'fast'\n", r"'synthetic\.kinect\.rate_hz': expected float"),
        (
            "[processing]\narm = 'middle'\n",
            r"'processing\.arm': expected one of \['right', 'left'\], got 'middle'",
        ),
    ],
)
def test_wrong_type_names_key_file_and_expected_type(tmp_path: Path, text: str, match: str) -> None:
    path = tmp_path / "typed.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"typed\.toml: .*" + match):
        load_config(path)


def test_invalid_value_is_a_config_error_naming_the_table(tmp_path: Path) -> None:
    path = tmp_path / "range.toml"
    path.write_text("[synthetic.board]\ncols = 8\nrows = 6\n")
    with pytest.raises(ConfigError, match=r"range\.toml: \[synthetic\.board\].*180-degree"):
        load_config(path)
    path.write_text("[datasets]\nsegment_start_speed_m_s = -1.0\n")
    with pytest.raises(ConfigError, match=r"\[datasets\]: segment_start_speed_m_s: expected >= 0"):
        load_config(path)


def test_not_toml_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "broken.toml"
    path.write_text("[synthetic\nseed = 1\n")
    with pytest.raises(ConfigError, match="broken.toml: not valid TOML"):
        load_config(path)
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "absent.toml")


def test_errors_belong_to_the_tree_and_refine_builtins() -> None:
    assert issubclass(ConfigError, ArmcapError) and issubclass(ConfigError, ValueError)


def test_configs_are_frozen() -> None:
    cfg = SyntheticConfig()
    with pytest.raises(AttributeError):
        cfg.seed = 3  # type: ignore[misc]


@pytest.mark.parametrize(
    ("stage", "field", "value"),
    [
        ("processing", "body_frame", "trunk"),
        ("ioc", "model", "abb"),
        ("datasets", "export_trc_units", "cm"),
        ("datasets", "segment_path_prior", "curvature"),
    ],
)
def test_a_choice_made_in_python_is_checked_as_in_a_file(
    stage: str, field: str, value: str
) -> None:
    cls = type(getattr(ArmcapConfig(), stage))
    with pytest.raises(ValueError, match=rf"{field}: expected one of \["):
        cls(**{field: value})


def test_symmetric_board_is_refused_with_the_reason() -> None:
    with pytest.raises(ValueError, match="180-degree turn"):
        BoardConfig(cols=9, rows=7)


def test_write_then_load_round_trips(tmp_path: Path) -> None:
    cfg = config_from_mapping(ArmcapConfig, {"synthetic": {"seed": 4, "duration_s": 12.5}})
    path = tmp_path / "out.toml"
    write_config(cfg, path)
    assert load_config(path) == cfg
    assert read_toml(path)["synthetic"]["seed"] == 4


def test_jsonable_has_no_nan_at_any_depth() -> None:
    import json
    import math
    from types import MappingProxyType

    import numpy as np
    from armcap.configs import jsonable

    value = {
        "a": float("nan"),
        "b": (1.0, float("inf"), {"c": np.float64("nan"), "d": [np.int64(3), 2.5]}),
        "e": MappingProxyType({"f": -math.inf}),
        "g": "text",
    }
    got = jsonable(value)
    assert got == {
        "a": None,
        "b": [1.0, None, {"c": None, "d": [3, 2.5]}],
        "e": {"f": None},
        "g": "text",
    }
    json.dumps(got, allow_nan=False)  # strict JSON
