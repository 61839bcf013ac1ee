"""The shape of dsgen's reference integrators: a radiance kernel run on a Mitsuba scene's own
BSDFs and point light (`mitsuba_scene`), the kernel `dsgen render` runs on its views."""

from __future__ import annotations

import mitsuba as mi

from dsgen.render.shading import primary_hit


class ReferenceIntegrator(mi.SamplingIntegrator):
    """A SamplingIntegrator whose `sample` is the radiance of the subclass's `kernel(scene) ->
    Radiance`, both stages on each sample's own ray."""

    def check(self, scene: mi.Scene, sensor: mi.Sensor) -> None:
        """Refuse, with the plugin's ValueError, a scene the kernel cannot read (no point light,
        a BSDF it cannot map): what `render` would fail on, found before it starts."""
        self.kernel(scene)

    def sample(self, scene, sampler, ray, medium=None, active=True):
        ray = mi.Ray3f(ray)
        value = self.kernel(scene)(ray, primary_hit(scene, ray), sampler)
        return mi.Spectrum(value), mi.Bool(active), []


def positive(props: mi.Properties, name: str, default: float, plugin: str) -> float:
    """A float property that must be > 0, refused with the plugin's name."""
    value = float(props.get(name, default))
    if not value > 0:
        raise ValueError(f"{plugin}: {name} must be > 0, got {value}")
    return value
