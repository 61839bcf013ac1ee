"""What every effect declares: its Table 1 row, its parameters and how it renders a view.

Effect modules import no renderer at module level, so the trainer can read the table cheaply;
`make_renderer` imports the renderer when a render actually starts.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from dsgen.schema import ATTRIBUTES, REFERENCES, Buffer, get_attribute


@dataclass(frozen=True)
class Range:
    """A per-view parameter drawn uniformly from [lo, hi]; lo == hi fixes it."""

    lo: float
    hi: float

    def __post_init__(self):
        if not self.lo <= self.hi:
            raise ValueError(f"range {self.lo}:{self.hi} must have low <= high")

    @staticmethod
    def parse(text: str | float | list) -> Range:
        """'8' -> Range(8, 8); '0:16' -> Range(0, 16); also a number or a [lo, hi] list."""
        if isinstance(text, list | tuple):
            return Range(float(text[0]), float(text[1]))
        if isinstance(text, int | float):
            return Range(float(text), float(text))
        lo, _, hi = str(text).partition(":")
        try:
            bounds = float(lo), float(hi or lo)
        except ValueError:
            raise ValueError(f"expected a number or a range low:high, got {text!r}") from None
        return Range(*bounds)

    def sample(self, rng: np.random.Generator) -> float:
        return self.lo if self.lo == self.hi else float(rng.uniform(self.lo, self.hi))

    def to_json(self) -> list[float]:
        return [self.lo, self.hi]


@dataclass
class ViewContext:
    """What an effect gets to render one view."""

    rs: Any
    """The RenderScene (Mitsuba scenes and object table)."""
    view: Any
    """The sampled View: camera, light, materials, renderer seed."""
    table: Any
    """The view's MaterialTable on the device."""
    attributes: dict[str, np.ndarray]
    """The pinhole G-buffer, (H, W, C) float32 per schema name, plus 'object' (H, W) int32."""
    spp: int
    rng: np.random.Generator
    """The effect's own per-view random stream (views stay the same across effects)."""
    sampler: str = "sobol"
    """How references draw their samples (`render/sampler.py`): 'sobol' or 'independent'."""
    noise: int = 0
    """Replicates whose spread gives each reference pixel's standard error; 0: none."""

    def estimate(
        self, radiance: Any, lens: Any = None, jitter: bool = False, spp: int | None = None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(reference, its standard error or None) of a radiance kernel at this view's camera,
        seed and sampler, with `spp` (default: the view's) samples (`render/estimate.py`)."""
        from dsgen.render.estimate import estimate, estimate_noise

        camera, scene, seed = self.view.camera, self.rs.mi_scene, self.view.seed
        spp = spp or self.spp
        if self.noise:
            return estimate_noise(
                camera, scene, radiance, spp, seed, self.noise, lens, jitter, self.sampler
            )
        return estimate(camera, scene, radiance, spp, seed, lens, jitter, self.sampler), None


@dataclass
class EffectOutput:
    """One view's reference, any buffers the effect fills, and the parameters it sampled."""

    reference: np.ndarray
    attributes: dict[str, np.ndarray] = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    stderr: np.ndarray | None = None
    """Each reference pixel's standard error (`--noise`), shaped like the reference."""


EffectRenderer = Callable[[ViewContext], EffectOutput]


@dataclass(frozen=True)
class Layout:
    """How a sample of an effect becomes network input and target."""

    inputs: tuple[str, ...]
    reference: str
    mono: bool

    @property
    def in_channels(self) -> int:
        return len(self.colour_channels())

    @property
    def out_channels(self) -> int:
        return 1 if self.mono else REFERENCES[self.reference].channels

    def colour_channels(self) -> list[bool]:
        """Per network input channel: whether it comes from a colour buffer."""
        return [
            ATTRIBUTES[n].colour
            for n in self.inputs
            for _ in range(1 if self.mono and ATTRIBUTES[n].colour else ATTRIBUTES[n].channels)
        ]

    @property
    def per_frame(self) -> int:
        """Network passes per frame: a mono network runs once per reference channel (AO: 1)."""
        return REFERENCES[self.reference].channels if self.mono else 1

    def channel_names(self) -> list[str]:
        """The network's input channels in order, by EXR name; a mono network reads colour
        buffers one channel at a time, written `L.<c>` (c: the output channel being shaded)."""
        return [
            f"{n}.<c>" if self.mono and ATTRIBUTES[n].colour else c
            for n in self.inputs
            for c in ([n] if self.mono and ATTRIBUTES[n].colour else ATTRIBUTES[n].exr_channels)
        ]

    def to_json(self) -> dict:
        """What a run folder records of its network, so it works without its data set."""
        per_channel = self.mono and self.per_frame > 1
        return {
            "inputs": list(self.inputs),
            "reference": self.reference,
            "mono": self.mono,
            "input_channels": self.channel_names(),
            "output_channels": ["<c>"] if per_channel else REFERENCES[self.reference].exr_channels,
        }

    @staticmethod
    def from_json(d: dict) -> Layout:
        return Layout(tuple(d["inputs"]), d["reference"], bool(d["mono"]))


@dataclass(frozen=True)
class EffectSpec:
    """One screen-space effect: inputs, reference, network shape (paper Table 1) and defaults."""

    name: str
    description: str
    inputs: tuple[str, ...]
    """Attribute names the network reads (schema names), in channel order."""
    reference: str
    """Schema name of the reference buffer."""
    mono: bool
    """One network for single colour channels (Table 1 "Mono"), else one for RGB."""
    params: type
    """Frozen dataclass of the effect's parameters, each field with a default."""
    make_renderer: Callable[[Any], EffectRenderer]
    """params -> view renderer; imports the renderer side."""
    u0: int = 16
    """Kernels on level 0; defaults are Table 1's most common row (u0 16, 5 levels, 3 x 3)."""
    levels: int = 5
    kernel: int = 3
    resolution: int = 256
    """Default image size (square), pixels (paper: 512 for AO, 256 for the rest)."""
    spp: int = 64
    """Default samples per pixel of train and val references (paper: 64 for AO, 256 else; 64
    sobol samples have the noise of 256 white-noise ones or less on every effect,
    `bench/results/sampler.md`)."""
    test_spp: int = 512
    """Default samples per pixel of test references (near noise-free)."""
    texture_prob: float = 0.5
    """Default chance an object is textured (paper: textures make blur effects learnable)."""
    bakes_environment: bool = False
    """True for effects whose reference bakes a fixed environment map (flips are refused)."""
    fills: tuple[str, ...] = ()
    """Schema buffers that this effect, not the attribute pass, fills."""
    samples: Callable[[Any], int] | None = None
    """params -> the spp of its references, where they take it from their parameters (aa:
    factor^2) and --spp is unused."""
    sampled: bool = True
    """Its reference is a Monte Carlo estimate drawn by the sampler (False: deterministic given
    the view, as sss's profile and mb's shutter instants), so `--sampler` matters and `--noise`
    can measure it."""
    captured: bool = False
    """Captured data (`dsgen ingest`), not rendered: render refuses it, and its lighting is fixed
    in camera space, so augmentation refuses rotations and flips."""

    @property
    def layout(self) -> Layout:
        """What the effect's network reads and writes."""
        return Layout(self.inputs, self.reference, self.mono)

    def stored(self, which: str) -> list[Buffer]:
        """Buffers a data set of this effect stores: 'inputs' (Table 1 + mask), 'all', or a
        comma-separated list (the mask always)."""
        if which == "inputs":
            names = [*self.inputs, "mask"]
        elif which == "all":
            names = [
                b.name
                for b in ATTRIBUTES.values()
                if b.filled_by == "attributes" or b.name in self.fills
            ]
        else:
            names = [n.strip() for n in which.split(",") if n.strip()]
            if not names:
                raise ValueError(
                    f"--attributes {which!r} names no buffer; expected inputs, all or a list"
                )
            for n in names:
                b = get_attribute(n)
                if b.filled_by != "attributes" and n not in self.fills:
                    raise ValueError(f"attribute {n!r} is not filled by effect {self.name!r}")
            if "mask" not in names:
                names.append("mask")
        return [ATTRIBUTES[n] for n in names]


class HasParams(Protocol):
    """What `make_params` reads of an EffectSpec or a BaselineSpec."""

    @property
    def name(self) -> str: ...

    @property
    def params(self) -> type: ...


def make_params(spec: HasParams, values: dict) -> Any:
    """The params dataclass of an effect or baseline from strings or JSON values, each coerced to
    its field type."""
    fields = {f.name: f for f in dataclasses.fields(spec.params)}
    kwargs: dict[str, Any] = {}
    for name, value in values.items():
        if name not in fields:
            raise ValueError(f"{spec.name!r} has no parameter {name!r}; known: {', '.join(fields)}")
        kind = fields[name].type
        try:
            if kind in ("Range", Range):
                kwargs[name] = Range.parse(value)
                _finite(kwargs[name].lo), _finite(kwargs[name].hi)
            elif kind in ("bool", bool):
                kwargs[name] = _boolean(value)
            elif kind in ("float", float):
                kwargs[name] = _finite(float(value))
            elif kind in ("int", int):
                kwargs[name] = int(value)
            else:
                kwargs[name] = str(value)
        except ValueError as e:
            raise ValueError(f"{spec.name} parameter {name}: {e}") from None
    return spec.params(**kwargs)


def _finite(x: float) -> float:
    if not np.isfinite(x):
        raise ValueError(f"expected a finite number, got {x}")
    return x


def _boolean(value) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text not in ("true", "false", "1", "0", "yes", "no"):
        raise ValueError(f"expected true or false, got {value!r}")
    return text in ("true", "1", "yes")


def params_to_json(params: Any) -> dict:
    return {
        k: v.to_json() if isinstance(v, Range) else v
        for k, v in ((f.name, getattr(params, f.name)) for f in dataclasses.fields(params))
    }
