"""Learned depth-completion baselines: a sparse disparity (and an image) -> dense disparity.

The comparison rows of the paper's Synthia table and noise figure (Table 5, Fig. 5), each a
registered component of :data:`lsn.config.registries.COMPLETION` with its pydantic spec:

- ``sinet``: :class:`~lsn.completion.sinet.SINet`, the sparsity-invariant CNN of Uhrig et
  al. (3DV 2017) on the Lidar alone;
- ``s2d``: :class:`~lsn.completion.s2d.S2D`, the RGB + sparse-depth encoder-decoder of Ma &
  Karaman (ICRA 2018).

Every one maps ``forward(image (B, 3, H, W) in [0, 1], lidar (B, 1, H, W) px, 0 = no point,
mask=None) -> (B, 1, H, W)`` disparity, px. Both are supervised methods: they learn from
ground truth (:func:`lsn.training.completion.train_completion` trains them on the synthetic
scenes'), unlike lsn. Importing this package registers them; :func:`create_completion`
builds one, with the shipped weights if asked (``lsn/weights/s2d.safetensors``,
``sinet.safetensors``: fitted by ``pretraining/completion/train.py`` on the synthetic scenes'
ground truth and real KITTI raw frames' own scans, no KITTI ground truth; the JSON beside each
says what)::

    net = lsn.completion.create_completion("sinet", pretrained=True)
    net = lsn.config.registries.COMPLETION.build("sinet")              # random weights
"""

from lsn.completion import s2d, sinet  # noqa: F401
from lsn.completion.base import completion_inputs
from lsn.completion.pretrained import create_completion
from lsn.completion.s2d import S2D, S2DSpec
from lsn.completion.sinet import SINet, SINetSpec

__all__ = ["S2D", "S2DSpec", "SINet", "SINetSpec", "completion_inputs", "create_completion"]
