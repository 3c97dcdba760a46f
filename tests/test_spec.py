"""Specs: validation errors with paths, JSON round trips, schema, build functions."""

import json
from pathlib import Path

import pytest

import lsn
from lsn.build import filter_spec, loss_spec, model_spec
from lsn.config.spec import SpecError, json_schema


def test_misspelt_field_names_field_and_path():
    with pytest.raises(SpecError) as info:
        model_spec({"lidar_encoder": {"type": "sparse_conv", "chanels": 16}})
    assert "model.lidar_encoder.chanels: unknown field 'chanels'" in str(info.value)


def test_misspelt_top_level_field():
    with pytest.raises(SpecError, match=r"model.fusoin: unknown field 'fusoin'"):
        model_spec({"fusoin": "late"})


def test_unknown_component_in_spec_names_registry_path_and_nearest():
    with pytest.raises(SpecError) as info:
        model_spec({"lidar_encoder": {"type": "sparse_cnv"}})
    message = str(info.value)
    assert "unknown encoder 'sparse_cnv' at model.lidar_encoder.type" in message
    assert "did you mean 'sparse_conv'?" in message
    assert "registered: " in message and "psm" in message


def test_bad_value_names_field():
    with pytest.raises(SpecError, match=r"model.fusion: Input should be 'late' or 'early'"):
        model_spec({"fusion": "middle"})


def test_default_model_spec_is_the_paper_model():
    spec = lsn.ModelSpec()
    assert spec.image_encoder.type == "psm"
    assert spec.lidar_encoder.type == "sparse_conv"
    assert spec.fusion == "late"
    assert spec.matching.type == "hourglass"
    assert spec.loss.type == "lidarstereonet"
    assert spec.filter.type == "feedback"


@pytest.mark.parametrize("name", lsn.MODEL_PRESETS.names())
def test_model_presets_round_trip_through_json(name):
    spec = model_spec(name)
    again = lsn.ModelSpec.model_validate_json(spec.model_dump_json())
    assert again == spec
    # every parameter survives, not only the base fields
    assert json.loads(again.model_dump_json()) == json.loads(spec.model_dump_json())
    assert len(json.loads(spec.model_dump_json())["image_encoder"]) > 1


@pytest.mark.parametrize("name", lsn.LOSS_PRESETS.names())
def test_loss_presets_round_trip_through_json(name):
    spec = loss_spec(name)
    assert loss_spec(json.loads(spec.model_dump_json())) == spec


@pytest.mark.parametrize("name", lsn.FILTER_PRESETS.names() + lsn.FILTERS.names())
def test_filter_specs_round_trip_through_json(name):
    spec = filter_spec(name)
    assert filter_spec(json.loads(spec.model_dump_json())) == spec


def test_spec_from_json_file(tmp_path):
    path = tmp_path / "model.json"
    spec = lsn.ModelSpec(filter={"type": "feedback", "threshold_px": 2.5})
    path.write_text(spec.model_dump_json())
    assert model_spec(str(path)) == spec
    assert model_spec(path) == spec


def test_corrupt_or_missing_spec_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SpecError, match="is not valid JSON"):
        model_spec(str(bad))
    with pytest.raises(SpecError, match="does not exist"):
        model_spec(str(tmp_path / "missing.json"))


def test_unknown_preset_suggests_nearest():
    with pytest.raises(SpecError) as info:
        model_spec("lidarstereonet-lit")
    assert "unknown model preset 'lidarstereonet-lit'" in str(info.value)
    assert "did you mean 'lidarstereonet-lite'?" in str(info.value)


def test_filter_by_component_name_and_spec_object():
    spec = filter_spec("robust_only")
    assert spec.type == "robust_only"
    assert filter_spec(spec) is spec
    built = lsn.build_filter({"type": "feedback", "threshold_px": 1.5})
    assert built.threshold_px == 1.5


def test_json_schema_lists_registered_components():
    schema = json_schema(lsn.ModelSpec)
    text = json.dumps(schema)
    for name in lsn.ENCODERS.names() + lsn.FILTERS.names():
        assert f'"const": "{name}"' in text
    assert schema["additionalProperties"] is False


@pytest.mark.parametrize("path", sorted((Path(__file__).resolve().parents[1] / "lsn" / "specs")
                                        .glob("*.json")), ids=lambda p: p.stem)
def test_every_shipped_run_spec_validates(path):
    from lsn.training.run_spec import run_spec

    spec = run_spec(path)
    assert spec.train.steps > 0 and spec.model.matching.max_disparity % 16 == 0
