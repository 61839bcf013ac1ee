"""Materials at surface hits: dsgen's per-view tables, looked up per hit by object index, and
the `MaterialAt` functions every estimator takes (so that the same kernel also runs on a
Mitsuba scene's own BSDFs, `render/mitsuba_scene.py`)."""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass

import drjit as dr
import mitsuba as mi
import numpy as np

from dsgen.render import jit
from dsgen.scene.model import Material, SceneObject


@dataclass
class SurfaceMaterial:
    """Material parameters at a batch of surface points (drjit arrays)."""

    rdiff: mi.Color3f
    rspec: mi.Color3f
    rgloss: mi.Float
    rscatt: mi.Color3f


MaterialAt = Callable[[mi.SurfaceInteraction3f, mi.Bool], SurfaceMaterial]
"""(hits, active) -> the material at each hit."""


class TexturePool:
    """The texture pool as one flat device array of T square S x S RGBA layers, looked up
    bilinearly and repeating in u and v within a layer (4 texels: a 3D texture at a layer's
    centre reads 8, half of them with weight 0)."""

    def __init__(self, pool: np.ndarray):
        self.count = len(pool)
        data = pool if len(pool) else np.ones((1, 1, 1, 3), np.float32)
        self.size = data.shape[1]
        if data.shape[2] != self.size:
            raise ValueError(f"pool textures must be square, got {data.shape[1:3]}")
        # RGBA texels (alpha unused), one packet load each where RGB took three gathers: gi
        # 6 % faster, side by side, once the packets sat on 64-byte boundaries (`jit.floats`).
        self.data = jit.floats(np.concatenate([data, np.zeros_like(data[..., :1])], axis=-1))

    def eval(self, layer: mi.Float, uv: mi.Point2f, active: mi.Bool) -> mi.Color3f:
        """Bilinear colour of layer `layer` at uv (texel centres at (k + 0.5) / S, as Dr.Jit's
        textures place them); uv.x runs along a row, uv.y down the rows."""
        s = self.size
        x, y = uv.x * s - 0.5, uv.y * s - 0.5
        x0, y0 = dr.floor(x), dr.floor(y)
        fx, fy = x - x0, y - y0
        j0, i0 = wrap(x0, s), wrap(y0, s)
        j1, i1 = dr.select(j0 + 1 == s, 0, j0 + 1), dr.select(i0 + 1 == s, 0, i0 + 1)
        base = mi.UInt32(layer) * (s * s)

        def texel(i, j):
            k = base + i * s + j
            r, g, b, _ = dr.gather(mi.ArrayXf, self.data, k, active, shape=(4, dr.width(k)))
            return mi.Color3f(r, g, b)

        top = texel(i0, j0) * (1 - fx) + texel(i0, j1) * fx
        bottom = texel(i1, j0) * (1 - fx) + texel(i1, j1) * fx
        return top * (1 - fy) + bottom * fy


def wrap(x: mi.Float, size: int) -> mi.UInt32:
    """Integer texel coordinate x (any sign) repeated into [0, size)."""
    k = mi.Int32(x) % size
    return mi.UInt32(dr.select(k < 0, k + size, k))


def box_uv(p: mi.Point3f, n: mi.Normal3f, origin: mi.Point3f, tile: mi.Float) -> mi.Point2f:
    """Box mapping: project onto the axis plane the geometric normal is closest to, in tiles."""
    q = (p - origin) / tile
    a = dr.abs(n)
    use_x = (a.x >= a.y) & (a.x >= a.z)
    use_y = ~use_x & (a.y >= a.z)
    return dr.select(
        use_x, mi.Point2f(q.z, q.y), dr.select(use_y, mi.Point2f(q.x, q.z), mi.Point2f(q.x, q.y))
    )


class AssetTextures:
    """The base-colour images of a scene's objects with texture = "asset": one bilinear,
    repeating device texture per distinct image, looked up through each hit's UVs."""

    def __init__(self, objects: list[SceneObject]):
        self.textures: list[mi.Texture2f] = []
        seen: dict[str, int] = {}
        index = []
        for o in objects:
            if o.texture_mode != "asset":
                index.append(-1)
                continue
            asset = o.asset_texture()
            if asset.sha256 not in seen:
                seen[asset.sha256] = len(self.textures)
                self.textures.append(
                    mi.Texture2f(
                        mi.TensorXf(np.ascontiguousarray(asset.image, np.float32)),
                        use_accel=False,
                        filter_mode=dr.FilterMode.Linear,
                        wrap_mode=dr.WrapMode.Repeat,
                    )
                )
            index.append(seen[asset.sha256])
        self.index = mi.Int32(np.array(index, np.int32))

    def apply(self, obj: mi.UInt32, uv: mi.Point2f, rdiff: mi.Color3f, active: mi.Bool):
        """`rdiff` times each hit's texture at its UV (v up: row 0 of an image is v = 1)."""
        layer = dr.gather(mi.Int32, self.index, obj, active)
        st = mi.Point2f(uv.x, 1.0 - uv.y)
        for k, texture in enumerate(self.textures):
            on = active & (layer == k)
            rdiff = dr.select(on, rdiff * mi.Color3f(texture.eval(st, on)), rdiff)
        return rdiff


class MaterialTable:
    """One view's materials as device arrays indexed by object."""

    def __init__(
        self,
        materials: list[Material],
        origins: mi.Point3f,
        textures: TexturePool,
        assets: AssetTextures | None = None,
    ):
        def col(name):
            return mi.Color3f(np.array([getattr(m, name) for m in materials], np.float32).T)

        def scalar(name, dtype=np.float32):
            return mi.Float(np.array([getattr(m, name) for m in materials], dtype))

        self.rdiff, self.rspec, self.rscatt = col("rdiff"), col("rspec"), col("rscatt")
        self.rgloss, self.tile, self.texture = scalar("rgloss"), scalar("tile"), scalar("texture")
        if textures.count == 0 and any(m.texture >= 0 for m in materials):
            raise ValueError("materials use textures but the texture pool is empty")
        self.origins = origins
        self.textures = textures
        self.assets = assets

    def moved(self, origins: mi.Point3f) -> MaterialTable:
        """The same materials on objects whose texture origins moved (textures move along)."""
        table = copy.copy(self)
        table.origins = origins
        return table

    def lookup(
        self,
        obj: mi.UInt32,
        p: mi.Point3f,
        n: mi.Normal3f,
        active: mi.Bool,
        uv: mi.Point2f | None = None,
    ) -> SurfaceMaterial:
        """Material at surface points `p` with geometric normals `n` and texture coordinates
        `uv` on objects `obj`: pool textures box-mapped, asset textures through the UVs."""
        rdiff = dr.gather(mi.Color3f, self.rdiff, obj, active)
        layer = dr.gather(mi.Float, self.texture, obj, active)
        textured = active & (layer >= 0)
        origin = dr.gather(mi.Point3f, self.origins, obj, textured)
        asset_uv = uv
        uv = box_uv(p, n, origin, dr.gather(mi.Float, self.tile, obj, textured))
        rdiff = dr.select(textured, rdiff * self.textures.eval(layer, uv, textured), rdiff)
        if self.assets is not None and asset_uv is not None:
            rdiff = self.assets.apply(obj, asset_uv, rdiff, active)
        return SurfaceMaterial(
            rdiff,
            dr.gather(mi.Color3f, self.rspec, obj, active),
            dr.gather(mi.Float, self.rgloss, obj, active),
            dr.gather(mi.Color3f, self.rscatt, obj, active),
        )


def view_materials(rs, table: MaterialTable) -> MaterialAt:
    """The MaterialAt of a dsgen view: its table, by the object index of each hit of `rs`."""

    def at(si: mi.SurfaceInteraction3f, active: mi.Bool) -> SurfaceMaterial:
        return table.lookup(rs.object_index(si), si.p, si.n, active, si.uv)

    return at
