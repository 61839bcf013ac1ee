"""dsgen's AO against Blender Cycles' AO pass on the same frame, side by side in one run; skips
itself where no `blender` is on PATH (Debian: `apt-get install blender`).

A built-in scene is exported to OBJ (world coordinates, with its vertex normals) and rendered by
Cycles on the CPU from dsgen's camera, 256 x 256, 64 spp, with the AO pass on and AO distance
1 m (Cycles' AO pass is cosine weighted with a hard distance cut-off, like dsgen's); no lights
and no bounces, so that the frame is the AO pass's work. Blender's time is the fastest of 3
`bpy.ops.render.render()` calls after a warm-up, with persistent data (the BVH kept, as for a
sequence of views), timed inside Blender; dsgen's is the fastest of 5 views (attribute pass +
AO reference, what `dsgen render` does per view before storing it). The two AO images' means
over the pixels both see are printed as a check that both render the same frame. Then the
same at equal noise: each renderer's RMSE against its own 4096-spp frame, Cycles at 64 spp and
dsgen at 8 to 64 spp, and the time ratio at the fewest dsgen spp that reach Cycles' error.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from bench_ao import best_of, header

from dsgen import backend

SIZE, SPP, DISTANCE = 256, 64, 1.0
CONVERGED = 4096
"""spp of each renderer's converged frame: each error is against its own renderer's."""
DSGEN_SPPS = (8, 16, 32, 64)
"""dsgen's spp for the error-and-time table, to find where it meets Cycles' 64-spp error."""
SCENE = "courtyard"

BLENDER_SCRIPT = """
import json, sys, time
import bpy
job = json.loads(open(sys.argv[sys.argv.index("--") + 1]).read())
bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.wm.obj_import(filepath=job["obj"], forward_axis="Y", up_axis="Z")  # coordinates as is
scene = bpy.context.scene
data = bpy.data.cameras.new("cam")
data.sensor_fit = "HORIZONTAL"
data.angle = job["fov_rad"]
data.clip_start = 1e-3
cam = bpy.data.objects.new("cam", data)
scene.collection.objects.link(cam)
cam.matrix_world = [list(row) for row in zip(*job["matrix"])]  # Blender wants columns
scene.camera = cam
world = bpy.data.worlds.new("world")
world.color = (0.0, 0.0, 0.0)
world.light_settings.distance = job["distance"]
scene.world = world
scene.render.engine = "CYCLES"
scene.render.resolution_x = scene.render.resolution_y = job["size"]
scene.render.resolution_percentage = 100
scene.render.threads_mode = "FIXED"
scene.render.threads = job["threads"]
scene.render.use_persistent_data = True
cy = scene.cycles
cy.device = "CPU"
cy.samples = job["spp"]
cy.use_adaptive_sampling = False
cy.use_denoising = False
cy.max_bounces = 0
cy.pixel_filter_type = "BOX"
cy.filter_width = 1.0
layer = scene.view_layers[0]
layer.use_pass_ambient_occlusion = True
scene.render.image_settings.file_format = "OPEN_EXR_MULTILAYER"
scene.render.image_settings.color_depth = "32"
scene.render.filepath = job["exr"]
bpy.ops.render.render(write_still=True)  # warm-up (kernels, BVH) and the image to compare
times = []
for _ in range(3):
    t = time.perf_counter()
    bpy.ops.render.render()
    times.append(time.perf_counter() - t)
cy.samples = job["converged_spp"]  # Cycles' own converged frame, for its error
scene.render.filepath = job["converged_exr"]
bpy.ops.render.render(write_still=True)
pattern = getattr(cy, "sampling_pattern", "?")
print("DSGEN_BLENDER " + json.dumps(
    {"seconds": min(times), "version": bpy.app.version_string, "pattern": pattern}
))
"""


def write_obj(path: Path, scene) -> None:
    """The scene's objects as OBJ objects in world coordinates: smooth ones with their vertex
    normals (Blender imports them as custom normals), flat ones without (Blender shades those
    flat, as dsgen does)."""
    lines, v0, n0 = [], 1, 1  # OBJ indices count from 1 over the whole file
    for o in scene.objects:
        lines.append(f"o {o.name}")
        lines += [f"v {x:.7g} {y:.7g} {z:.7g}" for x, y, z in o.vertices]
        if o.normals is not None:
            lines += [f"vn {x:.7g} {y:.7g} {z:.7g}" for x, y, z in o.normals]
        for face in o.faces:
            refs = [f"{i + v0}//{i + n0}" if o.normals is not None else str(i + v0) for i in face]
            lines.append("f " + " ".join(refs))
        v0 += len(o.vertices)
        n0 += 0 if o.normals is None else len(o.normals)
    path.write_text("\n".join(lines) + "\n")


def blender_ao(blender: str, view, scene, folder: Path):
    """(seconds per frame, Blender's version and sampling pattern, (H, W) AO pass at SPP and at
    CONVERGED spp) of Cycles on dsgen's view."""
    import drjit as dr
    import OpenEXR

    write_obj(folder / "scene.obj", scene)
    flip = np.diag([1.0, -1.0, -1.0, 1.0])  # OpenCV camera axes to Blender's (y up, looks -z)
    job = {
        "obj": str(folder / "scene.obj"),
        "exr": str(folder / "ao.exr"),
        "converged_exr": str(folder / "converged.exr"),
        "converged_spp": CONVERGED,
        "matrix": (view.camera.to_world @ flip).tolist(),
        "fov_rad": float(np.radians(view.camera.fov_deg)),
        "size": SIZE,
        "spp": SPP,
        "distance": DISTANCE,
        "threads": dr.thread_count(),
    }
    (folder / "job.json").write_text(json.dumps(job))
    (folder / "ao.py").write_text(BLENDER_SCRIPT)
    script, args = str(folder / "ao.py"), str(folder / "job.json")
    command = [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", script]
    done = subprocess.run([*command, "--", args], capture_output=True, text=True, timeout=3600)
    line = next((s for s in done.stdout.splitlines() if s.startswith("DSGEN_BLENDER ")), None)
    if done.returncode != 0 or line is None:
        sys.exit(f"bench_blender: Blender failed:\n{done.stdout[-2000:]}\n{done.stderr[-2000:]}")
    result = json.loads(line.split(" ", 1)[1])
    frames = []
    for path in (job["exr"], job["converged_exr"]):
        with OpenEXR.File(path) as exr:
            ao = next(c for name, c in exr.channels().items() if name.endswith(".AO"))
            frames.append(np.asarray(ao.pixels)[..., 0])
    label = f"{result['version']}, sampling pattern {result['pattern']}"
    return result["seconds"], label, frames[0], frames[1]


def main() -> None:
    blender = shutil.which("blender")
    if blender is None:
        print("bench_blender: skipped, no `blender` on PATH (Debian: apt-get install blender)")
        return
    backend.variant()
    from dsgen.effects.ao import AOParams, make_renderer
    from dsgen.effects.base import ViewContext
    from dsgen.render.attributes import render_attributes
    from dsgen.render.geometry import RenderScene
    from dsgen.render.materials import MaterialTable, TexturePool
    from dsgen.scene import recipe, textures
    from dsgen.views import SurfaceSampler, ViewConfig, sample_view

    header(f"bench_blender: dsgen AO vs Blender Cycles' AO pass, {SCENE} {SIZE} x {SIZE}")
    scene = recipe.load(recipe.builtin_recipes()[SCENE])
    rs = RenderScene(scene)
    pool = TexturePool(textures.procedural_pool(8))
    cfg = ViewConfig(width=SIZE, height=SIZE, textures=8)
    view = sample_view(scene, 0, 0, cfg, rs.probe, SurfaceSampler(scene))
    table = MaterialTable(view.materials, rs.origins, pool, rs.assets)
    render_ao = make_renderer(AOParams(radius=DISTANCE))

    def dsgen_view(spp=SPP):
        attrs = render_attributes(rs, view.camera, view.light, table)
        ctx = ViewContext(rs, view, table, attrs, spp, np.random.default_rng(0))
        return attrs, render_ao(ctx)

    t_dsgen = best_of(dsgen_view)
    attrs, out = dsgen_view()
    with tempfile.TemporaryDirectory() as tmp:
        t_blender, version, ao_blender, converged = blender_ao(blender, view, scene, Path(tmp))
    seen = attrs["mask"][..., 0] > 0
    ours = out.reference[..., 0]
    print(f"# blender {version}, Cycles on the CPU, {SPP} spp, AO distance {DISTANCE} m")
    for label, t, unit in (
        ("dsgen AO view (attribute pass + reference)", t_dsgen, "views/s"),
        ("Blender Cycles frame with the AO pass", t_blender, "frames/s"),
    ):
        print(f"{label:<44}{t:8.3f} s  {1 / t:7.2f} {unit}")
    print(f"ratio dsgen views/s / Blender frames/s       {t_blender / t_dsgen:8.2f}")
    dsgen_mean, blender_mean = ours[seen].mean(), ao_blender[seen].mean()
    print(f"mean AO over surface pixels: dsgen {dsgen_mean:.4f}, Blender {blender_mean:.4f}")
    equal_noise(dsgen_view, seen, t_blender, rmse(ao_blender, converged, seen))


def rmse(image: np.ndarray, truth: np.ndarray, seen: np.ndarray) -> float:
    return float(np.sqrt(np.mean((image[seen] - truth[seen]) ** 2)))


def equal_noise(dsgen_view, seen: np.ndarray, t_blender: float, blender_error: float) -> None:
    """dsgen's error (against its own CONVERGED-spp frame) and seconds per view at DSGEN_SPPS,
    beside Cycles' error at SPP, and the time ratio at the fewest spp that reach Cycles' error."""
    truth = dsgen_view(CONVERGED)[1].reference[..., 0]
    print(f"## equal noise: RMSE over surface pixels against each renderer's {CONVERGED} spp")
    print(f"Blender Cycles, {SPP} spp: RMSE {blender_error:.4f}, {t_blender:.3f} s")
    met = None
    for spp in DSGEN_SPPS:
        error = rmse(dsgen_view(spp)[1].reference[..., 0], truth, seen)
        seconds = best_of(lambda s=spp: dsgen_view(s))
        print(f"dsgen, {spp:>3} spp: RMSE {error:.4f}, {seconds:.3f} s a view")
        if met is None and error <= blender_error:
            met = (spp, seconds)
    if met is None:
        print(f"dsgen does not reach Cycles' {SPP}-spp error at {DSGEN_SPPS[-1]} spp")
    else:
        print(f"at equal noise (dsgen {met[0]} spp, Cycles {SPP}): {t_blender / met[1]:.2f}x")


if __name__ == "__main__":
    main()
