"""Image warping loss ``L_w = L_i + lambda_1 L_c + lambda_2 L_g`` (the paper's Eq. 3)."""

from __future__ import annotations

from typing import Any, Literal

import torch
from pydantic import Field, model_validator
from torch import Tensor, nn

from lsn.errors import InputError
from lsn.losses.census import CensusLossSpec
from lsn.losses.common import check_image_pair
from lsn.losses.gradient import GradientLossSpec
from lsn.losses.photometric import PhotometricLossSpec
from lsn.losses.view import ImageLoss, View, build_term
from lsn.config.registries import LOSSES
from lsn.config.spec import Component, Spec, default, validate

PARTS = ("photometric", "census", "gradient")
"""The warping loss's terms, in the order of Eq. 3."""


class WarpingLossSpec(Spec):
    """Warping loss ``L_w`` (Eq. 3): photometric + lambda_1 census + lambda_2 gradient.

    Each part is an image term (``lsn.losses.ImageLoss``) of the loss registry, or None (off).
    """

    type: Literal["warping"] = "warping"
    photometric: Component(LOSSES) | None = default(LOSSES, "photometric")
    census: Component(LOSSES) | None = default(LOSSES, "census")
    gradient: Component(LOSSES) | None = default(LOSSES, "gradient")
    lambda_1: float = Field(0.1, ge=0, description="weight of the census loss L_c")
    lambda_2: float = Field(1.0, ge=0, description="weight of the gradient loss L_g")

    @model_validator(mode="after")
    def _some_part(self) -> "WarpingLossSpec":
        if all(getattr(self, name) is None for name in PARTS):
            raise InputError("every part (photometric, census, gradient) is off; "
                             "turn the warping loss off instead (warping=None)")
        return self


@LOSSES.register
class WarpingLoss(ImageLoss):
    """``L_w = L_i + lambda_1 L_c + lambda_2 L_g`` from its three parts, each optional.

    ``forward(image, warped, mask=None)`` gives ``L_w``; :meth:`parts` the unweighted parts.

    Example:
        >>> loss = WarpingLoss(census={"type": "census", "stride": 2})
        >>> image = torch.rand(1, 3, 16, 32)
        >>> sorted(loss.parts(image, image))
        ['census', 'gradient', 'photometric']
    """

    Spec = WarpingLossSpec

    def __init__(self, photometric: Any = PhotometricLossSpec(), census: Any = CensusLossSpec(),
                 gradient: Any = GradientLossSpec(), lambda_1: float = 0.1,
                 lambda_2: float = 1.0):
        super().__init__()
        spec = validate(WarpingLossSpec, {"photometric": photometric, "census": census,
                                          "gradient": gradient, "lambda_1": lambda_1,
                                          "lambda_2": lambda_2}, "warping")
        self.weights = {"photometric": 1.0, "census": lambda_1, "gradient": lambda_2}
        self.terms = nn.ModuleDict({
            name: term for name in PARTS
            if (term := build_term(getattr(spec, name), f"warping.{name}", ImageLoss)) is not None
        })

    def combine(self, parts: dict[str, Tensor]) -> Tensor:
        """``L_w`` from the unweighted parts."""
        return torch.stack([self.weights[name] * parts[name] for name in self.terms]).sum()

    def parts(self, image: Tensor, warped: Tensor, mask: Tensor | None = None
              ) -> dict[str, Tensor]:
        """The unweighted parts that are on, by name (``"photometric"``, ``"census"``, ...)."""
        check_image_pair(image, warped, mask)
        return {name: term(image, warped, mask) for name, term in self.terms.items()}

    def forward(self, image: Tensor, warped: Tensor, mask: Tensor | None = None) -> Tensor:
        return self.combine(self.parts(image, warped, mask))

    def evaluate(self, view: View) -> tuple[Tensor, dict[str, Tensor]]:
        parts: dict[str, Tensor] = {}
        for name, term in self.terms.items():
            value, sub = term.evaluate(view)
            parts[name] = value
            parts.update(sub)
        return self.combine(parts), parts
