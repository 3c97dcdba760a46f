"""The confidence-aware merge (lsn.merging.confidence_merge)."""

from __future__ import annotations

import numpy as np
import pytest

from lsn.classical.base import ClassicalDisparity
from lsn.merging.base import CLASSICAL, FILL, NETWORK, matching_cost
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
