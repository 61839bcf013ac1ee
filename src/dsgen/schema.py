"""The one table of per-pixel buffers: names, channels, EXR channel names and frames.

Writer, reader, loader, previews and tests all read this table; nothing else spells channel names.
"""

from __future__ import annotations

from dataclasses import dataclass

SPLITS = ("train", "val", "test")
"""A data set's splits, in the order its manifest lists them."""

_XYZ = ("X", "Y", "Z")
_RGB = ("R", "G", "B")
"""Component letters keep their EXR meaning: R G B for colours, X Y Z for vectors, A for alpha
alone; a buffer that is neither uses words (F.dir, F.len), and no one-channel buffer is named
by a colour letter (B's channel is B.coc)."""


@dataclass(frozen=True)
class Buffer:
    """One per-pixel buffer: its name, EXR channel suffixes, coordinate frame and meaning."""

    name: str
    suffixes: tuple[str, ...]
    frame: str
    """What augmentation does: 'camera' 3-vectors turn with the image, 'image' motion turns too,
    'world', 'scalar', 'material', 'radiance' and 'none' stay as they are."""
    meaning: str
    filled_by: str = "attributes"
    """'attributes' (the attribute pass writes it) or 'effect' (the effects listing it fill it)."""
    display: str = "as-is"
    """How a preview shows it (`preview.RULES`): 'unit-vector', 'min-max', 'coc', 'coc-radius',
    'motion', 'gamma', 'log:LO:HI', 'tonemap' or 'as-is'."""
    valid: str = "any"
    """What verify requires of it on surface pixels (`datasets.check_sample`): 'unit' (length
    1), 'positive', 'binary' (0 or 1, every pixel), 'unit-interval' ([0, 1], every pixel),
    'non-negative' (every pixel) or 'any'; every buffer must be finite."""
    layer: bool = True
    """EXR channels are `<name>.<suffix>` (a layer; one-channel buffers: the name alone); False:
    the suffixes are the channel names (references: top-level R, G, B or Y, which every EXR
    reader shows as the image)."""

    @property
    def colour(self) -> bool:
        """A colour buffer: a mono network sees one of its channels at a time, and input
        conditioning leaves it in the output's units."""
        return self.channels == 3 and self.frame in ("radiance", "material")

    @property
    def channels(self) -> int:
        return len(self.suffixes)

    @property
    def exr_channels(self) -> list[str]:
        """EXR channel names, e.g. ['Ps.X', 'Ps.Y', 'Ps.Z']; one-channel buffers use their name,
        references their suffixes (['R', 'G', 'B'], ['Y'])."""
        if not self.layer:
            return list(self.suffixes)
        if self.suffixes == ("",):
            return [self.name]
        return [f"{self.name}.{s}" for s in self.suffixes]


ATTRIBUTES: dict[str, Buffer] = {
    b.name: b
    for b in (
        Buffer(
            "Ps", _XYZ, "camera", "camera-space position (OpenCV: x right, y down, z forward)",
            display="min-max",
        ),
        Buffer(
            "Ns", _XYZ, "camera", "camera-space unit shading normal, facing the camera",
            display="unit-vector", valid="unit",
        ),
        Buffer(
            "Nw", _XYZ, "world", "world-space unit shading normal, facing the camera",
            display="unit-vector", valid="unit",
        ),
        Buffer(
            "Ds", ("",), "scalar", "camera-space depth Ps.z", display="min-max", valid="positive"
        ),
        Buffer(
            "Dfocal", ("",), "scalar", "(Ds - F) / Ds, F the focus distance", "effect",
            display="min-max",
        ),
        Buffer(
            "B", ("coc",), "scalar", "CoC radius in pixels of a point at infinity", "effect",
            display="coc-radius",
        ),
        Buffer(
            "DfocalB", ("",), "scalar", "Dfocal * B: signed CoC radius, pixels", "effect",
            display="coc",
        ),
        Buffer(
            "Cw", _XYZ, "world", "world-space unit direction from the surface to the camera",
            display="unit-vector", valid="unit",
        ),
        Buffer("Rdiff", _RGB, "material", "Phong diffuse colour (textured)", display="gamma"),
        Buffer("Rspec", _RGB, "material", "Phong specular colour", display="gamma"),
        Buffer("Rgloss", ("",), "material", "Phong glossiness exponent", display="log:1:512"),
        Buffer(
            "Rscatt", _RGB, "material", "mean free path per colour channel, metres",
            display="log:0.001:0.3",
        ),
        Buffer(
            "L", _RGB, "radiance", "direct light: Phong, point light, hard shadows",
            display="tonemap",
        ),
        Buffer("Ldiff", _RGB, "radiance", "diffuse-only direct light", display="tonemap"),
        Buffer(
            "F", ("dir", "len"), "image", "motion: direction in [0, pi) and length in pixels",
            "effect",
            display="motion",
        ),
        Buffer(
            "mask", ("",), "none", "1 where a surface was hit, 0 on background", valid="binary"
        ),
    )
}  # fmt: skip

REFERENCES: dict[str, Buffer] = {
    b.name: b
    for b in (
        Buffer(
            "AO", ("Y",), "none", "ambient occlusion in [0, 1]; 1 on background", "effect",
            valid="unit-interval", layer=False,
        ),
        Buffer(
            "RGB", _RGB, "radiance", "colour reference image", "effect", display="tonemap",
            valid="non-negative", layer=False,
        ),
    )
}  # fmt: skip


STDERR: dict[str, Buffer] = {
    name: b
    for name, b in (
        (
            "AO",
            Buffer(
                "stderr", ("Y",), "none", "standard error of the AO reference (`--noise`)",
                "effect", valid="non-negative",
            ),
        ),
        (
            "RGB",
            Buffer(
                "stderr", _RGB, "radiance", "standard error of the reference per colour channel "
                "(`--noise`)", "effect", display="tonemap", valid="non-negative",
            ),
        ),
    )
}  # fmt: skip
"""Per reference: the buffer of its pixels' standard errors, stored beside it in ref.exr as a
layer (`stderr.Y`, `stderr.R` ...), so readers of the reference see the image as before."""


def get_attribute(name: str) -> Buffer:
    """The buffer called `name`; unknown names raise a ValueError that lists the known ones."""
    if name not in ATTRIBUTES:
        raise ValueError(f"unknown attribute {name!r}; known: {', '.join(ATTRIBUTES)}")
    return ATTRIBUTES[name]
