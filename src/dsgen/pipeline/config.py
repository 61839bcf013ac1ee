"""What determines a data set's bytes, light to import (the command line builds its options
from it): RenderConfig, its choices, and the checks of its values."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

if TYPE_CHECKING:
    from dsgen.effects.base import EffectSpec

EffectName = Literal["ao", "gi", "dof", "mb", "sss", "aa", "multi", "ibl", "do", "rs"]
Sampler = Literal["sobol", "independent"]
"""The choices of RenderConfig's fields (the command line lists and completes them)."""
HOLDOUT_SEED = 0x9E3779B9
"""What a held-out set adds to the view seed and to each test scene's generator seed."""
MAX_SPP = 2**31
"""The most samples a pixel can have: the samplers number them in 32-bit integers."""


@dataclass(frozen=True)
class RenderConfig:
    """Everything that determines a data set's bytes; saved as `render.json` beside it."""

    effect: EffectName
    """Effect: ao, gi, dof, mb, sss, aa, multi, ibl or do (see 'dsgen effects')."""
    scenes: tuple[str, ...] = ("all",)
    """Built-in names, train, test, all, or recipe paths."""
    views: int = 1000
    """Base views per train scene (train + val), as in the paper."""
    test_views: int = 250
    """Base views per test scene."""
    val_fraction: float = 0.1
    """Share of each train scene's views kept for val (paper: 6,000 of 60,000)."""
    res: int | None = None
    """Square image size, pixels (default: the effect's, ao 512)."""
    spp: int | None = None
    """Reference spp of train and val (default: the effect's, ao 64)."""
    test_spp: int | None = None
    """Reference spp of test (default: the effect's, ao 1024)."""
    val_spp: int | None = None
    """Reference spp of val (default: --spp). Validation against references as noisy as the train
    ones is capped by their noise; the test spp makes it measure quality."""
    seed: int = 0
    """Data set seed; every view's randomness derives from (seed, scene, view index)."""
    sampler: Sampler = "sobol"
    """How references draw a pixel's samples: sobol (Owen-scrambled, stratified in every pair of
    dimensions; 3.7x to 38x fewer samples than white noise for its error at 64 spp) or
    independent (white noise)."""
    noise: bool = False
    """Store each reference pixel's standard error (ref.exr layer `stderr`), from 4
    independently scrambled replicates; needs spp multiples of 4 and a sampled effect."""
    holdout: bool = False
    """A held-out test set: only the selected test scenes, their generators run with other
    seeds (other layouts) and their views drawn from another seed, all in the test split; for
    checking a result on data that nothing was tuned on (evaluate writes eval-holdout)."""
    shard_size: int = 100
    """Views per shard (one task)."""
    attributes: str = "inputs"
    """Stored buffers: inputs (the effect's Table 1 inputs + mask), all, or a comma-separated
    list."""
    fov: float = 50.0
    """Horizontal field of view of sampled cameras, degrees."""
    texture_prob: float | None = None
    """Chance an object gets a texture (default: the effect's)."""
    texture_dirs: tuple[str, ...] = ()
    """Image folders added to the procedural texture pool."""
    min_coverage: float = 0.6
    """Reject views whose share of surface pixels is below this."""
    params: Any = field(default_factory=dict)
    """Effect parameters: as given, a mapping of the effect's params fields to values (strings
    or JSON); resolved, the effect's params dataclass itself, which the kernel receives and
    the manifest stores (`effect_params_json`)."""

    def resolved(self) -> RenderConfig:
        """This config with effect defaults filled in and every value checked."""
        from dsgen.effects import get_effect  # here: the command line imports this module
        from dsgen.effects.base import make_params
        from dsgen.seeds import check_sampler

        spec = get_effect(self.effect)
        if spec.captured:
            spec.make_renderer(spec.params())  # its one-line refusal, pointing to ingest
        for name, value, low in (
            ("views", self.views, 1),
            ("test-views", self.test_views, 0),
            ("spp", self.spp, 1),
            ("test-spp", self.test_spp, 1),
            ("val-spp", self.val_spp, 1),
            ("res", self.res, 8),
            ("shard-size", self.shard_size, 1),
        ):
            if value is not None and value < low:
                raise ValueError(f"--{name} must be >= {low}, got {value}")
            if "spp" in name and value is not None and value > MAX_SPP:
                raise ValueError(
                    f"--{name} {value}: expected at most 2^31 samples per pixel (the sampler "
                    "numbers a pixel's samples in 32 bits)"
                )
        check_sampler(self.sampler)
        params = self.params
        if not isinstance(params, spec.params):
            if not isinstance(params, Mapping):
                raise ValueError(
                    f"effect parameters {params!r}: expected NAME=VALUE settings of "
                    f"{spec.name!r} ({', '.join(f.name for f in dataclasses.fields(spec.params))})"
                )
            params = make_params(spec, dict(params))
        if self.noise:
            spps = [self.spp or spec.spp, self.test_spp or spec.test_spp, self.val_spp]
            if spec.samples is not None:
                spps = [spec.samples(params)]
            check_noise(spec, spps)
        if not 0 <= self.seed < 2**32:
            raise ValueError(f"--seed must be in [0, 2^32), got {self.seed}")
        if not 0 <= self.min_coverage <= 1:
            raise ValueError(f"--min-coverage must be in [0, 1], got {self.min_coverage}")
        check_memory(self.res or spec.resolution)
        if not 0 <= self.val_fraction < 1:
            raise ValueError(f"--val-fraction must be in [0, 1), got {self.val_fraction}")
        if not 0 < self.fov < 180:
            raise ValueError(f"--fov must be in (0, 180) degrees, got {self.fov}")
        if self.texture_prob is not None and not 0 <= self.texture_prob <= 1:
            raise ValueError(f"--texture-prob must be in [0, 1], got {self.texture_prob}")

        spec.stored(self.attributes)
        for d in self.texture_dirs:
            if not Path(d).is_dir():
                raise ValueError(f"--textures '{d}' is not a folder")
        return dataclasses.replace(
            self,
            res=self.res or spec.resolution,
            spp=self.spp or spec.spp,
            test_spp=self.test_spp or spec.test_spp,
            val_spp=self.val_spp or self.spp or spec.spp,
            texture_prob=spec.texture_prob if self.texture_prob is None else self.texture_prob,
            scenes=tuple(s.strip() for s in self.scenes),
            params=params,
        )

    @property
    def view_seed(self) -> int:
        """The seed of every view's randomness: --seed, moved away for a held-out set."""
        return (self.seed + HOLDOUT_SEED) % 2**32 if self.holdout else self.seed

    @property
    def noise_replicates(self) -> int:
        """Replicates per reference: NOISE_REPLICATES with `noise`, else 0."""
        from dsgen.seeds import NOISE_REPLICATES

        return NOISE_REPLICATES if self.noise else 0

    @property
    def effect_params_json(self) -> dict:
        """The effect parameters as dataset.json, render.json and every sample json store them."""
        from dsgen.effects.base import params_to_json

        if dataclasses.is_dataclass(self.params) and not isinstance(self.params, type):
            return params_to_json(self.params)
        return dict(self.params)

    def to_json(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["scenes"], d["texture_dirs"] = list(self.scenes), list(self.texture_dirs)
        d["params"] = self.effect_params_json
        return d


def check_noise(spec: EffectSpec, spps: list[int | None]) -> None:
    """Refuse `--noise` for an effect whose reference is not sampled, or an spp that the
    replicates cannot split evenly."""
    from dsgen.seeds import NOISE_REPLICATES

    if not spec.sampled:
        raise ValueError(
            f"--noise: effect {spec.name!r} has a deterministic reference (no Monte Carlo "
            "noise to measure); expected an effect that samples: ao, gi, do, ibl, dof, multi, aa"
        )
    for spp in spps:
        if spp is not None and spp % NOISE_REPLICATES:
            raise ValueError(
                f"--noise: spp {spp} does not split into {NOISE_REPLICATES} replicates; "
                f"expected a multiple of {NOISE_REPLICATES} for --spp, --val-spp and --test-spp "
                "(aa: factor^2)"
            )


BYTES_PER_PIXEL = 4096
"""A generous bound on what one rendered pixel costs in memory (buffers, wavefronts, copies)."""


def check_memory(res: int) -> None:
    """Refuse a --res whose one view would not fit this machine's memory (rather than a Dr.Jit
    allocation error deep in a render)."""
    total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    need = res * res * BYTES_PER_PIXEL
    if need > total:
        raise ValueError(
            f"--res {res}: one view needs about {need / 2**30:.0f} GiB, this machine has "
            f"{total / 2**30:.0f} GiB; expected at most {int((total / BYTES_PER_PIXEL) ** 0.5)}"
        )
