"""lsn.ablation's common start: rows of another fusion strategy start from the shipped
network's weights, channel for channel."""

from __future__ import annotations

import torch

from lsn.ablation.scales import Row, Scale, _fit_inputs, row_spec, start_weights
from lsn.pretrained import SHIPPED, read_weights


def test_fit_inputs_copies_the_shared_groups_and_zeros_the_new_ones():
    weight = torch.arange(2 * 6, dtype=torch.float32).reshape(2, 6)
    have = [("a", 2), ("b", 3), ("c", 1)]
    out = _fit_inputs(weight, have, [("a", 2), ("c", 1), ("d", 2)])
    assert torch.equal(out, torch.cat([weight[:, 0:2], weight[:, 5:6], torch.zeros(2, 2)], 1))


def test_rows_of_other_fusion_strategies_start_from_the_shipped_weights():
    scale = Scale("cpu", "lidarstereonet-lite", {}, {"steps": 1}, SHIPPED["lidarstereonet-lite"],
                  lambda net, row: {}, "", "")
    shipped = read_weights(scale.init).state_dict
    volume, first = "matching.dres0.0.0.weight", "image_encoder.firstconv.0.0.weight"
    stereo = {"lidar_encoder": {"type": "none"}, "matching": {"guidance": "none"}}
    for changes in (stereo, {**stereo, "fusion": "early"}):
        state = start_weights(row_spec(Row("row", changes), scale), scale)
        # the shipped volume: left image 16, left Lidar 8, right image 16, right Lidar 8, hint
        expected = torch.cat([shipped[volume][:, 0:16], shipped[volume][:, 24:40]], 1)
        assert torch.equal(state[volume], expected)
        assert torch.equal(state[first][:, :3], shipped[first])
        assert changes.get("fusion") != "early" or not state[first][:, 3:].any()
        same = [k for k in state if k in shipped and k not in (volume, first)]
        assert same and all(torch.equal(state[k], shipped[k]) for k in same)
