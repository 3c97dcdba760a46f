"""One battery over every registered component, the kornia way.

Every name that ``registry.names()`` lists in every registry of :data:`lsn.config.registries.ALL`
(built-ins and the entry-point plugins installed in the environment, read at collection
time) goes through the same checks:

- **spec defaults = constructor defaults.** ``Registry.build`` calls the component's class
  with the spec's fields as keyword arguments (``component(**fields, **context)``), so a
  spec field's default and the constructor parameter of the same name are two statements
  of one default: they must agree, and building the bare name must give the component
  that calling the class without spec arguments gives (compared on the meta device, so
  that the paper-size defaults cost nothing).
- **float64 gradcheck** of the forward of every differentiable component (encoders,
  matching heads, losses) on a few pixels, with small spec overrides, batch norm in eval
  mode, and inputs away from the kinks (non-integer disparities for the bilinear warp,
  errors away from the truncation of the Lidar loss and from 0 for the L1 terms).
  Filters and classical matchers are not differentiable and are skipped with the reason.
- **device and dtype matrix:** float32, float64 and bfloat16 on the CPU, and on CUDA when
  there is a GPU: the outputs are finite and follow the input's dtype and device (with
  the documented exceptions: soft-argmin computes in float32 below float64; a classical
  matcher takes NumPy images and returns float32 maps).

Inputs come from one small table of factories per registry kind; a component's role within
its kind (image or Lidar encoder, image term or view term of the loss) is read from its
forward's signature, so a plugin of a known form is covered without an entry here.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, fields, is_dataclass
from typing import Any, Callable

import numpy as np
import pytest
import torch
from torch.autograd import gradcheck

import lsn  # noqa: F401  (registers the built-ins)
import lsn.completion  # noqa: F401
from lsn.losses.view import View, ViewLoss
from lsn.config.registries import ALL

# Registries of components that carry a spec (all but the datasets', whose classes take a run
# spec's ``data.args`` and read files: they have no spec defaults, gradients or dtypes).
SPEC_REGISTRIES = {kind: r for kind, r in ALL.items() if getattr(r, "specs", True)}
CASES = [pytest.param(kind, name, id=f"{kind}:{name}")
         for kind, registry in SPEC_REGISTRIES.items() for name in registry.names()]

DIFFERENTIABLE = {"encoders", "matching", "losses", "completion"}
NOT_DIFFERENTIABLE = {
    "filters": "a Lidar filter keeps or drops points by comparing disparities: its outputs "
               "are masks and masked copies of the input, not differentiable functions",
    "classical": "a classical matcher runs OpenCV on NumPy images: no autograd graph",
    "merges": "a merge chooses among NumPy maps: no autograd graph",
}
NUMPY_KINDS = ("classical", "merges")
"""Kinds whose components take NumPy arrays, each with its own test below."""

# Small spec overrides: a few channels and one block per stage, so that a forward pass on
# a 16x16 image takes milliseconds. Components without an entry use their default spec.
TINY: dict[tuple[str, str], dict[str, Any]] = {
    ("encoders", "psm"): {"channels": 3, "width": 2, "blocks": (1, 1, 1, 1),
                          "pool_sizes": (2, 1)},
    ("encoders", "dense_resnet"): {"channels": 3, "width": 2, "blocks": (1, 1, 1)},
    ("encoders", "sparse_conv"): {"channels": 3, "kernels": (3, 3, 3, 3)},
    ("matching", "hourglass"): {"max_disparity": 16, "channels": 2, "hourglasses": 1},
    ("classical", "sgbm"): {"speckle_window": 0},
    ("completion", "sinet"): {"channels": 3, "kernels": (3, 3)},
    ("completion", "s2d"): {"width": 2},
}
FEATURES = 4
"""Channels of each view's features given to a matching head (its ``in_channels``)."""

H, W = 8, 12
"""Image size of the loss and filter inputs; 16x16 for encoders (4x4 at 1/4)."""

DTYPES = [torch.float32, torch.float64, torch.bfloat16]
DEVICES = ["cpu", pytest.param("cuda", marks=pytest.mark.skipif(
    not torch.cuda.is_available(), reason="no CUDA device"))]


# -- building ----------------------------------------------------------------------------------
def entry(kind: str, name: str):
    return ALL[kind].get(name)  # a broken plugin fails here, with its name and cause


def accepts(callable_: Callable, parameter: str) -> bool:
    params = inspect.signature(callable_).parameters
    return parameter in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def context(kind: str, name: str) -> dict[str, Any]:
    """The arguments the model passes besides the spec (``Registry.build``'s ``context``)."""
    component = entry(kind, name).component
    if kind == "matching" and accepts(component, "in_channels"):
        return {"in_channels": FEATURES}
    if kind == "encoders" and "in_channels" in inspect.signature(component).parameters:
        return {"in_channels": 3}
    return {}


def build(kind: str, name: str) -> Any:
    """The component at its tiny size with seeded weights, in eval mode (batch norm uses
    its running statistics)."""
    torch.manual_seed(0)
    component = ALL[kind].build({"type": name, **TINY.get((kind, name), {})},
                                **context(kind, name))
    return component.eval() if isinstance(component, torch.nn.Module) else component


def forward_parameters(component: Any) -> list[inspect.Parameter]:
    return [p for p in inspect.signature(component.forward).parameters.values()
            if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]


def encoder_role(component: Any) -> str:
    """``image`` (``forward(image)``) or ``lidar`` (``forward(disparity, mask)``)."""
    required = [p for p in forward_parameters(component) if p.default is p.empty]
    if len(required) == 1:
        return "image"
    if len(required) == 2:
        return "lidar"
    pytest.skip(f"no input factory for an encoder whose forward takes {len(required)} "
                "arguments (expected (image) or (disparity, mask))")


# -- inputs ------------------------------------------------------------------------------------
@dataclass
class Call:
    """How to call one component: ``fn(*inputs)`` gives its outputs; ``grad`` says which
    inputs gradcheck differentiates (the others are masks, labels, indices)."""

    fn: Callable[..., Any]
    inputs: tuple[Any, ...]
    grad: tuple[bool, ...]


def _generator(seed: int = 0) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def scene(dtype: torch.dtype, device: str, seed: int = 0) -> dict[str, torch.Tensor]:
    """A tiny stereo scene of ``H x W`` pixels: textured images in [0.1, 0.9], non-integer
    disparities of 2-4 px (the bilinear warp is smooth off integer sample positions), a
    Lidar at a third of the pixels (errors within 2 px, or 6-8 px: away from the 3 px
    truncation), superpixels of 4x4 blocks (a plane fits none of them exactly: no zero
    residual under the plane loss's absolute value), and labels away from the prediction
    (no zero under the L1 terms)."""
    g = _generator(seed)

    def rand(*shape):
        return torch.rand(*shape, generator=g, dtype=torch.float64)

    left, right = 0.1 + 0.8 * rand(1, 3, H, W), 0.1 + 0.8 * rand(1, 3, H, W)
    disparity_left, disparity_right = 2.1 + 1.8 * rand(1, 1, H, W), 2.1 + 1.8 * rand(1, 1, H, W)
    points = rand(1, 1, H, W) < 0.35
    points[..., 0, 0] = True
    offset = torch.where(rand(1, 1, H, W) < 0.8, 0.2 + 1.6 * rand(1, 1, H, W),
                         6.0 + 2.0 * rand(1, 1, H, W))
    lidar = (disparity_left + offset) * points
    v, u = torch.meshgrid(torch.arange(H), torch.arange(W), indexing="ij")
    segments = (v // 4 * 10 + u // 4)[None]
    out = {
        "left": left, "right": right, "disparity_left": disparity_left,
        "disparity_right": disparity_right, "lidar": lidar,
        "lidar_mask": (rand(1, 1, H, W) < 0.8) & points,
        "truth": disparity_left + 0.3 + rand(1, 1, H, W),
        "proxy": (disparity_left - 0.3 - rand(1, 1, H, W)) * (rand(1, 1, H, W) < 0.7),
        "proxy_confidence": rand(1, 1, H, W),
    }
    out = {k: (t.to(dtype) if t.is_floating_point() else t).to(device) for k, t in out.items()}
    out["segments"] = segments.to(device)
    return out


def encoder_call(component: Any, dtype: torch.dtype, device: str) -> Call:
    g = _generator(1)
    if encoder_role(component) == "image":
        channels = getattr(component, "in_channels", 3)
        image = (2 * torch.rand(1, channels, 16, 16, generator=g, dtype=torch.float64) - 1)
        return Call(component, (image.to(device, dtype),), (True,))
    points = torch.rand(1, 1, 16, 16, generator=g, dtype=torch.float64) < 0.3
    disparity = (1 + 20 * torch.rand(1, 1, 16, 16, generator=g, dtype=torch.float64)) * points
    return Call(component, (disparity.to(device, dtype), points.to(device, dtype)),
                (True, False))


def matching_call(component: Any, dtype: torch.dtype, device: str) -> Call:
    g = _generator(2)
    channels = getattr(component, "in_channels", FEATURES)
    # a batch of 2: in training, batch norm at 1/16 (1x1x1 per volume) needs two values
    reference, other = (torch.randn(2, channels, 4, 4, generator=g, dtype=torch.float64)
                        .to(device, dtype) for _ in range(2))
    return Call(component, (reference, other), (True, True))


def loss_call(component: Any, dtype: torch.dtype, device: str) -> Call:
    s = scene(dtype, device)
    names = [p.name for p in forward_parameters(component)]
    if "disparities_left" in names:  # a total loss: LidarStereoNetLoss's signature
        def total(left, right, d_left, d_right):
            return component(left, right, d_left, d_right, lidar_left=s["lidar"],
                             mask_left=s["lidar_mask"], segments_left=s["segments"],
                             segments_right=s["segments"], truth_left=s["truth"],
                             proxy_left=s["proxy"], proxy_confidence_left=s["proxy_confidence"]
                             ).total
        return Call(total, (s["left"], s["right"], s["disparity_left"], s["disparity_right"]),
                    (True, True, True, True))
    if isinstance(component, ViewLoss):  # any term: evaluated on a view, as the total loss does
        def term(image, other_image, disparity, other_disparity):
            view = View("left", image, other_image, disparity, other_disparity, 1.0,
                        s["lidar"], s["lidar_mask"], s["segments"], None, s["truth"],
                        s["proxy"], s["proxy_confidence"])
            return component.evaluate(view)[0]
        return Call(term, (s["left"], s["right"], s["disparity_left"], s["disparity_right"]),
                    (True, True, True, False))
    pytest.skip(f"no input factory for loss {type(component).__qualname__}: neither a "
                "ViewLoss nor a total loss (forward(left, right, disparities_left, ...))")


def filter_call(component: Any, dtype: torch.dtype, device: str) -> Call:
    s = scene(dtype, device)
    lidar_right = s["lidar"].flip(-1)
    return Call(component, (s["disparity_left"], s["lidar"], s["disparity_right"], lidar_right),
                (False,) * 4)


def classical_pair(dtype: Any) -> tuple[np.ndarray, np.ndarray]:
    """A textured 24x64 pair, the right image the left shifted by 5 px, as ``dtype``."""
    rng = np.random.default_rng(0)
    base = rng.random((24, 72, 3))
    left, right = base[:, :64], base[:, 5:69]
    if dtype == np.uint8:
        return (left * 255).astype(np.uint8), (right * 255).astype(np.uint8)
    return left.astype(dtype), right.astype(dtype)


def completion_call(component: Any, dtype: torch.dtype, device: str) -> Call:
    """``forward(image, lidar, mask)``: the mask given, so that a perturbation of a 0 does
    not add a point; the image and the Lidar's values are differentiated."""
    g = _generator(3)
    image = torch.rand(2, 3, 16, 16, generator=g, dtype=torch.float64)
    points = torch.rand(2, 1, 16, 16, generator=g, dtype=torch.float64) < 0.3
    lidar = (1 + 20 * torch.rand(2, 1, 16, 16, generator=g, dtype=torch.float64)) * points
    return Call(component, (image.to(device, dtype), lidar.to(device, dtype),
                            points.to(device, dtype)), (True, True, False))


FACTORIES = {"encoders": encoder_call, "matching": matching_call, "losses": loss_call,
             "filters": filter_call, "completion": completion_call}


def test_every_registry_with_specs_has_inputs_here():
    """A new kind of component joins the battery with an input factory (and, if it is not
    differentiable, a reason in NOT_DIFFERENTIABLE)."""
    for kind in SPEC_REGISTRIES:
        assert kind in FACTORIES or kind in NUMPY_KINDS, f"no input factory for {kind}"
        assert kind in DIFFERENTIABLE or kind in NOT_DIFFERENTIABLE, kind


# -- outputs -----------------------------------------------------------------------------------
def tensors(value: Any) -> list[torch.Tensor]:
    """Every tensor in an output: a tensor, a tuple of them, a dataclass of them."""
    if isinstance(value, torch.Tensor):
        return [value]
    if isinstance(value, (tuple, list)):
        return [t for v in value for t in tensors(v)]
    if isinstance(value, dict):
        return [t for v in value.values() for t in tensors(v)]
    if is_dataclass(value):
        return [t for f in fields(value) for t in tensors(getattr(value, f.name))]
    return []


def expected_dtype(kind: str, dtype: torch.dtype) -> torch.dtype:
    if kind == "matching" and dtype != torch.float64:
        return torch.float32  # lsn.matching.regression: soft-argmin is float32 below float64
    return dtype


# -- 1. spec defaults = constructor defaults ---------------------------------------------------
@pytest.mark.parametrize("kind, name", CASES)
def test_spec_defaults_are_the_constructor_defaults(kind, name):
    e = entry(kind, name)
    assert e.name == name and e.spec.model_fields["type"].default == name
    signature = inspect.signature(e.component)
    params = signature.parameters
    takes_kwargs = any(p.kind is p.VAR_KEYWORD for p in params.values())
    spec_fields = {k: f for k, f in e.spec.model_fields.items() if k != "type"}
    for field, info in spec_fields.items():
        # Registry.build passes every field by keyword: each must be a parameter
        assert field in params or takes_kwargs, \
            f"{kind} {name!r}: spec field {field!r} is not a constructor parameter"
        if info.is_required() or field not in params:
            continue
        default = info.get_default(call_default_factory=True)
        assert params[field].default is not inspect.Parameter.empty, \
            f"{kind} {name!r}: {field} has a spec default ({default!r}) but none in __init__"
        assert params[field].default == default, \
            f"{kind} {name!r}: {field} defaults to {default!r} in the spec but to " \
            f"{params[field].default!r} in __init__"
    # constructor parameters the spec does not own are context, never required of a user
    for param, p in params.items():
        if param in spec_fields or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        assert p.default is not p.empty, \
            f"{kind} {name!r}: __init__ requires {param!r}, which the spec does not have"


def _state(obj: Any) -> Any:
    """What a component is made of: its repr, parameter and buffer shapes, public attributes."""
    if isinstance(obj, torch.nn.Module):
        return (type(obj), repr(obj),
                [(k, tuple(v.shape), v.dtype) for k, v in obj.state_dict().items()],
                [(n, _attributes(m)) for n, m in obj.named_modules()])
    return (type(obj), repr(obj), _attributes(obj))


def _attributes(obj: Any) -> dict[str, Any]:
    return {k: v for k, v in vars(obj).items()
            if not k.startswith("_") and not isinstance(v, (torch.Tensor, torch.nn.Module))}


@pytest.mark.parametrize("kind, name", CASES)
def test_building_the_name_equals_calling_the_class(kind, name):
    """``build(name)`` (the spec's defaults) gives what ``Class(**context)`` gives; built on
    the meta device, so the paper-size defaults allocate nothing."""
    e, ctx = entry(kind, name), context(kind, name)
    with torch.device("meta"):
        built, called = ALL[kind].build(name, **ctx), e.component(**ctx)
    assert type(built) is e.component
    assert _state(built) == _state(called)


# -- 2. float64 gradcheck ----------------------------------------------------------------------
def has_batch_norm(component: Any) -> bool:
    return isinstance(component, torch.nn.Module) and any(
        isinstance(m, torch.nn.modules.batchnorm._BatchNorm) for m in component.modules())


def gradcheck_cases() -> list[Any]:
    cases = []
    for kind, registry in SPEC_REGISTRIES.items():
        for name in registry.names():
            for mode in ("eval", "train") if kind in DIFFERENTIABLE else ("eval",):
                cases.append(pytest.param(kind, name, mode, id=f"{kind}:{name}-{mode}"))
    return cases


@pytest.mark.parametrize("kind, name, mode", gradcheck_cases())
def test_gradcheck_float64(kind, name, mode):
    """Analytical against numerical gradients of the inputs, in float64.

    ``fast_mode`` compares the two along random directions (one Jacobian-vector product per
    input and output instead of the full Jacobians): the full check of the smallest encoder
    takes minutes on 2 cores, this one milliseconds. In eval mode batch norm uses its running
    statistics; in training mode it normalises by the batch's own (a function of the input
    too), and the matching head recomputes its segments in the backward pass
    (``lsn.matching.recompute``): both paths are checked where the component has batch norm.
    """
    if kind not in DIFFERENTIABLE:
        pytest.skip(NOT_DIFFERENTIABLE.get(kind, f"{kind} are not differentiable"))
    component = build(kind, name)
    if mode == "train":
        if not has_batch_norm(component):
            pytest.skip("no batch norm: training mode computes the function eval mode does")
        component.train()
    if isinstance(component, torch.nn.Module):
        component = component.double()
    call = FACTORIES[kind](component, torch.float64, "cpu")
    with torch.no_grad():
        probe = tensors(call.fn(*call.inputs))
    if all(t.numel() == 0 for t in probe):
        pytest.skip(f"{kind} {name!r} outputs only empty tensors "
                    f"({[tuple(t.shape) for t in probe]}): nothing to differentiate")
    inputs = tuple(x.detach().clone().requires_grad_(g) if isinstance(x, torch.Tensor) else x
                   for x, g in zip(call.inputs, call.grad))

    def fn(*args):
        return tuple(t for t in tensors(call.fn(*args)) if t.is_floating_point())

    assert gradcheck(fn, inputs, eps=1e-6, atol=1e-5, rtol=1e-3, fast_mode=True)


# -- 3. device and dtype matrix ----------------------------------------------------------------
@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", DTYPES, ids=lambda d: str(d).split(".")[-1])
@pytest.mark.parametrize("kind, name", CASES)
def test_outputs_follow_the_input_dtype_and_device(kind, name, dtype, device):
    if kind in NUMPY_KINDS:
        pytest.skip(f"{kind} take NumPy arrays: see test_classical_matcher_takes_numpy_images"
                    "_of_any_dtype and test_merge_takes_numpy_maps")
    component = build(kind, name)
    if isinstance(component, torch.nn.Module):
        component = component.to(device, dtype)
    call = FACTORIES[kind](component, dtype, device)
    with torch.no_grad():
        outputs = tensors(call.fn(*call.inputs))
    assert outputs, f"{kind} {name!r} returned no tensor"
    want = expected_dtype(kind, dtype)
    for t in outputs:
        assert t.device.type == device, f"output on {t.device}, input on {device}"
        if t.is_floating_point():
            assert t.dtype == want, f"output {t.dtype} from {dtype} input"
            assert bool(torch.isfinite(t).all()), f"non-finite output from {dtype} input"
        else:
            assert t.dtype in (torch.bool, torch.int64), t.dtype  # masks and labels
    if dtype == torch.bfloat16:  # forward only: close to float32 (8 significant bits)
        reference = build(kind, name)  # the same seeded weights
        if isinstance(reference, torch.nn.Module):
            reference = reference.to(device, torch.float32)
        ref_call = FACTORIES[kind](reference, torch.float32, device)
        with torch.no_grad():
            ref = [t for t in tensors(ref_call.fn(*ref_call.inputs)) if t.is_floating_point()]
        got = [t for t in outputs if t.is_floating_point()]
        for a, b in zip(got, ref):
            if b.numel():
                error = float((a.float() - b).norm() / b.norm().clamp_min(1e-6))
                assert error < 0.05, f"bfloat16 off float32 by {error:.1%} (relative L2)"


@pytest.mark.parametrize("dtype", [np.uint8, np.float32, np.float64],
                         ids=["uint8", "float32", "float64"])
@pytest.mark.parametrize("name", ALL["classical"].names())
def test_classical_matcher_takes_numpy_images_of_any_dtype(name, dtype):
    """The matcher's inputs are NumPy (uint8, or floats in [0, 1]); its maps are float32
    and bool whatever the input's dtype, finite, and they find the 5 px shift."""
    matcher = build("classical", name)
    left, right = classical_pair(dtype)
    out = matcher(left, right, 16)
    assert out.disparity.dtype == np.float32 and out.confidence.dtype == np.float32
    assert out.valid.dtype == np.bool_ and out.valid.shape == left.shape[:2]
    assert np.isfinite(out.disparity).all() and np.isfinite(out.confidence).all()
    assert out.valid.mean() > 0.3
    assert np.median(out.disparity[out.valid]) == pytest.approx(5, abs=0.5)


@pytest.mark.parametrize("name", ALL["merges"].names())
def test_merge_takes_numpy_maps(name):
    """A merge takes NumPy maps (the network's disparity, a classical result, the uint8 pair,
    c_net, the Lidar) and returns float32 disparities, each pixel from one of its candidates."""
    from lsn.classical.base import ClassicalDisparity
    from lsn.merging.base import FILL

    merge = build("merges", name)
    left, right = classical_pair(np.uint8)
    h, w = left.shape[:2]
    network = np.full((h, w), 5.2, np.float32)
    valid = np.ones((h, w), bool)
    valid[:, :6] = False
    found = ClassicalDisparity(np.where(valid, 4.9, 0).astype(np.float32),
                               np.where(valid, 0.5, 0).astype(np.float32), valid)
    lidar = np.zeros((h, w), np.float32)
    lidar[::4, ::4] = 5.0
    out = merge(network, found, left, right, fill_holes=False,
                network_confidence=np.full((h, w), 0.7, np.float32), lidar=lidar)
    assert out.disparity.dtype == np.float32 and out.disparity.shape == (h, w)
    candidates = np.isclose(out.disparity, 5.2) | np.isclose(out.disparity, 4.9)
    assert (candidates | (out.source == FILL)).all()
