"""The confidence-aware merge (lsn.merging.confidence_merge)."""

from __future__ import annotations

import numpy as np
import pytest

from lsn.classical.base import ClassicalDisparity
from lsn.merging.base import CLASSICAL, FILL, NETWORK, box_mean, grey_image, matching_cost
from lsn.classical.fill import fill_holes
from lsn.merging.confidence_merge import confidence_merge

from pairs import shifted_pair


def classical(disparity, confidence=None):
    disparity = np.asarray(disparity, np.float32)
    valid = disparity > 0
    if confidence is None:
        confidence = valid.astype(np.float32)
    return ClassicalDisparity(disparity, np.asarray(confidence, np.float32), valid)


def test_classical_where_valid_and_confident_network_elsewhere():
    net = np.full((1, 4), 10.0, np.float32)
    sg = classical([[12, 0, 30, 8]], [[0.9, 0, 0.2, 0.6]])
    merged = confidence_merge(net, sg, min_confidence=0.5)
    assert merged.disparity.tolist() == [[12.0, 10.0, 10.0, 8.0]]
    assert merged.source.tolist() == [[CLASSICAL, NETWORK, NETWORK, CLASSICAL]]
    assert confidence_merge(net, None).disparity.tolist() == net.tolist()


def test_the_images_decide_between_the_two():
    """A textured pair with a true disparity of 6 px: where SGBM says 6 and the network 9,
    SGBM is taken; where SGBM says 9 and the network 6, the network is kept."""
    left, right, truth = shifted_pair(6, height=40, width=80)
    net = np.full(truth.shape, 9.0, np.float32)
    net[:, 40:] = 6.0
    sg = classical(np.where(np.arange(80)[None] < 40, 6.0, 9.0) * np.ones_like(truth))
    merged = confidence_merge(net, sg, left, right)
    inner = (slice(5, -5), slice(12, 35)), (slice(5, -5), slice(45, 75))
    assert (merged.source[inner[0]] == CLASSICAL).all()
    assert (merged.source[inner[1]] == NETWORK).all()
    assert all(np.allclose(merged.disparity[region], 6.0) for region in inner)
    with pytest.raises(ValueError, match="left, right: expected both"):
        confidence_merge(net, sg, left)


def test_matching_cost_is_lowest_at_the_truth():
    left, right, _ = shifted_pair(5, height=30, width=60)
    grey = [x.mean(2).astype(np.float32) for x in (left, right)]
    costs = [matching_cost(*grey, np.full((30, 60), d, np.float32))[5:-5, 15:-5].mean()
             for d in (3.0, 5.0, 7.0)]
    assert costs[1] < 0.2 * min(costs[0], costs[2])
    assert np.isinf(matching_cost(*grey, np.full((30, 60), 20.0, np.float32))[:, :19]).all()


def test_bad_shapes_and_values_name_the_argument():
    net = np.zeros((2, 3), np.float32)
    with pytest.raises(ValueError, match=r"classical.disparity: expected .* \(2, 3\)"):
        confidence_merge(net, classical(np.zeros((3, 3))))
    with pytest.raises(ValueError, match="left: expected an image of size"):
        confidence_merge(net, classical(np.zeros((2, 3))), np.zeros((2, 4)), np.zeros((2, 4)))
    with pytest.raises(ValueError, match="network: expected finite"):
        confidence_merge(np.full((2, 3), np.nan), None)


def test_without_a_lidar_the_holes_take_the_background_fill():
    net = np.full((1, 6), 10.0, np.float32)
    sg = classical([[0, 2, 0, 0, 5, 0]])
    merged = confidence_merge(net, sg, fill_holes=True)
    assert merged.disparity.tolist() == [[2.0, 2.0, 2.0, 2.0, 5.0, 5.0]]
    assert merged.source.tolist() == [[FILL, CLASSICAL, FILL, FILL, CLASSICAL, FILL]]
    # nothing valid to fill from: the network stays
    empty = confidence_merge(net, classical(np.zeros((1, 6))), fill_holes=True)
    assert empty.disparity.tolist() == net.tolist() and (empty.source == NETWORK).all()


def test_an_unsure_network_gives_its_holes_to_the_background_fill():
    """With a Lidar (no fill_holes) the network stands in SGBM's holes where it is sure of
    itself (c_net >= MIN_NETWORK_CONFIDENCE) and the background fill does where it is not."""
    from lsn.merging.confidence_merge import MIN_NETWORK_CONFIDENCE

    net = np.array([[7.0, 7.0, 7.0, 7.0, 7.0]], np.float32)
    sg = classical([[3, 0, 0, 9, 0]])  # background fill: min of the two sides
    sure = np.array([[1.0, MIN_NETWORK_CONFIDENCE, 0.05, 1.0, 0.0]], np.float32)
    merged = confidence_merge(net, sg, network_confidence=sure)
    assert merged.source.tolist() == [[CLASSICAL, NETWORK, FILL, CLASSICAL, FILL]]
    assert merged.disparity.tolist() == [[3.0, 7.0, 3.0, 9.0, 9.0]]
    # without a confidence, every hole keeps the network (the rule before the gate)
    assert confidence_merge(net, sg).source.tolist() == [[CLASSICAL, NETWORK, NETWORK,
                                                          CLASSICAL, NETWORK]]
    with pytest.raises(ValueError, match=r"network_confidence: expected shape \(1, 5\)"):
        confidence_merge(net, sg, network_confidence=np.ones((5, 1)))


def test_where_the_network_is_unsure_a_valid_classical_pixel_wins_even_at_a_higher_cost():
    """The images prefer the network's 6 px (the truth) to SGBM's 9 px everywhere; where the
    network's own confidence is below MIN_NETWORK_CONFIDENCE, SGBM's value is taken anyway."""
    from lsn.merging.confidence_merge import MIN_NETWORK_CONFIDENCE

    left, right, truth = shifted_pair(6, height=40, width=80)
    net = np.full(truth.shape, 6.0, np.float32)
    sg = classical(np.full(truth.shape, 9.0, np.float32))
    sure = np.ones(truth.shape, np.float32)
    sure[:, 40:] = MIN_NETWORK_CONFIDENCE / 2
    merged = confidence_merge(net, sg, left, right, network_confidence=sure)
    inner = (slice(5, -5), slice(12, 35)), (slice(5, -5), slice(45, 75))
    assert (merged.source[inner[0]] == NETWORK).all()
    assert (merged.source[:, 40:] == CLASSICAL).all()
    assert np.allclose(merged.disparity[:, 40:], 9.0)


@pytest.mark.parametrize("size", [3, 5, 7])
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.uint8])
def test_box_mean_is_the_window_mean_with_the_border_mirrored(size, dtype):
    rng = np.random.default_rng(size)
    image = (rng.random((6, 9)) * 200).astype(dtype)[:, 1:]  # a strided view, as callers pass
    half = size // 2
    padded = np.pad(image.astype(np.float64), half, mode="symmetric")  # d c b a | a b c d
    want = np.array([[padded[y:y + size, x:x + size].mean() for x in range(image.shape[1])]
                     for y in range(image.shape[0])])
    got = box_mean(image, size)
    assert got.shape == image.shape
    assert got.dtype == (np.float64 if dtype == np.float64 else np.float32)
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-4)


def test_the_cost_and_fill_a_caller_gives_are_what_the_rule_computes():
    left, right, truth = shifted_pair(6, height=30, width=60)
    rng = np.random.default_rng(0)
    net = (truth + rng.normal(0, 2, truth.shape)).clip(0).astype(np.float32)
    found = np.where(rng.random(truth.shape) < 0.6, truth + rng.normal(0, 1, truth.shape), 0)
    sg = classical(found.clip(0))
    c_net = rng.random(truth.shape).astype(np.float32)  # unsure pixels: holes take the fill
    plain = confidence_merge(net, sg, left, right, network_confidence=c_net)
    grey = [x.mean(2).astype(np.float32) for x in (left, right)]
    given = confidence_merge(net, sg, left, right, network_confidence=c_net,
                             network_cost=matching_cost(*grey, net),
                             background=fill_holes(np.where(sg.valid, sg.disparity, 0.0)))
    assert (plain.source == FILL).any() and (plain.source == CLASSICAL).any()
    np.testing.assert_array_equal(given.source, plain.source)
    np.testing.assert_array_equal(given.disparity, plain.disparity)
    wrong = confidence_merge(net, sg, left, right, network_confidence=c_net,
                             background=np.full(truth.shape, 99.0, np.float32))
    assert (wrong.disparity[plain.source == FILL] == 99.0).all()  # the given fill is used


@pytest.mark.parametrize("dtype, channels", [(np.uint8, 3), (np.uint16, 3), (np.float32, 3),
                                             (np.float64, 3), (np.float64, 4), (np.uint8, 1)])
def test_grey_image_is_the_float32_channels_mean(dtype, channels):
    rng = np.random.default_rng(channels)
    image = (rng.random((5, 7, channels)) * 250).astype(dtype)
    if channels == 1:
        image = image[..., 0]
    want = image.astype(np.float32) if channels == 1 else image.astype(np.float32).mean(axis=2)
    got = grey_image(image, "left", (5, 7))
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want)  # bit for bit: the merge's costs read it
    with pytest.raises(ValueError, match=r"left: expected an image of size \(5, 8\)"):
        grey_image(image, "left", (5, 8))
