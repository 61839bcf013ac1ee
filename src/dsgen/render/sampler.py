"""Per-pixel sample points: Owen-scrambled Sobol, padded and shuffled per dimension pair.

Each 2D draw of a sample takes Sobol's first two dimensions at a shuffled index and Owen
scrambles both (Burley 2020, "Practical Hash-based Owen Scrambling"; Cycles' and pbrt-v4's
padded design): a pixel's `spp` points form a (0, m, 2)-net in every pair it draws (spp = 2^m;
a subset of one otherwise), and the shuffle and the scrambles are hashed from (view seed,
pixel, draw), so pixels, draws, views and seeds are decorrelated. A point is a pure function of
(seed, pixel, sample index, draw): a pixel's samples can be split over any number of lanes in
any order, and each point is uniform on its own (any spp is unbiased).

Integers are kept bit-reversed (digit 1 of a fraction in bit 0) while scrambling: there the
Laine-Karras hash, whose output bit p depends on input bits <= p only, is a nested (Owen)
scramble, and Sobol's second dimension is a superset-parity transform of the index.
"""

from __future__ import annotations

from typing import Protocol

import drjit as dr
import mitsuba as mi

_GOLDEN = 0x9E3779B9
"""2^32 / golden ratio: steps between the hash inputs of consecutive draws."""


def mix(x: mi.UInt32) -> mi.UInt32:
    """A 32-bit integer hash with full avalanche (a murmur3-style finaliser). Never in place
    (`x ^= ...`): Dr.Jit's augmented assignments change the caller's array."""
    x = x ^ (x >> 16)
    x = x * 0x7FEB352D
    x = x ^ (x >> 15)
    x = x * 0x846CA68B
    return x ^ (x >> 16)


def laine_karras(x: mi.UInt32, seed: mi.UInt32) -> mi.UInt32:
    """Burley's Laine-Karras-style hash of a bit-reversed fraction: a nested scramble, since
    adding and xor-ing with even multiples only carry information towards higher bits."""
    x = x + seed
    x = x ^ (x * 0x6C50B47C)
    x = x ^ (x * 0xB82F1E52)
    x = x ^ (x * 0xC7AFE638)
    return x ^ (x * 0x8D22F6E6)


def sobol_dim1_reversed(i: mi.UInt32) -> mi.UInt32:
    """Sobol's second dimension (Pascal's matrix mod 2) of index i, bit-reversed: output bit r
    is the parity of the index bits n whose positions contain r's bits (Lucas' theorem)."""
    for shift, keep in ((1, 0x55555555), (2, 0x33333333), (4, 0x0F0F0F0F), (8, 0x00FF00FF)):
        i = i ^ ((i >> shift) & keep)
    return i ^ (i >> 16)


def to_unit(reversed_bits: mi.UInt32) -> mi.Float:
    """The fraction in [0, 1) whose digits are `reversed_bits` (digit 1 in bit 0), rounded down
    to float32's 24 bits so that it never reaches 1."""
    return mi.Float(dr.brev(reversed_bits) >> 8) * (1.0 / (1 << 24))


class Draws(Protocol):
    """What dsgen's kernels ask of a sampler (`mi.Sampler` and `Sobol` both answer)."""

    def next_1d(self, active: mi.Bool = True) -> mi.Float: ...

    def next_2d(self, active: mi.Bool = True) -> mi.Point2f: ...


class Sobol:
    """The draws of one sample per lane, in the order a kernel asks for them (the interface of
    `mi.Sampler` that dsgen's kernels use: `next_1d`, `next_2d`)."""

    def __init__(self, pixel_seed: mi.UInt32, index: mi.UInt32):
        self.pixel_seed = pixel_seed
        """`pixel_seed(seed, pixel)` of each lane's pixel."""
        self.index = index
        """Each lane's sample index within its pixel."""
        self.draw = 0
        """Draws so far (a trace-time count: each draw of a kernel is a dimension pair)."""

    def _next(self) -> tuple[mi.UInt32, mi.UInt32, mi.UInt32]:
        """(shuffled index, seeds of the two coordinates' scrambles) of the next draw. The
        shuffle is a nested scramble of the index with bit 0 its last digit, so that every bit
        of the shuffled index depends on all of the index's (with bit 0 its leading digit, the
        points' leading digits stayed alike in every draw: r = 0.75 between draws); for
        indices below 2^m it permutes [0, 2^m) and adds constant high bits, which a net
        ignores."""
        seed = mix(self.pixel_seed + ((self.draw + 1) * _GOLDEN & 0xFFFFFFFF))
        self.draw += 1
        shuffled = dr.brev(laine_karras(dr.brev(self.index), seed))
        return shuffled, seed * 0x9E3779B1, seed * 0x85EBCA77

    def next_1d(self, active: mi.Bool = True) -> mi.Float:
        j, seed_x, _ = self._next()
        return to_unit(laine_karras(j, seed_x))

    def next_2d(self, active: mi.Bool = True) -> mi.Point2f:
        j, seed_x, seed_y = self._next()
        x = to_unit(laine_karras(j, seed_x))
        return mi.Point2f(x, to_unit(laine_karras(sobol_dim1_reversed(j), seed_y)))


def pixel_seed(seed: mi.UInt32 | int, pixel: mi.UInt32) -> mi.UInt32:
    """Each pixel's scramble seed from a view's seed (opaque, so views share one kernel)."""
    view = mix(dr.opaque(mi.UInt32, int(seed) & 0xFFFFFFFF) ^ 0x2545F491)
    return mix(pixel ^ view)
