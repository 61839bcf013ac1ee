"""The `dsgen` command line: parses arguments and calls into the package, nothing else."""

from __future__ import annotations

import contextlib
import functools
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Annotated, Any, Literal, Protocol

import click
import typer
from typer.core import TyperGroup

from dsgen import defaults
from dsgen.datasets.ingest_config import IngestConfig
from dsgen.learn.config import TrainConfig
from dsgen.options import config_options, opt
from dsgen.pipeline.config import RenderConfig
from dsgen.storage import guard, jsondata

HELP = {"help_option_names": ["-h", "--help"]}
Split = Literal["train", "val", "test"]
Device = Literal["auto", "cpu", "cuda"]
Executor = Literal["local", "ray"]
DeviceOption = Annotated[Device, opt("auto: cuda if present, else cpu.")]
ThreadsOption = Annotated[
    int, opt("CPU threads (0: one per core that other processes leave free).", min=0)
]
ViewsOption = Annotated[
    Literal["base", "all"], opt("base (the rendered views) or all (their augmented copies too).")
]


def _base(name: str) -> Any:
    """A click exception class as the installed typer raises it (newer typers vendor click):
    which class it is depends on the typer installed, so it has no static type."""
    return next(c for c in typer.BadParameter.__mro__ if c.__name__ == name)


UsageError, ClickException = _base("UsageError"), _base("ClickException")


class OneLineErrors(TyperGroup):
    """The command group whose usage errors (a bad value, an unknown option, a missing
    argument) are one line naming the value and what was expected, and exit code 2, as every
    other bad input is; help, completion and the commands' own exits are click's."""

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        windows_expand_args: bool = True,
        **extra: Any,
    ) -> Any:
        argv = list(sys.argv[1:] if args is None else args)
        if not standalone_mode:
            return super().main(argv, prog_name, complete_var, False, windows_expand_args, **extra)
        try:
            code = super().main(argv, prog_name, complete_var, False, windows_expand_args, **extra)
        except UsageError as e:
            if type(e).__name__ == "NoArgsIsHelpError":  # `dsgen` alone: the help
                e.show()
                sys.exit(e.exit_code)
            where = e.ctx.command_path if e.ctx else "dsgen"
            click.echo(f"dsgen: error: {usage_message(e, argv)} (see {where} -h)", err=True)
            sys.exit(2)
        except typer.Abort:
            click.echo("dsgen: aborted", err=True)
            sys.exit(1)
        except ClickException as e:
            click.echo(f"dsgen: error: {' '.join(e.format_message().split())}", err=True)
            sys.exit(e.exit_code)
        sys.exit(code if isinstance(code, int) else 0)


class ClickError(Protocol):
    """What `usage_message` reads of a click exception (typer's vendored click, or click)."""

    def format_message(self) -> str: ...


def usage_message(e: ClickError, argv: list[str]) -> str:
    """A usage error in one line; a bad option value is named as it was given."""
    text = " ".join(e.format_message().split())
    param = getattr(e, "param", None)
    if isinstance(e, typer.BadParameter) and param is not None:
        given = given_value(argv, param.opts)
        name = param.opts[0] if param.opts else param.name
        if given is not None:
            detail = text.split(":", 1)[-1].strip().removeprefix("Value error, ")
            detail = detail.removeprefix(f"{given!r} ").rstrip(".")
            return (
                f"{name} {given!r} {detail}"
                if detail.startswith("is ")
                else (f"{name} {given!r}: {detail}")
            )
    return text


def given_value(argv: list[str], opts: list[str]) -> str | None:
    """The value given for one of `opts` on the command line (the last, as click takes it)."""
    found = None
    for i, arg in enumerate(argv):
        name, eq, value = arg.partition("=")
        if name in opts:
            found = value if eq else (argv[i + 1] if i + 1 < len(argv) else None)
    return found


app = typer.Typer(
    cls=OneLineErrors,
    help="Deep Shading: render data sets, augment and check them, train and evaluate Deep Shaders.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    context_settings=HELP,
)
scenes_app = typer.Typer(help="The scene recipes.", no_args_is_help=True, context_settings=HELP)
ingest_app = typer.Typer(
    help="Data sets from captured data.", no_args_is_help=True, context_settings=HELP
)
app.add_typer(scenes_app, name="scenes")
app.add_typer(ingest_app, name="ingest")


def parse_params(items: list[str]) -> dict[str, str]:
    """{'coc': '0:16'} from ['coc=0:16']."""
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--param expects NAME=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    return out


def message(e: BaseException) -> str:
    """One line for a failure: ours (ValueError) as raised, the file system's with its path,
    anything else with its type."""
    if isinstance(e, ValueError):
        text = str(e)
    elif isinstance(e, OSError) and e.filename is not None:
        text = f"'{e.filename}': {e.strerror or e}"
    else:
        text = f"{type(e).__name__}: {e} (DSGEN_DEBUG=1 or --debug shows the traceback)"
    return " ".join(text.split())  # one line, whatever the library wrote


def resume_command() -> str:
    """The command line that resumes this one: the same arguments (train: with --resume)."""
    import shlex
    import sys

    args = sys.argv[1:]
    if args[:1] == ["train"] and "--resume" not in args:
        args = [*args, "--resume"]
    return shlex.join(["dsgen", *args])


def debugging() -> bool:
    return os.environ.get("DSGEN_DEBUG", "") not in ("", "0")


def errors(command):
    """The CLI's one error path: any failure is one line on stderr and exit code 2 (130 when
    interrupted); with --debug or DSGEN_DEBUG=1 the traceback instead."""

    @functools.wraps(command)
    def wrapped(*args, **kwargs):
        from dsgen.stopping import EXIT_CODES, Interrupted, Stopped, check, signal_name

        try:
            result = command(*args, **kwargs)
            check()  # a stop whose exception a library swallowed (trimesh's imports do)
            return result
        except (typer.Exit, click.exceptions.Exit, click.ClickException, click.exceptions.Abort):
            raise
        except Interrupted as e:
            typer.echo(
                f"dsgen: stopped by {e.name}: {e.summary}; resume with: {resume_command()}",
                err=True,
            )
            raise typer.Exit(e.code) from None
        except (KeyboardInterrupt, Stopped) as e:
            name = signal_name(e)
            typer.echo(f"dsgen: interrupted ({name})", err=True)
            raise typer.Exit(EXIT_CODES[name]) from None
        except BrokenPipeError:  # `dsgen baselines | head -1`: the reader had enough
            with contextlib.suppress(OSError, ValueError, AttributeError):
                os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # no flush error
            raise typer.Exit(141) from None  # as a program that SIGPIPE stopped
        except Exception as e:
            if debugging():
                raise
            typer.echo(f"dsgen: error: {message(e)}", err=True)
            raise typer.Exit(2) from None

    return wrapped


def show_version(value: bool) -> None:
    if value:
        from dsgen import __version__

        typer.echo(f"dsgen {__version__}")
        raise typer.Exit()


@app.callback()
def options(
    debug: Annotated[
        bool, typer.Option("--debug", help="Show tracebacks (as DSGEN_DEBUG=1 does).")
    ] = False,
    version: Annotated[
        bool,
        typer.Option(
            "--version", callback=show_version, is_eager=True, help="Print the version and exit."
        ),
    ] = False,
):
    """Deep Shading: render data sets, augment and check them, train and evaluate Deep Shaders."""
    if debug:
        os.environ["DSGEN_DEBUG"] = "1"


ALIASES = {
    "ao_radius": ("radius", ("ao", "multi", "do")),
    "ao_weighting": ("weighting", ("ao", "multi")),
    "gi_radius": ("radius", ("gi",)),
    "envmap": ("envmap", ("ibl", "do")),
}
"""Shorthand render options: the effect parameter each sets, and the effects it applies to."""


@app.command()
@errors
@config_options(RenderConfig, exclude=("scenes", "texture_dirs", "params"))
def render(
    fields: dict,
    out: Annotated[Path, opt("Data set folder (created; an existing one is resumed).")],
    scenes: Annotated[str, opt("Comma-separated: built-in names, train, test, all, recipes.")] = (
        "all"
    ),
    textures: Annotated[
        list[Path] | None,
        opt("Image folder added to the texture pool (repeatable).", metavar="DIR"),
    ] = None,
    param: Annotated[
        list[str] | None,
        opt(
            "Effect parameter NAME=VALUE, a number or a range low:high (repeatable; "
            "see 'dsgen effects').",
            metavar="NAME=VALUE",
        ),
    ] = None,
    ao_radius: Annotated[
        float | None, opt(f"AO radius, metres (ao, multi, do; default {defaults.AO_RADIUS:g}).")
    ] = None,
    ao_weighting: Annotated[
        Literal["cosine", "uniform"] | None, opt("AO weighting (ao, multi).")
    ] = None,
    gi_radius: Annotated[
        float | None, opt(f"GI bounce radius, metres (gi; default {defaults.GI_RADIUS:g}).")
    ] = None,
    envmap: Annotated[
        str | None,
        opt(
            f"Environment map for do (default {defaults.DO_ENVMAP}) and ibl (default "
            f"{defaults.IBL_ENVMAP}): a built-in name or an .exr/.hdr path."
        ),
    ] = None,
    variant: Annotated[
        str | None, opt("Mitsuba variant (default: cuda_ad_rgb with a GPU, else llvm_ad_rgb).")
    ] = None,
    threads: Annotated[int, opt("Renderer threads (0: all cores, shared by the workers).")] = 0,
    workers: Annotated[int | None, opt("Local worker processes (default 1).")] = None,
    executor: Annotated[
        Executor, opt("local, or ray (pip install 'dsgen-deep-shading[ray]').")
    ] = "local",
    address: Annotated[str | None, opt("Ray cluster address (e.g. auto).")] = None,
    task_index: Annotated[int | None, opt("Render only slice TASK_INDEX of --num-tasks.")] = None,
    num_tasks: Annotated[int | None, opt("Number of slices (a Slurm array's size).")] = None,
    finalize: Annotated[bool, opt("Only write dataset.json from the shards present.")] = False,
):
    """Render attribute buffers and reference images into tar shards."""
    from dsgen import backend
    from dsgen.pipeline.plan import RenderConfig, resolve, runner
    from dsgen.pipeline.run import check_executor, render_dataset
    from dsgen.pipeline.run import finalize as finalize_dataset

    if threads < 0:
        raise ValueError(f"--threads must be >= 0 (0: all cores), got {threads}")
    check_executor(executor, workers)
    params: dict[str, str | float] = dict(parse_params(param or []))
    for option, value in (
        ("ao_radius", ao_radius),
        ("ao_weighting", ao_weighting),
        ("gi_radius", gi_radius),
        ("envmap", envmap),
    ):
        if value is not None:
            name, effects = ALIASES[option]
            if fields["effect"] not in effects:
                raise ValueError(
                    f"--{option.replace('_', '-')} applies to {', '.join(effects)}, not "
                    f"{fields['effect']!r} (use --param {name}=VALUE for the effect's own "
                    "parameter)"
                )
            params[name] = value
    job = resolve(
        RenderConfig(
            **fields,
            scenes=tuple(scenes.split(",")),
            texture_dirs=tuple(str(t) for t in textures or ()),
            params=params,
        )
    )
    if finalize:
        meta = finalize_dataset(job, out)
        missing = meta.missing_shards
        typer.echo(
            f"wrote {out}/dataset.json: {meta.samples}; "
            f"{len(missing)} tasks missing{': ' + ', '.join(missing) if missing else ''}"
        )
        return
    runner(out, job.cfg).claim()  # before the renderer starts
    backend.variant(variant)
    backend.set_threads(threads)
    report = render_dataset(
        job,
        out,
        variant,
        workers=workers,
        executor=executor,
        address=address,
        task_index=task_index,
        num_tasks=num_tasks,
    )
    if task_index is not None:
        typer.echo(
            f"slice {task_index} of {num_tasks}: {report.views} views rendered into {out}; "
            "run with --finalize once every slice is done"
        )
        return
    written = report.manifest
    assert written is not None  # a whole render, not a slice
    counts = ", ".join(f"{k} {v}" for k, v in written.samples.items())
    typer.echo(f"wrote {out}: {counts} samples in {len(written.shards)} shards")
    if report.views:
        typer.echo(
            f"rendered {report.views} views in {report.wall_s:.1f} s "
            f"({report.views / report.wall_s:.2f} views/s, {report.mitsuba_s:.1f} s in Mitsuba)"
        )


@app.command()
@errors
def preview(
    dataset: Annotated[Path, typer.Argument(help="A data set folder.")],
    samples: Annotated[int, opt("Samples per split.")] = 8,
    out: Annotated[Path | None, opt("Folder for the PNGs (default: DATASET/preview).")] = None,
):
    """Write PNG contact sheets: every stored attribute beside the reference, per sample."""
    from dsgen.datasets.preview import SHEETS
    from dsgen.datasets.preview import preview as make

    if out is not None:
        guard.check_folder_out(out, [dataset])
        guard.check_folder_owned(out, lambda name: name in SHEETS, "preview")
    paths = make(dataset, samples, out)
    for p in paths:
        typer.echo(str(p))


@app.command("augment")
@errors
def augment_cmd(
    dataset: Annotated[Path, typer.Argument(help="A data set folder.")],
    out: Annotated[Path | None, opt("Write here instead of adding -aug shards in place.")] = None,
    all8: Annotated[
        bool, typer.Option("--all8", help="The whole dihedral group (8), not the paper's 6.")
    ] = False,
    allow_env_flips: Annotated[
        bool, opt("Flip ibl/do data although the map is not mirrored.")
    ] = False,
    allow_capture_transforms: Annotated[
        bool, opt("Rotate and flip captured (rs) data although its light is fixed to the camera.")
    ] = False,
    executor: Annotated[Executor, opt("local, or ray: one Ray task per shard.")] = "local",
    address: Annotated[str | None, opt("Ray cluster address (e.g. auto).")] = None,
):
    """Rotate (90 degree steps) and flip every base sample, vectors transformed with the image."""
    from dsgen import augment
    from dsgen.datasets.augmenting import augment_dataset

    transforms = augment.ALL_EIGHT if all8 else augment.PAPER_SIX
    if out is not None:
        guard.check_folder_out(out, [dataset])
    meta = augment_dataset(
        dataset,
        out,
        transforms,
        allow_env_flips,
        True,
        executor,
        address,
        allow_capture_transforms,
    )
    counts = ", ".join(f"{k} {v}" for k, v in meta.samples.items())
    typer.echo(f"augmented {out or dataset}: {counts} samples ({', '.join(transforms)})")


@app.command("verify")
@errors
def verify_cmd(dataset: Annotated[Path, typer.Argument(help="A data set folder.")]):
    """Check checksums, channels, NaN/Inf, depths, normals, reference ranges and splits."""
    from dsgen.datasets.checks import verify

    problems = verify(dataset)
    for p in problems:
        typer.echo(p)
    if problems:
        typer.echo(f"dsgen: {len(problems)} problems in {dataset}", err=True)
        raise typer.Exit(1)
    typer.echo(f"{dataset}: ok")


@app.command("upgrade")
@errors
def upgrade_cmd(dataset: Annotated[Path, typer.Argument(help="A data set folder.")]):
    """Convert a data set written by an older dsgen to this format, in place and losslessly."""
    from dsgen.datasets.upgrade import upgrade
    from dsgen.storage.manifest import FORMAT

    found, converted = upgrade(dataset)
    if found == FORMAT:
        typer.echo(f"{dataset}: in format {FORMAT} already; shards and manifest kept")
    else:
        typer.echo(f"{dataset}: format {found} -> {FORMAT}, {converted} shards converted")


@app.command("stats")
@errors
def stats_cmd(
    dataset: Annotated[Path, typer.Argument(help="A data set folder.")],
    out: Annotated[Path | None, opt("Also write the table as JSON to this file.")] = None,
):
    """How the references were sampled and their relative noise; per split and channel: min,
    mean, max and 1/50/99 % percentiles (surface pixels), and the NaN/Inf count."""

    from dsgen.datasets.statistics import stats
    from dsgen.storage import manifest

    if out and not out.parent.is_dir():
        raise ValueError(f"--out '{out}': its folder does not exist")
    if out:
        guard.check_file_out(out, [dataset])
    table = stats(dataset)
    if out:
        try:
            out.write_text(jsondata.dumps(table, indent=2))
        except OSError as e:
            raise ValueError(f"--out '{out}': {e.strerror or e}") from e
    meta = manifest.read(dataset)
    spp = ", ".join(f"{k} {v}" for k, v in meta.spp.items())
    noise = meta.noise
    typer.echo(
        f"sampler {meta.sampler}; spp {spp}; relative noise (RMS standard "
        "error / RMS reference, surface pixels): "
        + (", ".join(f"{k} {v:.4f}" for k, v in noise.items()) if noise else "not stored (--noise)")
    )
    for split, channels in table.items():
        typer.echo(f"{split}")
        typer.echo(
            f"  {'channel':<10} {'min':>10} {'p1':>10} {'p50':>10} {'mean':>10} "
            f"{'p99':>10} {'max':>10} {'NaN/Inf':>8}"
        )
        for channel, v in channels.items():
            typer.echo(
                f"  {channel:<10} "
                + " ".join(f"{v[k]:>10.4g}" for k in ("min", "p1", "p50", "mean", "p99", "max"))
                + f" {v['nonfinite']:>8}"
            )


@app.command("merge")
@errors
def merge_cmd(
    datasets: Annotated[
        list[Path], typer.Argument(help="Data set folders of one effect.", metavar="DATA")
    ],
    out: Annotated[Path, opt("The merged data set folder (new or empty).")],
):
    """Merge data sets of the same effect and channel layout into one."""
    from dsgen.datasets.merging import merge

    guard.check_folder_out(out, datasets)
    meta = merge(datasets, out)
    counts = ", ".join(f"{k} {v}" for k, v in meta.samples.items())
    typer.echo(f"merged {len(datasets)} data sets into {out}: {counts} samples")


@app.command("train")
@errors
@config_options(TrainConfig, exclude=("data", "out"))
def train_cmd(
    dataset: Annotated[Path, typer.Argument(help="A data set folder.")],
    out: Annotated[Path, opt("The run folder (config, checkpoint, logs).")],
    fields: dict,
    resume: Annotated[bool, opt("Continue from the run's last checkpoint.")] = False,
):
    """Train the effect's Deep Shader (paper Sec. 4.2) on a data set's train split."""
    from dsgen.learn.train import TrainConfig, train

    guard.check_folder_out(out, [dataset])
    cfg = TrainConfig(data=str(dataset), out=str(out), **fields)
    last = train(cfg, resume)
    typer.echo(f"trained {out}: step {last['step']}, loss {last.get('loss', float('nan')):.4f}")


def _method_values(items: list[str], names: list[str]) -> dict[str, dict]:
    """{'gtao': {'slices': '8'}} from ['gtao.slices=8']; a bare NAME=VALUE needs one method."""
    out: dict[str, dict] = {n: {} for n in names}
    for key, value in parse_params(items).items():
        method, dot, name = key.rpartition(".")
        if not dot:
            if len(names) != 1:
                raise ValueError(f"--param {key}: name the method, as METHOD.{key}=VALUE")
            method, name = names[0], key
        if method not in out:
            raise ValueError(f"--param {key}: {method!r} is not among the --baseline methods")
        out[method][name] = value
    return out


@app.command("evaluate")
@errors
def evaluate_cmd(
    run: Annotated[Path, typer.Argument(help="A training run folder.")],
    dataset: Annotated[Path, typer.Argument(help="A data set folder.")],
    split: Annotated[Split, opt("The split.")] = "test",
    baseline: Annotated[
        list[str] | None,
        opt(
            "A classic shader to score beside the network (repeatable; 'all': every method of "
            "the effect; see 'dsgen baselines').",
            metavar="METHOD",
        ),
    ] = None,
    param: Annotated[
        list[str] | None,
        opt("Baseline setting METHOD.NAME=VALUE (repeatable).", metavar="METHOD.NAME=VALUE"),
    ] = None,
    same_time: Annotated[
        bool, opt("Give each baseline the ladder setting of the network's time at 768 x 512.")
    ] = False,
    device: DeviceOption = "auto",
    threads: ThreadsOption = 0,
    views: ViewsOption = "base",
    checkpoint: Annotated[
        Literal["best", "last"],
        opt("best (lowest val DSSIM; the last for runs without val) or last."),
    ] = "best",
):
    """SSIM and DSSIM of a trained Deep Shader on a split, per scene and overall, beside classic
    screen-space shaders (optionally at the network's run time)."""
    from dsgen import threads as cpu
    from dsgen.assess.evaluate import eval_name, evaluate, method
    from dsgen.storage import manifest

    meta = manifest.read(dataset)
    names = _expand(baseline or [], meta.effect)
    values = _method_values(param or [], names)
    methods = [method(n, meta, values[n]) for n in names]
    with cpu.using(threads) as choice:
        table = evaluate(
            run,
            dataset,
            split,
            methods,
            same_time,
            device=device,
            views=views,
            checkpoint=checkpoint,
        )
    if "same_time" in table:
        t = table["same_time"]
        typer.echo(f"same time on {t['device']}: network {t['network_ms']:.1f} ms at 768 x 512")
        for name, m in t["methods"].items():
            flag = "" if m["within_budget"] else "  (cheapest setting, still over)"
            typer.echo(f"  {name:<16} {m['ms']:8.1f} ms  {_settings(m['params'])}{flag}")
    _print_table(table)
    typer.echo(f"{choice.threads} CPU threads ({choice.reason})")
    chosen = table["run"]["checkpoint"]
    typer.echo(f"network: {chosen['file']}, step {chosen['step']} ({chosen['rule']})")
    name = eval_name(meta, split)
    typer.echo(f"wrote {run}/{name}.json and {run}/{name}.png")


def _expand(names: list[str], effect: str) -> list[str]:
    """'all' stands for every method of the effect, trivial first."""
    from dsgen.assess.baselines import for_effect

    out = []
    for n in names:
        out += [s.name for s in for_effect(effect)] if n == "all" else [n]
    return list(dict.fromkeys(out))


def _settings(params: dict) -> str:
    return " ".join(f"{k}={v}" for k, v in params.items())


def _print_table(table: dict) -> None:
    keys = [k for k in table["overall"] if k != "samples"]
    typer.echo(f"{'scene':<14} {'samples':>7} " + " ".join(f"{k:>16}" for k in keys))
    for name, row in [*table["scenes"].items(), ("overall", table["overall"])]:
        typer.echo(f"{name:<14} {row['samples']:>7} " + " ".join(f"{row[k]:>16.4f}" for k in keys))


@app.command("baseline")
@errors
def baseline_cmd(
    dataset: Annotated[Path, typer.Argument(help="A data set folder.")],
    method_name: Annotated[str, typer.Option("--method", help="See 'dsgen baselines'.")],
    split: Annotated[Split, opt("The split.")] = "test",
    param: Annotated[
        list[str] | None, opt("Method setting NAME=VALUE (repeatable).", metavar="NAME=VALUE")
    ] = None,
    preset: Annotated[str | None, opt("A named setting of the method (e.g. paper).")] = None,
    out: Annotated[
        Path | None, opt("Folder for its images (<key>.<method>.exr), json and sheet.")
    ] = None,
    device: DeviceOption = "auto",
    threads: ThreadsOption = 0,
    views: ViewsOption = "base",
):
    """Score a classic screen-space shader on a split: SSIM and DSSIM per scene and overall."""
    from dsgen import threads as cpu
    from dsgen.assess.evaluate import baseline_output, method, score_baseline
    from dsgen.storage import manifest

    meta = manifest.read(dataset)
    if out is not None:
        guard.check_folder_out(out, [dataset])
        guard.check_folder_owned(out, baseline_output, "baseline")
    m = method(method_name, meta, parse_params(param or []), preset)
    with cpu.using(threads) as choice:
        table = score_baseline(dataset, split, m, out, device, views)
    typer.echo(f"{m.name} on {dataset} ({split}): {_settings(table['methods'][m.name])}")
    typer.echo(f"{choice.threads} CPU threads ({choice.reason})")
    _print_table(table)
    if out:
        typer.echo(f"wrote {out}")


@app.command("baselines")
@errors
def baselines_cmd():
    """The classic screen-space shaders per effect: paper, settings, presets and ladder."""
    import dataclasses

    from dsgen.assess.baselines import BASELINES

    for spec in sorted(BASELINES.values(), key=lambda s: (s.effect != "*", s.effect, s.name)):
        typer.echo(f"{spec.name:<16} {spec.effect:<6} {spec.description}")
        if spec.citation != "-":
            typer.echo(f"{'':<23} {spec.citation}")
        defaults = dataclasses.asdict(spec.params())
        typer.echo(f"{'':<23} --param {' '.join(f'{k}={v}' for k, v in defaults.items())}")
        for name, values in spec.presets.items():
            typer.echo(f"{'':<23} --preset {name}: {_settings(values)}")
        if spec.ladder:
            rungs = ", ".join(_settings(r) for r in spec.ladder)
            typer.echo(f"{'':<23} same-time ladder: {rungs}")


@app.command("report")
@errors
def report_cmd(
    runs: Annotated[
        list[Path], typer.Argument(help="Training run folders, evaluated.", metavar="RUN")
    ],
    split: Annotated[Split, opt("The evaluated split.")] = "test",
):
    """Print the Table 1 rows of trained runs (Markdown), the paper's SSIM and ms beside."""
    from dsgen.assess.report import markdown, row

    rows = [row(r, split) for r in runs]
    typer.echo(markdown(rows))


@app.command("shade")
@errors
def shade_cmd(
    run: Annotated[Path, typer.Argument(help="A training run folder.")],
    attrs: Annotated[
        list[Path], typer.Argument(help="Samples' <key>.attrs.exr files.", metavar="ATTRS")
    ],
    out: Annotated[
        Path,
        opt(
            "The output EXR of one input (the reference's channels: R, G, B or Y); for several, "
            "a folder that receives <key>.shaded.exr for each."
        ),
    ],
):
    """Run a trained Deep Shader on samples' attribute buffers (the network loaded once)."""
    from dsgen.assess.evaluate import shade_all, shaded_name

    if len(attrs) == 1 and not out.is_dir():
        if not out.parent.is_dir():
            raise ValueError(f"--out '{out}': its folder '{out.parent}' does not exist")
        pairs = [(attrs[0], out)]
    else:
        pairs = [(a, out / shaded_name(a)) for a in attrs]
        names = [p.name for _, p in pairs]
        twice = sorted({n for n in names if names.count(n) > 1})
        if twice:
            raise ValueError(f"two inputs would both write '{twice[0]}' in --out '{out}'")
        guard.check_folder_owned(out, lambda n: n.endswith(".shaded.exr"), "shade")
    for _, target in pairs:
        guard.check_file_out(target, [run, *attrs])
    shade_all(run, pairs, show_progress=True)
    typer.echo(str(out) if len(pairs) > 1 else str(pairs[0][1]))


@app.command("export")
@errors
def export_cmd(
    run: Annotated[Path, typer.Argument(help="A training run folder.")],
    out: Annotated[Path, opt("The ONNX file to write.")],
):
    """Export a trained Deep Shader as ONNX: any batch and image size, input channels named in
    its metadata."""
    from dsgen.assess.evaluate import export_onnx

    guard.check_file_out(out, [run])
    export_onnx(run, out)
    typer.echo(str(out))


@app.command()
@errors
def effects():
    """The effects: inputs, reference, network shape (paper Table 1) and parameters."""
    import dataclasses

    from dsgen.effects import EFFECTS
    from dsgen.effects.base import params_to_json
    from dsgen.learn.model import DeepShader, parameter_count

    for spec in EFFECTS.values():
        io = spec.layout
        net = DeepShader(io.in_channels, io.out_channels, spec.u0, spec.levels, spec.kernel)
        typer.echo(
            f"{spec.name:<6} {spec.description}; network {parameter_count(net):,} parameters"
        )
        typer.echo(
            f"       inputs {', '.join(spec.inputs)} -> {spec.reference}; "
            f"{'mono' if spec.mono else 'rgb'}, u0 {spec.u0}, {spec.levels} levels, "
            f"kernel {spec.kernel}; {spec.resolution} px, {spec.spp} / {spec.test_spp} spp"
        )
        defaults = params_to_json(spec.params())
        for f in dataclasses.fields(spec.params):
            typer.echo(f"       --param {f.name}={_show(defaults[f.name])}")


def _show(value) -> str:
    if isinstance(value, list):
        return f"{value[0]:g}" if value[0] == value[1] else f"{value[0]:g}:{value[1]:g}"
    return str(value)


@app.command("envmaps")
@errors
def write_envmaps(
    out: Annotated[
        Path | None,
        opt(
            "Folder to write the maps into (default: where render reads them, DSGEN_ENVMAPS "
            "or the checkout's textures/env)."
        ),
    ] = None,
):
    """(Re)generate the built-in procedural environment maps (sky, studio) as EXR files."""
    from dsgen.scene.envmaps import builtin_dir, write_builtin

    folder = out or builtin_dir()
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"--out '{folder}' is a file; expected a folder")
    for path in write_builtin(folder):
        typer.echo(str(path))
    if folder.resolve() != builtin_dir().resolve():
        typer.echo(
            f"render reads built-in maps from {builtin_dir()}; use these with "
            f"DSGEN_ENVMAPS={folder} or --envmap {folder}/sky.exr"
        )


@ingest_app.command("rgbd")
@errors
@config_options(IngestConfig, exclude=("src", "test"))
def ingest_rgbd(
    src: Annotated[
        Path, typer.Argument(help="A TUM-style sequence, rgb/ + depth/, or a folder of them.")
    ],
    out: Annotated[Path, opt("The data set folder (new, or an interrupted ingest to resume).")],
    fields: dict,
    test: Annotated[
        list[str] | None, opt("A sequence for the test split (repeatable).", metavar="SEQUENCE")
    ] = None,
):
    """RGB-D frames as a Real Shading (rs) data set: Ps, Ns, Ds, mask from the depth, the
    photograph as the reference."""
    from dsgen.datasets.ingest import IngestConfig, ingest

    guard.check_folder_out(out, [src])
    meta = ingest(IngestConfig(src=str(src), test=tuple(test or ()), **fields), out)
    counts = ", ".join(f"{k} {v}" for k, v in meta.samples.items())
    typer.echo(f"wrote {out}: {counts} samples in {len(meta.shards)} shards")


@app.command("export-rgbd")
@errors
def export_rgbd_cmd(
    dataset: Annotated[Path, typer.Argument(help="A rendered data set with --attributes all.")],
    out: Annotated[Path, opt("A new folder: one TUM-style sequence per scene.")],
    colour: Annotated[str, opt("The colour: a stored buffer (L, Ldiff, ...) or reference.")] = "L",
    exposure: Annotated[float, opt("Colour scale before the 8-bit sRGB encoding.")] = 1.0,
    depth_scale: Annotated[
        float, opt("16-bit depth units per metre (1000: mm, up to 65 m; TUM's 5000: 13 m).")
    ] = 1000.0,
):
    """Write a rendered data set as RGB-D captures (to mix with captured data, or test ingest)."""
    from dsgen.datasets.ingest import export_rgbd

    guard.check_folder_out(out, [dataset])
    n = export_rgbd(dataset, out, colour, exposure, depth_scale)
    typer.echo(f"wrote {n} frames to {out}")


@scenes_app.command("list")
@errors
def scenes_list():
    """The built-in scenes: name, split, objects, triangles, description."""
    from dsgen.scene.generators import get_generator
    from dsgen.scene.recipe import builtin_recipes, load

    scenes = [(r, load(r)) for r in builtin_recipes().values()]  # all checked, then printed
    typer.echo(f"{'name':<12} {'split':<6} {'objects':>7} {'triangles':>10}  description")
    for r, s in scenes:
        desc = get_generator(r.generator).description if r.generator else r.path.name
        typer.echo(f"{r.name:<12} {r.split:<6} {len(s.objects):>7} {s.triangles:>10}  {desc}")
