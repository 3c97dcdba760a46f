"""Export of the inference path for deployment: an ONNX or TorchScript file at a fixed size.

    report = lsn.export.export_model(net, "lite.onnx", format="onnx", size=(256, 512))
    report = lsn.export.export_model(net, "lite.pt", format="torchscript", size="256x512")

What is exported is :class:`InferenceGraph`: the network in eval mode with the Lidar
inputs,

    (left, right, lidar_left, lidar_right) -> disparity

with ``left``, ``right`` images ``(1, 3, H, W)`` float32 in [0, 1], ``lidar_left``,
``lidar_right`` Lidar disparity maps ``(1, 1, H, W)`` float32 in px of the image (0 = no
point; zeros everywhere for pure stereo) and ``disparity`` the left view's dense disparity
``(1, 1, H, W)`` float32 in px, in [0, D - 1]. A right map is an input: where only the left
one is known, :func:`lsn.pipeline.inference.right_lidar_from_left` makes it before calling the
exported file.

Fixed at export, so chosen there:

- the size ``H x W`` and the batch (1): the padding to multiples of 16 and every pooling
  window are computed from the shapes while tracing; another size needs another export;
- the disparity range D (``max_disparity``, default the network's own): the volume has
  D/4 planes. ``lsn.predict`` and ``lsn.fuse`` choose the range from the data
  (:func:`lsn.pipeline.disparity_range.choose_range`); an exported file cannot, so pick one that
  covers the scenes (a multiple of 16).

What of :func:`lsn.fuse` is not in the file, and why:

- SGBM (:mod:`lsn.classical`) and the merge with it (:mod:`lsn.merging.confidence_merge`): SGBM is
  OpenCV's, not torch. Without a Lidar, ``lsn.fuse`` also feeds SGBM's disparities to the
  network as its hints: compute them outside and pass them as ``lidar_left``/``lidar_right``;
- the data-dependent choice of the range (above), and the resizing of ``scale`` /
  ``predict_scale`` (resize outside, to the exported size);
- adaptation (``adapt_steps``): it is training (losses, gradients, an optimiser);
- the test-time Verify cleaning of the Lidar is in the file only when asked for
  (``clean_lidar=True``): a first pass of the network over both views, the model's Lidar
  filter (``feedback`` or ``robust_only``, as tensor comparisons), then the final pass:
  more than twice the cost.

Right after writing, the file is loaded and run on random inputs against eager PyTorch
(onnxruntime for ONNX where it is installed, ``torch.jit.load`` for TorchScript); the
largest absolute difference, px, is in the :class:`ExportReport`.

ONNX goes through ``torch.onnx.export(..., dynamo=True)``, which needs the ``onnx`` and
``onnxscript`` packages (:data:`INSTALL_ONNX`; the legacy exporter cannot take the
shape-dependent pooling of the image encoder). TorchScript is ``torch.jit.trace``: the
trace records the devices of the tensors it creates, so export on the device the file will
run on; it loads without lsn (``torch.jit.load``, or ``torch::jit::load`` in C++). Both are
float32 at batch 1 (no bf16 autocast).
"""

from __future__ import annotations

import importlib.util
import io
import logging
import re
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import torch
from torch import Tensor, nn

from lsn.pipeline.disparity_range import round_up16, using_range
from lsn.errors import InputError, InputTypeError
from lsn.files import atomic_write_bytes
from lsn.filters import FeedbackFilter, RobustOnly
from lsn.filters.feedback import agrees

__all__ = ["FORMATS", "INPUT_NAMES", "OUTPUT_NAME", "ExportReport", "InferenceGraph",
           "check_format", "check_max_disparity", "export_model", "parse_size", "random_inputs"]

FORMATS = ("onnx", "torchscript")
"""The formats :func:`export_model` writes."""

INPUT_NAMES = ("left", "right", "lidar_left", "lidar_right")
"""The inputs of the exported graph, in order (the ONNX input names)."""

OUTPUT_NAME = "disparity"
"""The output of the exported ONNX graph."""

ONNX_PACKAGES = ("onnx", "onnxscript")

INSTALL_ONNX = ("pip install -e '.[onnx]' in a clone of lsn, or pip install 'lsn[onnx]' from a "
                "package index")
"""How to install the ``onnx`` extra (``onnx``, ``onnxscript``, ``onnxruntime``)."""
"""What ``torch.onnx.export(dynamo=True)`` needs besides torch (the ``onnx`` extra)."""


class InferenceGraph(nn.Module):
    """The exported module: a pair and its Lidar in, the left disparity out.

    Args:
        net: a :class:`~lsn.model.LidarStereoNet` (its weights are shared, not copied).
        lidar_filter: a ``feedback`` or ``robust_only`` Lidar filter module
            (:func:`lsn.build.build_filter`) to clean the Lidar with a first pass of the
            network (the Verify pass of :func:`lsn.filters.loop.clean_lidar`, as
            ``lsn.predict(clean_lidar=True)``); None: the raw Lidar is fused, as in the paper.

    ``forward(left, right, lidar_left, lidar_right)``: images ``(B, 3, H, W)`` in [0, 1],
    Lidar disparities ``(B, 1, H, W)`` px (0 = no point) -> the left disparity
    ``(B, 1, H, W)`` px. Built in eval mode.

    The filter's rule is applied here as tensor operations (:meth:`kept`): the filter
    modules also count the points they keep (``int(mask.sum())``), a value torch.export
    cannot trace; the cleaned maps are the same (``tests/test_export.py`` checks it).
    """

    def __init__(self, net: nn.Module, lidar_filter: nn.Module | None = None):
        super().__init__()
        if lidar_filter is not None and not isinstance(lidar_filter, (FeedbackFilter,
                                                                      RobustOnly)):
            raise InputTypeError(f"lidar_filter: expected a feedback or robust_only filter "
                                 f"(the rules exported), got {type(lidar_filter).__name__}")
        self.net = net
        self.lidar_filter = lidar_filter
        self.eval()

    def kept(self, verify: Tensor, lidar: Tensor) -> Tensor:
        """The filter's kept points: ``(B, 1, H, W)`` bool, True where ``lidar`` (px) holds a
        point that agrees with the Verify disparity ``verify`` (px)."""
        keep = lidar > 0
        f = self.lidar_filter
        if isinstance(f, FeedbackFilter):  # |D^v - D^s| <= max(px, rel * D^s)
            keep = keep & agrees(verify, lidar, f.threshold_px, f.threshold_rel)
        return keep

    def forward(self, left: Tensor, right: Tensor, lidar_left: Tensor,
                lidar_right: Tensor) -> Tensor:
        if self.lidar_filter is not None:
            verify = self.net(left, right, lidar_left, lidar_right, both_views=True)
            lidar_left = lidar_left * self.kept(verify.left, lidar_left)
            lidar_right = lidar_right * self.kept(verify.right, lidar_right)
        return self.net(left, right, lidar_left, lidar_right, both_views=False).left


@dataclass
class ExportReport:
    """What :func:`export_model` wrote.

    Attributes:
        path: the file.
        format: ``onnx`` or ``torchscript``.
        size: the fixed input size ``(H, W)``, px.
        max_disparity: the fixed range D, px (disparities 0 .. D-1).
        max_abs_difference: the largest ``|exported - eager|`` of the disparity on random
            inputs, px; None when it was not checked (ONNX without onnxruntime, or
            ``check=False``).
        checked_with: what ran the file for that check (``onnxruntime 1.x``,
            ``torch.jit.load``), or None.
        clean_lidar: the Verify cleaning of the Lidar is in the graph.
        file_bytes: the file's size in bytes.
    """

    path: Path
    format: str
    size: tuple[int, int]
    max_disparity: int
    max_abs_difference: float | None
    checked_with: str | None = None
    clean_lidar: bool = False
    file_bytes: int = 0


# -- arguments ------------------------------------------------------------------------------
_SIZE = re.compile(r"^\s*(\d+)\s*[xX]\s*(\d+)\s*$")


def parse_size(value: Any, name: str = "size") -> tuple[int, int]:
    """``(H, W)`` from ``"HxW"`` (e.g. ``"256x512"``) or a pair of whole numbers, px.

    Raises:
        InputError: naming ``name``, for anything else or a size that is not positive.
    """
    height = width = None
    if isinstance(value, str):
        match = _SIZE.match(value)
        if match:
            height, width = int(match[1]), int(match[2])
    elif isinstance(value, (tuple, list)) and len(value) == 2 and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value):
        height, width = value
    if height is None or width is None or height < 1 or width < 1:
        raise InputError(f"{name}: expected HxW in px, two positive whole numbers (e.g. "
                         f"256x512), got {value!r}")
    return int(height), int(width)


def check_max_disparity(value: Any, name: str = "max_disparity") -> int:
    """``value`` as an int D if it is a positive multiple of 16 (px), else InputError."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(
            value) or value < 16 or int(value) % 16:
        raise InputError(f"{name}: expected a positive multiple of 16 (px; the volume has D/4 "
                         f"planes, halved twice by each hourglass), got {value!r}")
    return int(value)


def check_format(format: Any, name: str = "format") -> str:
    """``format`` if it is one of :data:`FORMATS` whose packages are installed, else
    InputError naming ``name`` (``onnx`` needs ``onnx`` and ``onnxscript``:
    :data:`INSTALL_ONNX`)."""
    if format not in FORMATS:
        raise InputError(f"{name}: expected one of {', '.join(map(repr, FORMATS))}, got "
                         f"{format!r}")
    if format == "onnx":
        missing = [p for p in ONNX_PACKAGES if importlib.util.find_spec(p) is None]
        if missing:
            raise InputError(f"{name}: 'onnx' needs the package{'s' * (len(missing) > 1)} "
                             f"{' and '.join(missing)} (torch's ONNX exporter): "
                             f"{INSTALL_ONNX}")
    return format


def random_inputs(size: tuple[int, int], max_disparity: int, *, seed: int = 0,
                  density: float = 0.05, device: torch.device | str = "cpu",
                  ) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Random inputs of the exported graph: images ``(1, 3, H, W)`` uniform in [0, 1] and
    Lidar maps ``(1, 1, H, W)`` with ``density`` of the pixels holding a disparity uniform in
    [1, 0.9 D] px (0 elsewhere), float32 on ``device``, from ``seed``."""
    g = torch.Generator().manual_seed(seed)
    height, width = size
    images = [torch.rand(1, 3, height, width, generator=g) for _ in range(2)]
    lidars = []
    for _ in range(2):
        d = 1 + torch.rand(1, 1, height, width, generator=g) * (0.9 * max_disparity - 1)
        lidars.append(d * (torch.rand(1, 1, height, width, generator=g) < density))
    return tuple(x.to(device) for x in (*images, *lidars))  # type: ignore[return-value]


# -- export ---------------------------------------------------------------------------------
def export_model(net: nn.Module, path: str | Path, *, format: str, size: Any,
                 max_disparity: int | None = None, clean_lidar: bool = False,
                 check: bool = True) -> ExportReport:
    """Write ``net``'s inference path (:class:`InferenceGraph`) as an ONNX or TorchScript file.

    Args:
        net: a :class:`~lsn.model.LidarStereoNet` with float32 parameters
            (:func:`lsn.create_model`); it is exported in eval mode, on its device, and
            every module's mode is as it was afterwards.
        path: the file to write (atomically: a temporary name, then a rename).
        format: ``"onnx"`` (``torch.onnx.export(dynamo=True)``; needs ``onnx`` and
            ``onnxscript``) or ``"torchscript"`` (``torch.jit.trace``).
        size: the input size, fixed in the file: ``"HxW"`` or ``(H, W)`` px.
        max_disparity: the range D in px, fixed in the file: a positive multiple of 16, at
            most the width rounded up to 16 (as :func:`lsn.predict` caps it); None: the
            network's own (``net.max_disparity``), capped the same way.
        clean_lidar: put the test-time Verify cleaning in the graph (a first pass of the
            network, then the model spec's Lidar filter; ``feedback`` without a spec).
        check: run the written file on random inputs against eager PyTorch.

    Returns:
        An :class:`ExportReport`.

    Raises:
        InputError: a bad ``format``, ``size`` or ``max_disparity`` (named), or ONNX asked
            for without its packages.
    """
    format = check_format(format)
    size = parse_size(size)
    parameter = next(net.parameters(), None)
    if parameter is None or parameter.dtype != torch.float32:
        raise InputTypeError(f"net: expected a network with float32 parameters, got "
                             f"{'none' if parameter is None else parameter.dtype}")
    device = parameter.device
    widest = round_up16(size[1])  # the widest range lsn.fuse and lsn.predict run at
    own = min(int(net.max_disparity), widest)
    chosen = own if max_disparity is None else check_max_disparity(max_disparity)
    if chosen > widest:
        raise InputError(f"max_disparity: expected at most {widest} px for images "
                         f"{size[1]} px wide (a range wider than the image finds nothing more, "
                         f"and lsn.predict never runs one), got {chosen}")
    path = Path(path)
    lidar_filter = None
    if clean_lidar:
        from lsn.build import build_filter

        spec = getattr(net, "spec", None)
        lidar_filter = build_filter(spec.filter if spec is not None else "feedback").to(device)
        if not isinstance(lidar_filter, (FeedbackFilter, RobustOnly)):
            raise InputError(f"clean_lidar: the model's Lidar filter "
                             f"{type(lidar_filter).__name__} cannot be exported (feedback and "
                             "robust_only can)")
    modes = {m: m.training for m in net.modules()}  # before the graph sets them to eval
    example = random_inputs(size, chosen, seed=0, device=device)
    try:
        graph = InferenceGraph(net, lidar_filter)  # in eval mode
        with torch.no_grad(), using_range(net, chosen):
            if format == "onnx":
                _write_onnx(graph, example, path)
            else:
                _write_torchscript(graph, example, path)
            graph.eval()  # whatever the exporter did to the modes
            difference = checked_with = None
            if check:
                inputs = random_inputs(size, chosen, seed=1, device=device)
                reference = graph(*inputs)
                got, checked_with = _run_file(path, format, inputs)
                if got is not None:
                    difference = float((got.to(reference.device) - reference).abs().max())
    finally:
        for module, training in modes.items():
            module.train(training)
    return ExportReport(path=path, format=format, size=size, max_disparity=chosen,
                        max_abs_difference=difference, checked_with=checked_with,
                        clean_lidar=clean_lidar, file_bytes=path.stat().st_size)


_JIT_DEPRECATED = r".*torch\.jit\.\w+.* is deprecated"
"""torch 2.13 says TorchScript is deprecated in favour of torch.export at every call."""


def _write_torchscript(graph: InferenceGraph, example: tuple[Tensor, ...], path: Path) -> None:
    with warnings.catch_warnings():
        # shape checks and window sizes read shapes as Python values: that is what fixes
        # the size; torch.jit.trace itself says it is deprecated in favour of torch.export
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.filterwarnings("ignore", message=_JIT_DEPRECATED)
        traced = torch.jit.trace(graph, example, check_trace=False)
        buffer = io.BytesIO()
        torch.jit.save(traced, buffer)
    atomic_write_bytes(path, buffer.getvalue())


@contextmanager
def _quiet_exporter() -> Iterator[None]:
    """The exporter's log lines that say nothing about this graph, off: torchvision's
    operators it skips, and the whole graph printed for the Lidar filter's kept-point
    count (a ``.item()`` whose value the graph does not use)."""
    names = ("torch.onnx", "torch.fx.experimental.symbolic_shapes", "torch.export")
    loggers = [logging.getLogger(name) for name in names]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            warnings.filterwarnings("ignore", message=r".*LeafSpec.*", category=FutureWarning)
            yield
    finally:
        for logger, level in zip(loggers, levels):
            logger.setLevel(level)


def _write_onnx(graph: InferenceGraph, example: tuple[Tensor, ...], path: Path) -> None:
    with _quiet_exporter():
        program = torch.onnx.export(graph, example, dynamo=True, input_names=list(INPUT_NAMES),
                                    output_names=[OUTPUT_NAME], external_data=False,
                                    verbose=False)
    atomic_write_bytes(path, program.model_proto.SerializeToString())


def _run_file(path: Path, format: str,
              inputs: tuple[Tensor, ...]) -> tuple[Tensor | None, str | None]:
    """The written file's disparity on ``inputs`` and what ran it; (None, None) for ONNX
    without onnxruntime."""
    if format == "torchscript":
        with open(path, "rb") as handle, warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_JIT_DEPRECATED)
            module = torch.jit.load(io.BytesIO(handle.read()), map_location=inputs[0].device)
        return module(*inputs), "torch.jit.load"
    if importlib.util.find_spec("onnxruntime") is None:
        return None, None
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.log_severity_level = 3  # errors only
    session = onnxruntime.InferenceSession(str(path), options,
                                           providers=["CPUExecutionProvider"])
    feed = {name: x.detach().cpu().numpy() for name, x in zip(INPUT_NAMES, inputs)}
    (out,) = session.run([OUTPUT_NAME], feed)
    return torch.from_numpy(out), f"onnxruntime {onnxruntime.__version__}"
