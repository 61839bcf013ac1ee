"""The one table of per-pixel buffers: names, channels, EXR channel names and frames.

Writer, reader, loader, previews and tests all read this table; nothing else spells channel names.
"""

from __future__ import annotations

from dataclasses import dataclass

SPLITS = ("train", "val", "test")
"""A data set's splits, in the order its manifest lists them."""

_XYZ = ("X", "Y", "Z")
_RGB = ("R", "G", "B")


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

    @property
    def channels(self) -> int:
        return len(self.suffixes)

    @property
    def exr_channels(self) -> list[str]:
        """EXR channel names, e.g. ['Ps.X', 'Ps.Y', 'Ps.Z']; one-channel buffers use their name."""
        if self.suffixes == ("",):
            return [self.name]
        return [f"{self.name}.{s}" for s in self.suffixes]


ATTRIBUTES: dict[str, Buffer] = {
    b.name: b
    for b in (
        Buffer("Ps", _XYZ, "camera", "camera-space position (OpenCV: x right, y down, z forward)"),
        Buffer("Ns", _XYZ, "camera", "camera-space unit shading normal, facing the camera"),
        Buffer("Nw", _XYZ, "world", "world-space unit shading normal, facing the camera"),
        Buffer("Ds", ("",), "scalar", "camera-space depth Ps.z"),
        Buffer("Dfocal", ("",), "scalar", "(Ds - F) / Ds, F the focus distance", "effect"),
        Buffer("B", ("",), "scalar", "CoC radius in pixels of a point at infinity", "effect"),
        Buffer("DfocalB", ("",), "scalar", "Dfocal * B: signed CoC radius, pixels", "effect"),
        Buffer("Cw", _XYZ, "world", "world-space unit direction from the surface to the camera"),
        Buffer("Rdiff", _RGB, "material", "Phong diffuse colour (textured)"),
        Buffer("Rspec", _RGB, "material", "Phong specular colour"),
        Buffer("Rgloss", ("",), "material", "Phong glossiness exponent"),
        Buffer("Rscatt", _RGB, "material", "mean free path per colour channel, metres"),
        Buffer("L", _RGB, "radiance", "direct light: Phong, point light, hard shadows"),
        Buffer("Ldiff", _RGB, "radiance", "diffuse-only direct light"),
        Buffer(
            "F", ("A", "R"), "image", "motion: direction in [0, pi) and length in pixels", "effect"
        ),
        Buffer("mask", ("",), "none", "1 where a surface was hit, 0 on background"),
    )
}

REFERENCES: dict[str, Buffer] = {
    b.name: b
    for b in (
        Buffer("AO", ("",), "none", "ambient occlusion in [0, 1]; 1 on background", "effect"),
        Buffer("RGB", _RGB, "radiance", "colour reference image", "effect"),
    )
}


def get_attribute(name: str) -> Buffer:
    """The buffer called `name`; unknown names raise a ValueError that lists the known ones."""
    if name not in ATTRIBUTES:
        raise ValueError(f"unknown attribute {name!r}; known: {', '.join(ATTRIBUTES)}")
    return ATTRIBUTES[name]
