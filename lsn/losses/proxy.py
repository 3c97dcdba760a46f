"""``proxy``: confident disparities of a classical matcher as labels. Not a term of the paper.

Tonioni, Poggi, Mattoccia and Di Stefano, "Unsupervised Adaptation for Deep Stereo" (ICCV
2017): a confidence measure selects the reliable disparities of a classical matcher, which
then supervise the network, with no ground truth. Here the labels are OpenCV SGBM's
(:class:`lsn.data.transforms.ClassicalProxy` adds them to a sample as ``proxy_left`` /
``proxy_right`` with ``proxy_confidence_left`` / ``proxy_confidence_right``), and the term is

    L_proxy = sum_p w(p) |D(p) - D~(p)| / |P|,   P = {p : D~(p) > 0, C(p) >= min_confidence}

the mean absolute error (px) over the confident labelled pixels ``P``, with ``w = 1``, or
``w = C`` (``weighted=True``, the paper's confidence-weighted labels, still divided by
``|P|``). L1 rather than a squared or Charbonnier error: it is the robust error of the
``supervised`` term, its gradient does not grow with the error of a wrong label that got
through, and Charbonnier's epsilon only matters below a thousandth of a pixel.

It is off (None) in the paper's loss; turn it on with ``{"type": "lidarstereonet",
"proxy": {"type": "proxy"}, "mu_proxy": 1.0}``.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field
from torch import Tensor

from lsn.checks import check_disparity_layout, check_floating, check_same_size
from lsn.errors import InputError
from lsn.losses.common import check_mask, masked_mean
from lsn.losses.view import View, ViewLoss
from lsn.config.registries import LOSSES
from lsn.config.spec import Spec


class ProxyLossSpec(Spec):
    """L1 to a classical matcher's disparities where its confidence is high enough."""

    type: Literal["proxy"] = "proxy"
    min_confidence: float = Field(0.5, ge=0, le=1, description="pixels whose label "
                                  "confidence is below this are ignored")
    weighted: bool = Field(False, description="weigh each pixel's error by its confidence "
                           "(Tonioni et al.); False = a plain mean over the confident pixels")


def proxy_loss(disparity: Tensor, proxy: Tensor, confidence: Tensor | None = None, *,
               min_confidence: float = 0.5, weighted: bool = False) -> Tensor:
    """The mean ``|D - D~|`` (px) over the labelled pixels with confidence >= ``min_confidence``.

    Args:
        disparity: ``(B, 1, H, W)`` predicted disparity ``D``, px.
        proxy: ``(B, 1, H, W)`` labels ``D~``, px, 0 = no label.
        confidence: ``(B, 1, H, W)`` floats in [0, 1], the labels' confidence ``C``; None =
            every label counts, with confidence 1.
        min_confidence: the threshold on ``C``.
        weighted: multiply each pixel's error by ``C`` (the normalisation stays the count).

    Returns:
        A scalar; exactly 0, with a zero gradient, when no pixel is selected.
    """
    check_floating(disparity, "disparity")
    check_disparity_layout(proxy, "proxy")
    check_same_size([("disparity", disparity), ("proxy", proxy)])
    if disparity.shape != proxy.shape:
        raise InputError(f"proxy: expected the shape of disparity {tuple(disparity.shape)}, "
                         f"got {tuple(proxy.shape)}")
    proxy = proxy.to(disparity.dtype)
    error = (disparity - proxy).abs()
    selected = proxy > 0
    if confidence is not None:
        check_mask(confidence, "confidence", proxy, "proxy")
        check_floating(confidence, "confidence")
        confidence = confidence.to(disparity.dtype)
        selected = selected & (confidence >= min_confidence)
        if weighted:
            error = error * confidence
    return masked_mean(error, selected)


@LOSSES.register
class ProxyLoss(ViewLoss):
    """Module form of :func:`proxy_loss`; on a view it reads ``view.proxy`` and
    ``view.proxy_confidence`` (0 when the view has no proxy labels)."""

    Spec = ProxyLossSpec

    def __init__(self, min_confidence: float = 0.5, weighted: bool = False):
        super().__init__()
        self.min_confidence = float(min_confidence)
        self.weighted = bool(weighted)

    def forward(self, disparity: Tensor, proxy: Tensor, confidence: Tensor | None = None
                ) -> Tensor:
        return proxy_loss(disparity, proxy, confidence, min_confidence=self.min_confidence,
                          weighted=self.weighted)

    def evaluate(self, view: View) -> tuple[Tensor, dict[str, Tensor]]:
        if view.proxy is None:
            return view.disparity.sum() * 0.0, {}
        return self(view.disparity, view.proxy, view.proxy_confidence), {}

    def extra_repr(self) -> str:
        return f"min_confidence={self.min_confidence:g}, weighted={self.weighted}"
