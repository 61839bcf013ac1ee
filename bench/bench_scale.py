"""Render throughput on this machine: one process (all threads) vs. --workers 2 (one thread
each) vs. a local Ray cluster with 2 CPUs, on the same tasks; ratios to the single process."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from bench_ao import SCENE, header

from dsgen import backend
from dsgen.pipeline.plan import RenderConfig

VIEWS = 48


def views_per_s(out: Path, **kwargs) -> float:
    from dsgen.pipeline.run import render_dataset

    cfg = RenderConfig(
        effect=kwargs.pop("effect"),
        scenes=(SCENE,),
        views=12,
        test_views=0,
        val_fraction=0.0,
        res=128,
        spp=kwargs.pop("spp"),
        shard_size=2,
    )
    t = time.perf_counter()
    report = render_dataset(cfg, out, show_progress=False, **kwargs)
    return report.views / (time.perf_counter() - t)


def main() -> None:
    import ray

    backend.variant()
    header("dsgen scale-out benchmark")
    print(
        f"\n## views/s, {VIEWS} views of courtyard at 128x128 ({VIEWS // 2} tasks), with start-up"
    )
    for effect, spp in (("ao", 64), ("dof", 256)):
        with tempfile.TemporaryDirectory() as name:
            tmp = Path(name)
            one = views_per_s(tmp / "one", effect=effect, spp=spp)
            two = views_per_s(tmp / "two", effect=effect, spp=spp, workers=2)
            ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
            try:
                on_ray = views_per_s(tmp / "ray", effect=effect, spp=spp, executor="ray")
            finally:
                ray.shutdown()
        print(
            f"{effect:<4} {spp:4d} spp  1 process {one:6.2f}   --workers 2 {two:6.2f} "
            f"({two / one:4.2f}x)   ray, 2 CPUs {on_ray:6.2f} ({on_ray / one:4.2f}x)"
        )


if __name__ == "__main__":
    main()
