"""Ground-truth ambient occlusion (GTAO, Jimenez et al. 2016): per pixel, a few slices through
the view vector; in each, the two horizons found by marching the depth buffer, clamped to the
normal's hemisphere, and the visibility between them integrated in closed form.

The slice integrals follow the paper: slice angle theta measured from the view vector V, the
normal projected into the slice at angle n with length |Np|; cosine weighting integrates
|Np| cos(theta - n) |sin theta| between the horizons, uniform weighting |sin theta|. Two
departures, both so that a flat surface gets exactly no occlusion, as in the ray-traced
reference: horizons are measured as elevations over the tangent plane rather than angles to V
(a sample snapped to a pixel centre lies off the slice plane, and its angle to V would rise
above a flat tangent), and the occluded share is divided by the same integrals over the
unoccluded slices (a ratio estimator, equal to the paper's mean as slices grow) rather than by
their expected value.

As XeGTAO ships it, the estimate, noisy where few slices are rotated per pixel, is then denoised
by a depth-aware spatial blur (`blur`; a single frame has no temporal accumulation)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch

from dsgen.assess.baselines import common
from dsgen.assess.baselines.base import BaselineSpec, Frame
from dsgen.effects.ao import WEIGHTINGS, AOParams


@dataclass(frozen=True)
class GTAOParams:
    slices: int = 4
    """Slice directions per pixel, spread over a half turn and rotated per pixel by noise."""
    steps: int = 8
    """Depth-buffer samples per side of each slice, out to the projected effect radius."""
    falloff: float = 0.0
    """Share of the radius over which a sample's weight fades to 0 at the radius (0: hard cut,
    like the reference's ray length); a faded sample's horizon moves towards the tangent plane."""
    power: float = 2.0
    """Sample spacing along a slice: offset ~ radius * t^power, denser near the pixel."""
    blur: int = 2
    """Radius in pixels of the depth-aware denoise run over the noisy estimate, as the shader
    ships it (XeGTAO's edge-aware spatial pass; a single frame has no temporal one); 0: the raw
    per-pixel-rotated estimate."""

    def __post_init__(self):
        if self.slices < 1 or self.steps < 1:
            raise ValueError(
                f"gtao: slices and steps must be >= 1, got {self.slices}, {self.steps}"
            )
        if not 0 <= self.falloff <= 1:
            raise ValueError(f"gtao: falloff must lie in [0, 1], got {self.falloff}")
        if not self.power > 0:
            raise ValueError(f"gtao: power must be > 0, got {self.power}")
        if self.blur < 0:
            raise ValueError(f"gtao: blur must be >= 0, got {self.blur}")


def ao_params(frame: Frame) -> tuple[float, str]:
    """The data set's AO radius (world = camera metres: the view transform is rigid) and
    weighting, falling back to the AO effect's defaults."""
    default = AOParams()
    radius = float(frame.effect_params.get("radius", default.radius))
    weighting = str(frame.effect_params.get("weighting", default.weighting))
    if weighting not in WEIGHTINGS:
        raise ValueError(f"unknown AO weighting {weighting!r}; known: {', '.join(WEIGHTINGS)}")
    return radius, weighting


def dot(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Per-pixel dot product of (B, 3, H, W) vectors: (B, H, W)."""
    return (a * b).sum(1)


def norm(v: torch.Tensor) -> torch.Tensor:
    """Per-pixel length of (B, 3, H, W) vectors: (B, H, W); much faster on CPU than
    torch.linalg.vector_norm over dim 1."""
    return dot(v, v).sqrt()


def normalize(v: torch.Tensor) -> torch.Tensor:
    return v / norm(v).clamp_min(1e-12)[:, None]


def cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Per-pixel cross product of (B, 3, H, W) vectors (faster on CPU than torch.cross)."""
    ax, ay, az = a.unbind(1)
    bx, by, bz = b.unbind(1)
    return torch.stack([ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx], 1)


def march(
    G: torch.Tensor, xy: torch.Tensor, Ps: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The surface point seen at pixel coordinates xy (B, 2, H, W) of G = [Ps, mask]
    (B, 4, H, W): its offset from Ps (B, 3, H, W), distance (B, H, W) and whether it is a
    surface inside the image at a non-zero distance (B, H, W) bool."""
    h, w = G.shape[-2:]
    Q = common.fetch(G, xy)
    delta = Q[:, :3] - Ps
    r = norm(delta)
    valid = common.inside(xy, h, w) & (Q[:, 3] > 0.5) & (r > 1e-6)
    return delta, r, valid


def arc(h: torch.Tensor, n: torch.Tensor) -> torch.Tensor:
    """Cosine-weighted visibility in a slice from V to the signed angle h, over |Np|: the
    integral of cos(theta - n) |sin theta| from 0 to h (GTAO's a-hat per side)."""
    return (torch.cos(n) + 2 * h * torch.sin(n) - torch.cos(2 * h - n)) / 4


def shade(frame: Frame, p: GTAOParams) -> torch.Tensor:
    """(B, 1, H, W) AO in [0, 1], 1 on background."""
    radius, weighting = ao_params(frame)
    Ps, mask = frame["Ps"], frame.mask  # (B, 1, H, W) bool
    b, h, w = frame.shape
    dev = frame.device
    N = normalize(frame["Ns"])
    V = normalize(-Ps)  # towards the camera
    fx = frame.K[:, 0, 0].view(b, 1, 1)
    fy = frame.K[:, 1, 1].view(b, 1, 1)
    rs = radius * fx / Ps[:, 2].clamp_min(1e-6)  # (B, H, W) effect radius in pixels
    xy = common.pixel_centres(h, w, dev)  # (1, 2, H, W)
    G = torch.cat([Ps, frame["mask"]], 1)
    slice_noise = common.interleaved_noise(h, w, dev)[:, 0]  # (1, H, W)
    step_noise = common.interleaved_noise(w, h, dev)[:, 0].transpose(-1, -2).contiguous()
    fade = max(p.falloff * radius, 1e-6)

    occluded = torch.zeros(b, h, w, device=dev)
    total = torch.zeros(b, h, w, device=dev)
    for i in range(p.slices):
        # --- the slice: the plane through V that the screen line along phi back-projects to
        phi = (i + slice_noise) * (math.pi / p.slices)
        d = torch.stack([torch.cos(phi), torch.sin(phi)], 1)  # (1, 2, H, W) screen direction
        Dx, Dy = d[:, 0] / fx, d[:, 1] / fy  # (B, H, W) camera-space direction of the line
        D = torch.stack([Dx, Dy, torch.zeros_like(Dx)], 1)
        T = normalize(D - dot(D, V)[:, None] * V)  # in-slice, orthogonal to V, towards +d
        A = cross(T, V)  # slice-plane normal
        Np = N - dot(N, A)[:, None] * A
        Np_len = norm(Np)
        n = torch.atan2(dot(Np, T), dot(Np, V))  # (B, H, W) in (-pi/2, pi/2)

        # --- horizons, as elevations beta above the tangent line on each side (0: none).
        # A sample snaps to a pixel centre, slightly off the slice plane, so its angle to V
        # would misplace a flat neighbour; its elevation over the tangent plane does not.
        beta = [torch.zeros(b, h, w, device=dev), torch.zeros(b, h, w, device=dev)]
        for j in range(p.steps):
            t = (j + step_noise) / p.steps
            offset = rs * t**p.power + 1.0  # at least one pixel away from the centre
            for side, sign in enumerate((1.0, -1.0)):
                delta, r, valid = march(G, xy + sign * offset[:, None] * d, Ps)
                # in the slice, sin(elevation) = cos(angle to Np) / |Np|
                e = torch.asin((dot(delta, N) / (r * Np_len).clamp_min(1e-6)).clamp(-1, 1))
                weight = ((radius - r) / fade).clamp(0, 1) * valid
                beta[side] = torch.maximum(beta[side], e * weight)
        tangent = (n - math.pi / 2, n + math.pi / 2)
        h0 = torch.maximum(tangent[0] + beta[1], tangent[0]).clamp_max(0)
        h1 = torch.minimum(tangent[1] - beta[0], tangent[1]).clamp_min(0)

        # --- occluded share between tangent and horizon, of the whole unoccluded slice; kept
        # as a difference of one expression so that no horizon gives exactly no occlusion
        if weighting == "cosine":
            occluded += Np_len * (arc(tangent[0], n) - arc(h0, n) + arc(tangent[1], n) - arc(h1, n))
            total += Np_len * (torch.cos(n) + n * torch.sin(n))
        else:
            occluded += (
                torch.cos(h0) - torch.cos(tangent[0]) + torch.cos(h1) - torch.cos(tangent[1])
            )
            total += 2
    ao = torch.where(total > 1e-6, 1 - occluded / total.clamp_min(1e-6), 1.0).clamp(0, 1)
    ao = common.depth_aware_blur(ao[:, None], Ps, N, mask, p.blur)
    return torch.where(mask, ao, torch.ones_like(ao))


SPEC = BaselineSpec(
    name="gtao",
    effect="ao",
    citation="Jimenez, Wu, Pesce, Jarabo 2016, Practical Realtime Strategies for Accurate "
    "Indirect Occlusion (GTAO)",
    description="horizon search in screen-space slices, visibility between horizons in closed form",
    params=GTAOParams,
    shade=shade,
    reads=("Ns", "Ps", "mask"),
    presets={"high": {"slices": 8, "steps": 16}, "raw": {"blur": 0}},
    ladder=(  # the cheapest rungs trade the blur for time, so a CPU network's time can be met
        {"slices": 1, "steps": 2, "blur": 0},
        {"slices": 1, "steps": 2, "blur": 1},
        {"slices": 1, "steps": 2},
        {"slices": 1, "steps": 4},
        {"slices": 2, "steps": 4},
        {"slices": 2, "steps": 8},
        {"slices": 4, "steps": 8},
        {"slices": 4, "steps": 16},
        {"slices": 8, "steps": 16},
        {"slices": 8, "steps": 32},
    ),
)
