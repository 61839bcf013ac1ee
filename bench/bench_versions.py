"""This tree's reference times against another git revision's, per effect, in paired calls.

Two resident processes, one importing each tree's `dsgen`, render the same courtyard view
(256 x 256) in turn, in ABBA order, so that each after/before ratio compares two calls made
seconds apart. It prints both trees' fastest call and the median and quartiles of the paired
ratios. Fastest-of runs of one tree after the other swung by up to 50 % on a shared 2-core VM,
more than the changes they were to measure; the paired ratios stayed within a few percent.

    python bench/bench_versions.py [REV] [--pairs N] [--effects ao,do,...]

REV defaults to 37efc90^, the tree before the references were rebuilt around shared primary
hits (issue 17); the worker uses only calls that tree already had. Both trees render this
tree's scenes and maps. Skips itself outside a git checkout that holds REV.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from io import BytesIO
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPP = {"ao": 64, "do": 256, "gi": 256, "ibl": 256, "mb": 256, "dof": 256, "aa": 64, "multi": 256}


def worker(effects: list[str]) -> None:
    """Render each effect once to compile it, say "ready", then time one view per stdin line."""
    import numpy as np
    from bench_ao import courtyard_view

    from dsgen import backend

    backend.variant()
    from dsgen.effects import EFFECTS
    from dsgen.effects.base import ViewContext, make_params

    rs, view, table, attrs = courtyard_view()
    calls = {}
    for name in effects:
        spec = EFFECTS[name]
        render = spec.make_renderer(make_params(spec, {}))
        ctx = ViewContext(rs, view, table, attrs, SPP[name], np.random.default_rng(0))
        render(ctx)
        calls[name] = (render, ctx)
    print("ready", flush=True)
    for line in sys.stdin:
        render, ctx = calls[line.strip()]
        start = time.perf_counter()
        render(ctx)
        print(time.perf_counter() - start, flush=True)


def export(rev: str, into: Path) -> bool:
    """Write REV's src/ into `into`; False where this is no git checkout holding REV."""
    got = subprocess.run(
        ["git", "-C", str(ROOT), "archive", rev, "src"], capture_output=True, check=False
    )
    if got.returncode != 0:
        return False
    with tarfile.open(fileobj=BytesIO(got.stdout)) as archive:
        archive.extractall(into, filter="data")
    return True


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rev", nargs="?", default="37efc90^")
    parser.add_argument("--pairs", type=int, default=8)
    parser.add_argument("--effects", default=",".join(SPP))
    args = parser.parse_args()
    effects = args.effects.split(",")
    unknown = [e for e in effects if e not in SPP]
    if unknown:
        sys.stderr.write(
            f"bench_versions: unknown effect {unknown[0]!r} in --effects; expected some of "
            f"{','.join(SPP)}\n"
        )
        sys.exit(2)
    if args.pairs < 2:
        sys.stderr.write(f"bench_versions: --pairs {args.pairs}; expected at least 2\n")
        sys.exit(2)
    with tempfile.TemporaryDirectory() as tmp:
        if not export(args.rev, Path(tmp)):
            print(f"# bench_versions: skipped, no git checkout here holds {args.rev}")
            return
        from bench_ao import header

        header(f"bench_versions: references, this tree vs {args.rev}, courtyard 256 x 256")
        env = dict(os.environ, DSGEN_SCENES=str(ROOT / "scenes"))
        env["DSGEN_ENVMAPS"] = str(ROOT / "textures" / "env")
        trees = {"before": Path(tmp) / "src", "after": ROOT / "src"}
        procs = {
            side: subprocess.Popen(
                [sys.executable, __file__, "--worker", ",".join(effects)],
                stdin=subprocess.PIPE,
                stdout=subprocess.PIPE,
                text=True,
                env=dict(env, PYTHONPATH=str(src)),
            )
            for side, src in trees.items()
        }
        for proc in procs.values():
            assert proc.stdin is not None and proc.stdout is not None
            while proc.stdout.readline().strip() != "ready":
                if proc.poll() is not None:
                    sys.exit(f"bench_versions: a worker failed (exit {proc.returncode})")

        def call(side: str, effect: str) -> float:
            stdin, stdout = procs[side].stdin, procs[side].stdout
            assert stdin is not None and stdout is not None
            stdin.write(effect + "\n")
            stdin.flush()
            return float(stdout.readline())

        print("effect  spp  before s  after s  after/before  paired median  quartiles")
        for effect in effects:
            times: dict[str, list[float]] = {"before": [], "after": []}
            for k in range(args.pairs):
                for side in ("before", "after") if k % 2 == 0 else ("after", "before"):
                    times[side].append(call(side, effect))
            ratios = [a / b for a, b in zip(times["after"], times["before"], strict=True)]
            low, _, high = statistics.quantiles(ratios, n=4)
            fastest = min(times["before"]), min(times["after"])
            print(
                f"{effect:<6} {SPP[effect]:>4} {fastest[0]:9.3f} {fastest[1]:8.3f} "
                f"{fastest[1] / fastest[0]:13.2f} {statistics.median(ratios):14.2f}"
                f"  {low:.2f} to {high:.2f}",
                flush=True,
            )
        for proc in procs.values():
            assert proc.stdin is not None
            proc.stdin.close()
            proc.wait()


if __name__ == "__main__":
    if sys.argv[1:2] == ["--worker"]:
        worker(sys.argv[2].split(","))
    else:
        main()
