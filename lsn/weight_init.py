"""Weight initialisation shared by the encoders and the matching heads."""

from __future__ import annotations

import math

from torch import nn


def init_psmnet_(module: nn.Module) -> nn.Module:
    """PSMNet's initialisation, in place: convolutions ~ N(0, 2 / (k^d * C_out)), batch norm
    weight 1 and bias 0. Transposed convolutions keep PyTorch's default, as in PSMNet."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.Conv3d)):
            n = math.prod(m.kernel_size) * m.out_channels
            nn.init.normal_(m.weight, 0.0, math.sqrt(2.0 / n))
        elif isinstance(m, (nn.BatchNorm2d, nn.BatchNorm3d)):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)
    return module
