"""Registries: listing, lookup, sources, duplicates, unknown names, building."""

from typing import Literal

import pytest

import lsn
from lsn.config.registry import Registry, RegistryError, UnknownComponentError
from lsn.config.spec import Spec


def make_registry() -> Registry:
    registry = Registry("encoder", "lsn.tests.none")

    class SparseSpec(Spec):
        type: Literal["sparse_conv"] = "sparse_conv"
        channels: int = 16

    @registry.register
    class Sparse:
        Spec = SparseSpec

        def __init__(self, channels: int = 16, *, in_channels: int = 1):
            self.channels, self.in_channels = channels, in_channels

    class DenseSpec(Spec):
        type: Literal["dense_resnet"] = "dense_resnet"

    @registry.register
    class Dense:
        Spec = DenseSpec

    return registry


def test_listing_and_lookup():
    registry = make_registry()
    assert registry.names() == ["dense_resnet", "sparse_conv"]
    assert "sparse_conv" in registry and "psm" not in registry
    entry = registry.get("sparse_conv")
    assert entry.component.__name__ == "Sparse" and entry.spec.__name__ == "SparseSpec"
    assert entry.origin == "built-in"


def test_where_names_file_and_line():
    where = lsn.FILTERS.where("feedback")
    assert "lsn.filters.feedback:FeedbackFilter" in where
    assert "feedback.py:" in where and where.rstrip(")").rsplit(":", 1)[1].isdigit()


def test_build_passes_spec_fields_and_context():
    registry = make_registry()
    built = registry.build({"type": "sparse_conv", "channels": 8}, in_channels=2)
    assert (built.channels, built.in_channels) == (8, 2)
    assert registry.build("sparse_conv").channels == 16


def test_duplicate_registration_names_both_owners():
    registry = make_registry()

    class Again:
        Spec = registry.get("sparse_conv").spec

    with pytest.raises(RegistryError) as info:
        registry.register(Again)
    message = str(info.value)
    assert "'sparse_conv' is registered twice" in message
    assert "Sparse" in message and "Again" in message


def test_component_without_spec_is_refused():
    registry = make_registry()

    class NoSpec:
        pass

    with pytest.raises(RegistryError, match="needs a class attribute 'Spec'"):
        registry.register(NoSpec)


def test_unknown_name_suggests_nearest_and_lists_registered():
    registry = make_registry()
    with pytest.raises(UnknownComponentError) as info:
        registry.get("sparse_cnv")
    assert str(info.value) == (
        "unknown encoder 'sparse_cnv'; did you mean 'sparse_conv'? "
        "registered: dense_resnet, sparse_conv"
    )


def test_unknown_name_without_near_match_gives_no_suggestion():
    with pytest.raises(UnknownComponentError) as info:
        make_registry().get("zzzz")
    assert "did you mean" not in str(info.value)
    assert "registered: dense_resnet, sparse_conv" in str(info.value)


def test_every_builtin_registry_has_real_components():
    for registry in (lsn.ENCODERS, lsn.MATCHING, lsn.LOSSES, lsn.FILTERS):
        assert registry.names(), registry.kind
        for name in registry.names():
            entry = registry.get(name)
            assert entry.spec().type == name
