"""Table 1 at a profile, from the runs `make reproduce EFFECT=... PROFILE=...` left behind: per
effect the network (best.pt, chosen on val) and every same-time classic shader on the test
scenes and on the held-out set, their ms per 768 x 512 frame, the paper's values, the time from
the start of the reproduction to the first validation where the network beats the best
same-time shader on val; learning curves (val SSIM against steps and against training time,
the shaders' val SSIM as lines) and a quality-time plot (test SSIM against ms for every rung of
every ladder, and the network at each trained width). Writes results/table1-<profile>.md, .json
and the PNGs beside them, keeping the rows of effects whose runs are not here. Runs at other
widths are found as runs/<effect>-u0<N>, reruns of the row's recipe from other seeds as
runs/<effect>-s<N>."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import re
import shlex
import sys
from pathlib import Path

from bench_sampler import RESULTS, machine_header

from dsgen import threads
from dsgen.assess import timing
from dsgen.assess.baselines.base import Frame
from dsgen.assess.evaluate import Method, method, score_baseline
from dsgen.assess.report import PAPER, baseline_ms, cell, row
from dsgen.learn.config import pick_device
from dsgen.learn.loader import ShardDataset
from dsgen.learn.runs import Trained, load_model, read_config, read_metrics
from dsgen.storage import manifest

PRODUCTION = (
    "Published production costs, for scale (GPU shaders, not these torch ones on a CPU): XeGTAO "
    "High 0.56 ms at 1920 x 1080 on an RTX 2060 (Intel's XeGTAO README); the paper's networks "
    "ran 1.8 to 80 ms at 768 x 512 on a 2016 GPU (Table 1)."
)


def val_curve(rows: list[dict]) -> list[dict]:
    """Val rows of a run's metrics: step, training seconds (from the nearest train row when the
    val row predates recording it), SSIM = 1 - 2 DSSIM."""
    train_s = {r["step"]: r["train_s"] for r in rows if r["split"] == "train" and "train_s" in r}
    out = []
    for r in rows:
        if r["split"] != "val":
            continue
        near = min(train_s, key=lambda s: abs(s - r["step"]), default=None)
        seconds = r.get("train_s", train_s.get(near))
        out.append({"step": r["step"], "train_s": seconds, "ssim": 1 - 2 * r["dssim"]})
    return out


def precisions(rows: list[dict]) -> str | None:
    """The precisions a run's train rows record, in the order it ran them ('bf16 then fp32' for
    a run resumed on a CPU without BF16); None for a run from before rows recorded it."""
    ran = dict.fromkeys(r["precision"] for r in rows if r["split"] == "train" and "precision" in r)
    return " then ".join(ran) or None


def render_s(ds: Path) -> float:
    """Seconds the data set's views took to render (per-view times summed: no start-up)."""
    total = 0.0
    for path in (ds / "timing").rglob("*.json"):
        total += sum(sum(v.values()) for v in json.loads(path.read_text()).values())
    return total


def same_time_val(ds: Path, table: dict) -> dict[str, float]:
    """Each classic shader's val SSIM at the setting the same-time walk chose for it."""
    meta = manifest.read(ds)
    out = {}
    for name, chosen in table.get("same_time", {}).get("methods", {}).items():
        m = method(name, meta, chosen["params"])
        out[name] = score_baseline(ds, "val", m)["overall"][f"{name}_ssim"]
    return out


def quality_time(
    ds: Path, table: dict, nets: dict[str, Trained], reach: float, rounds: int, device: str
) -> tuple[dict[str, list[dict]], dict[str, float]]:
    """Every rung of every evaluated shader's ladder up to the first `reach` times the network's
    time, and the network at each width, timed side by side (interleaved rounds, medians) on a
    test view at 768 x 512; each rung scored on the test split. ({shader: [{params, ms, ssim}]},
    {run: ms})."""
    meta = manifest.read(ds)
    _, arrays, _, info = next(iter(ShardDataset(ds, "test", loop=False, shuffle=0).samples()))
    dev = pick_device(device)
    frame = timing.resize_frame(Frame.of([(arrays, info)], meta.config["params"], dev))
    fns = {
        f"net:{run}": timing.network_pass(n.model, n.layout.in_channels, n.layout.per_frame, dev)
        for run, n in nets.items()
    }
    budget = reach * timing.time_ms(next(iter(fns.values())), dev, repeats=1)
    rungs: dict[str, list[tuple[dict, Method]]] = {}
    for name in table.get("same_time", {}).get("methods", {}):
        base = method(name, meta)
        rungs[name] = []
        for rung in base.spec.ladder:
            m = Method(base.spec, dataclasses.replace(base.params, **rung))
            rungs[name].append((rung, m))
            fns[f"{name}:{len(rungs[name])}"] = functools.partial(m.spec.shade, frame, m.params)
            if timing.time_ms(fns[f"{name}:{len(rungs[name])}"], dev, repeats=1) > budget:
                break
    ms = timing.interleaved_ms(fns, dev, rounds)
    ladders = {
        name: [
            {
                "params": rung,
                "ms": ms[f"{name}:{i}"],
                "ssim": score_baseline(ds, "test", m, device=device)["overall"][f"{name}_ssim"],
            }
            for i, (rung, m) in enumerate(found, 1)
        ]
        for name, found in rungs.items()
    }
    return ladders, {run: ms[f"net:{run}"] for run in nets}


def named_runs(runs: Path, effect: str, suffix: str) -> list[Path]:
    """The effect's run folder and those named `<effect><suffix>` (a regex), not another
    effect's whose name starts alike (do and dof)."""
    pattern = re.compile(rf"{re.escape(effect)}({suffix})?")
    return sorted(p for p in runs.iterdir() if p.is_dir() and pattern.fullmatch(p.name))


def width_runs(runs: Path, effect: str) -> list[Path]:
    """The effect's run and its runs at other widths (`<effect>-u0<N>`)."""
    return named_runs(runs, effect, r"-u0\d+")


# Settings that leave what a run learns unchanged: a seed rerun may differ from its row's run
# in these (and its seed) only.
NOT_RECIPE = {"out", "seed", "threads", "device", "loader_workers", "cache_mb", "checkpoint_every"}


def seed_runs(runs: Path, effect: str) -> list[Path]:
    """The effect's evaluated run and its evaluated reruns from other seeds (`<effect>-s<N>`)."""
    return [p for p in named_runs(runs, effect, r"-s\d+") if (p / "eval-test.json").is_file()]


def recipe_difference(run: Path, other: Path) -> str | None:
    """The first training setting, other than the seed and the machine's, in which `other` was
    not trained as `run` was ('u0 4, the row's run 8'), or None."""
    a, b = dataclasses.asdict(read_config(run)), dataclasses.asdict(read_config(other))
    a["data"], b["data"] = Path(a["data"]).resolve(), Path(b["data"]).resolve()
    for key in a:
        if key not in NOT_RECIPE and a[key] != b.get(key):
            return f"{key} {b.get(key)}, the row's run {a[key]}"
    return None


def seed_scores(root: Path, effect: str) -> list[dict]:
    """Test and held-out SSIM of the row's run and of each rerun from another seed; exit 2 on a
    rerun trained with another recipe, whose spread would not be a seed's."""
    run, found = root / "runs" / effect, seed_runs(root / "runs", effect)
    for p in found:
        differs = recipe_difference(run, p) if p != run else None
        if differs:
            print(
                f"'{p}': trained with {differs}; expected the row's recipe with another --seed",
                file=sys.stderr,
            )
            sys.exit(2)
    scores = []
    for p in found:
        r = row(p)
        scores.append(
            {
                "run": p.name,
                "seed": read_config(p).seed,
                "ssim": r["ssim"],
                "holdout": None if r["holdout"] is None else r["holdout"][0],
            }
        )
    return scores


def effect_result(
    root: Path, effect: str, seeds: list[dict], reach: float, rounds: int, device: str
) -> dict:
    run, ds = root / "runs" / effect, root / effect
    table = json.loads((run / "eval-test.json").read_text())
    metrics = read_metrics(run)
    curve = val_curve(metrics)
    shaders = same_time_val(ds, table)
    best = max(shaders.values(), default=None)
    first = next((c for c in curve if best is not None and c["ssim"] > best), None)
    holdout = root / "holdout" / effect
    setup_s = render_s(ds) + (render_s(holdout) if holdout.is_dir() else 0.0)
    evaluated = [p for p in width_runs(root / "runs", effect) if (p / "eval-test.json").is_file()]
    nets = {p.name: load_model(p) for p in [run, *(p for p in evaluated if p != run)]}
    ladders, net_ms = quality_time(ds, table, nets, reach, rounds, device)
    widths = [
        {
            "run": name,
            "u0": net.cfg.u0,
            "ssim": json.loads((root / "runs" / name / "eval-test.json").read_text())["overall"][
                "ssim"
            ],
            "ms": net_ms[name],
        }
        for name, net in nets.items()
    ]
    cfg = read_config(run)
    return {
        "row": row(run),
        "trained": {
            "steps": cfg.steps,
            "threads": cfg.threads,
            "precision": precisions(metrics),
            "train_min": curve[-1]["train_s"] / 60 if curve and curve[-1]["train_s"] else None,
        },
        "curve": curve,
        "val_shaders": shaders,
        "time_to_shader_s": None if first is None else setup_s + first["train_s"],
        "render_s": setup_s,
        "first_win_step": None if first is None else first["step"],
        "ladders": ladders,
        "widths": widths,
        "seeds": seeds,
    }


def pictures(effect: str) -> tuple[str, str]:
    """File names of one effect's learning curves and quality-time plot."""
    return f"table1-{effect}-curves.png", f"table1-{effect}-quality-time.png"


def plots(effect: str, result: dict, out: Path) -> tuple[str, str]:
    """The learning curves and the quality-time plot of one effect, as PNGs in `out`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib import ticker

    curve = result["curve"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, label in ((axes[0], "step", "steps"), (axes[1], "train_s", "training minutes")):
        xs = [c[key] / (60 if key == "train_s" else 1) for c in curve]
        ax.plot(xs, [c["ssim"] for c in curve], "k-", label="network (val)")
        for i, (name, ssim) in enumerate(result["val_shaders"].items()):
            ax.axhline(ssim, ls="--", lw=1, color=f"C{i}", label=f"{name} (same time)")
        ax.set_xlabel(label)
        ax.set_ylabel("val SSIM")
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{effect}: learning curves")
    fig.tight_layout()
    curves, quality_time = pictures(effect)
    fig.savefig(out / curves, dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5.5, 3.8))
    for i, (name, points) in enumerate(result["ladders"].items()):
        points = sorted(points, key=lambda p: p["ms"])  # ladders are in setting order
        xs, ys = [p["ms"] for p in points], [p["ssim"] for p in points]
        ax.plot(xs, ys, "o-", color=f"C{i}", label=f"{name} (ladder)")
    nets = [w for w in result["widths"] if w["ms"] is not None]
    ax.plot([w["ms"] for w in nets], [w["ssim"] for w in nets], "k*", ms=10, label="network (u0)")
    for w in nets:
        ax.annotate(f"u0 {w['u0']}", (w["ms"], w["ssim"]), fontsize=7)
    ax.set_xscale("log")
    # Plain ms at 1, 2, 5 per decade (every mantissa where those leave under two labels): the
    # default labels every minor tick of a short decade.
    ax.xaxis.set_major_locator(ticker.LogLocator(subs=log_subs(*ax.get_xlim())))
    ax.xaxis.set_major_formatter(ticker.FuncFormatter(lambda v, _: f"{v:g}"))
    ax.xaxis.set_minor_formatter(ticker.NullFormatter())
    ax.set_xlabel("ms per 768 x 512 frame")
    ax.set_ylabel("test SSIM")
    ax.legend(fontsize=7)
    ax.set_title(f"{effect}: quality against time")
    fig.tight_layout()
    fig.savefig(out / quality_time, dpi=110)
    plt.close(fig)
    return curves, quality_time


def to_plot(rows: dict, fresh: dict, out: Path) -> list[str]:
    """The effects whose PNGs to draw: the rows just measured, and a carried row only where its
    pictures are missing, so a one-effect rerun leaves the other rows' files as they were."""
    return [e for e in rows if e in fresh or not all((out / n).is_file() for n in pictures(e))]


def log_subs(lo: float, hi: float) -> tuple[float, ...]:
    """Tick mantissas for a log axis from lo to hi: 1, 2, 5 per decade where that labels at
    least two ticks, else every integer, so a range inside one 1-2-5 gap (250 to 480 ms) still
    gets labels."""
    decades = range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
    fine = (1.0, 2.0, 5.0)
    if sum(lo <= m * 10.0**e <= hi for e in decades for m in fine) >= 2:
        return fine
    return tuple(float(m) for m in range(1, 10))


def spread(seeds: list[dict]) -> str:
    """'3: 0.970 to 0.974 / 0.951 to 0.960' (seeds, the range of their test SSIM and of their
    held-out SSIM where every seed has one), '1' for one seed."""
    if len(seeds) < 2:
        return "1"
    columns = [[s["ssim"] for s in seeds]]
    held = [s.get("holdout") for s in seeds]
    if None not in held:
        columns.append(held)
    return f"{len(seeds)}: " + " / ".join(f"{min(v):.3f} to {max(v):.3f}" for v in columns)


def carried(previous: Path, fresh: dict[str, dict]) -> dict[str, dict]:
    """This run's rows and, for every other effect, its row from the earlier results file with
    its own header, command and note: a rerun on a machine holding some rows' runs replaces
    those rows and loses none of the others. In the paper's order."""
    old = json.loads(previous.read_text())["results"] if previous.is_file() else {}
    rows = {**old, **fresh}
    return {e: rows[e] for e in sorted(rows, key=list(PAPER).index)}


def when(head: list[str]) -> str:
    """'date, CPU, commit' from a machine header: rows carried from other runs may come from
    another machine, and an absolute time means nothing without its CPU."""
    cpu = head[1].removeprefix("# ").split(", ")[0]
    return f"{head[0].split()[-2]}, {cpu}, {head[2].removeprefix('# commit ')}"


def markdown(rows: dict, head: list[str]) -> list[str]:
    commands = [r["command"] for r in rows.values()]
    commands += list(dict.fromkeys(r["bench"] for r in rows.values()))
    lines = [*head, "", "Commands:", "", *[f"    {c}" for c in commands], ""]
    lines += [
        "| effect | network SSIM (test) | best same-time shader | its SSIM | network ms | its ms "
        "| held-out: network / shader | checkpoint | trained | time to a shader | paper SSIM "
        "| paper ms | seeds: test / held-out SSIM | measured |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for effect, r in rows.items():
        w, h = r["row"], r["row"]["holdout"]
        held = "-" if h is None else f"{cell(h[0], '.3f')} / {cell(h[1], '.3f')}"
        ttl, t = r["time_to_shader_s"], r["trained"]
        threads = {None: "", 0: ", auto threads", 1: ", 1 thread"}.get(
            t["threads"], f", {t['threads']} threads"
        )
        precision = f", {t['precision']}" if t.get("precision") else ""
        trained = (
            f"{t['steps'] // 1000} k steps{threads}{precision}, {cell(t['train_min'], '.0f')} min"
        )
        lines.append(
            f"| {effect} | {cell(w['ssim'], '.3f')} | {w['baseline'] or '-'} "
            f"| {cell(w['baseline_ssim'], '.3f')} | {cell(w['network_ms'], '.1f')} "
            f"| {baseline_ms(w)} | {held} | {w['chosen']} | {trained} "
            f"| {'not yet' if ttl is None else f'{ttl / 60:.0f} min'} "
            f"| {cell(PAPER[effect][0], '.3f')} | {cell(PAPER[effect][1], 'g')} "
            f"| {spread(r.get('seeds', []))} | {when(r['measured'])} |"
        )
    lines += ["", *[f"{r['note']}\n" for r in rows.values() if r["note"]], PRODUCTION, ""]
    plotted: dict[str, list[str]] = {}
    for effect, r in rows.items():
        plotted.setdefault(r["plotted"], []).append(effect)
    lines.append(
        "The classic shaders are dsgen's torch implementations, timed on the same device as the "
        "network; a same-time margin on a CPU says nothing of a GPU one. The network is best.pt "
        "(lowest val DSSIM), scored once on test and once on the held-out set. Time to a shader: "
        "the views' render seconds (data set and held-out set, summed per view) plus the "
        "training seconds to the first validation beating the best same-time shader on val. "
        "A row's measured column gives the date, CPU and commit of the bench run that measured "
        "it (the header above names the machine of the last run only); "
        "a rerun replaces the rows whose runs it finds and keeps the others. Seeds: the row's "
        "run and its reruns with another --seed (runs/EFFECT-sN), the range of their test SSIM "
        "and of their held-out SSIM; "
        "the row itself is runs/EFFECT. A shader's ms marked (over) is its cheapest setting, "
        "still over the network's time. "
        + " ".join(
            f"The quality-time plots of {', '.join(es)} {text}" for text, es in plotted.items()
        )
    )
    for effect in rows:
        curves, quality_time = pictures(effect)
        lines += ["", f"![{effect} learning curves]({curves})"]
        lines += [f"![{effect} quality against time]({quality_time})"]
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--profile", default="cpu", help="the make reproduce profile")
    parser.add_argument("--root", type=Path, default=None, help="default data/reproduce/PROFILE")
    parser.add_argument(
        "--command",
        action="append",
        default=[],
        metavar="EFFECT=CMD",
        help="the exact command an effect's row came from, where it was not the plain one",
    )
    parser.add_argument(
        "--note",
        action="append",
        default=[],
        metavar="EFFECT=TEXT",
        help="a paragraph under the table on an effect's row (what ran beside)",
    )
    parser.add_argument(
        "--effects",
        default="",
        metavar="E1,E2",
        help="measure only these evaluated runs' rows; the others are kept as they are "
        "(default: every evaluated run)",
    )
    parser.add_argument(
        "--reach",
        type=float,
        default=8.0,
        help="the quality-time plots time each ladder up to this many times the network's time",
    )
    parser.add_argument("--rounds", type=int, default=5, help="interleaved timing rounds")
    parser.add_argument(
        "--device", choices=("auto", "cpu", "cuda"), default="auto", help="where to time and score"
    )
    parser.add_argument(
        "--threads",
        type=int,
        default=0,
        help="torch threads for the plots' timings (0: dsgen's choice)",
    )
    args = parser.parse_args()
    if not args.reach >= 1 or args.rounds < 1 or args.threads < 0:
        print(
            f"--reach {args.reach}, --rounds {args.rounds}, --threads {args.threads}: expected "
            "reach >= 1, rounds >= 1, threads >= 0",
            file=sys.stderr,
        )
        sys.exit(2)
    root = args.root or Path(__file__).resolve().parents[1] / "data/reproduce" / args.profile
    runs = sorted(p.name for p in (root / "runs").glob("*") if (p / "eval-test.json").is_file())
    effects = [e for e in runs if e in PAPER]
    if not effects:
        print(
            f"--root '{root}': no evaluated runs in runs/; expected make reproduce's",
            file=sys.stderr,
        )
        sys.exit(2)
    if args.effects:
        named = args.effects.split(",")
        bad = [e for e in named if e not in effects]
        if bad:
            print(
                f"--effects {bad[0]!r}: expected effects with an evaluated run, of {effects}",
                file=sys.stderr,
            )
            sys.exit(2)
        effects = [e for e in effects if e in named]
    for flag, given, form in (("--command", args.command, "CMD"), ("--note", args.note, "TEXT")):
        bad = [c for c in given if c.split("=", 1)[0] not in effects or "=" not in c]
        if bad:
            print(
                f"{flag} {bad[0]!r}: expected EFFECT={form} for one of {effects}", file=sys.stderr
            )
            sys.exit(2)
    seeds = {e: seed_scores(root, e) for e in effects}
    with threads.using(args.threads) as choice:
        print(
            f"bench_table1: timing at {choice.threads} threads ({choice.reason})", file=sys.stderr
        )
        results = {
            e: effect_result(root, e, seeds[e], args.reach, args.rounds, args.device)
            for e in effects
        }
    head = machine_header(f"Table 1 at the {args.profile} profile")
    commands, notes = (
        dict(c.split("=", 1) for c in args.command),
        dict(n.split("=", 1) for n in args.note),
    )
    plotted = (
        "time every ladder rung up to the first over "
        f"{args.reach:g} times the network's time, and the network at each width, side by side "
        f"({args.rounds} interleaved rounds, medians, {choice.threads} threads, "
        f"{choice.reason}); the table's ms are evaluate's same-time walk."
    )
    for e, r in results.items():
        r["measured"] = head
        r["command"] = commands.get(e, f"make reproduce EFFECT={e} PROFILE={args.profile}")
        r["note"] = notes.get(e)
        r["bench"] = f"cd bench && ../.venv/bin/python {shlex.join(sys.argv)}"
        r["plotted"] = plotted
    name = f"table1-{args.profile}"
    RESULTS.mkdir(exist_ok=True)
    rows = carried(RESULTS / f"{name}.json", results)
    for e in to_plot(rows, results, RESULTS):
        plots(e, rows[e], RESULTS)
    text = "\n".join(markdown(rows, head)) + "\n"
    print(text)
    (RESULTS / f"{name}.md").write_text(text)
    (RESULTS / f"{name}.json").write_text(json.dumps({"header": head, "results": rows}, indent=1))


if __name__ == "__main__":
    main()
