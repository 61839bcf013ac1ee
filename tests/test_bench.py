"""The benchmark scripts' own checks: bad arguments get one line and exit 2 before any work."""

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.heavy  # each test starts a benchmark script in a process of its own

BENCH = Path(__file__).resolve().parents[1] / "bench"


def run(*args: str, script: str = "bench_versions.py") -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(BENCH / script), *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_bench_versions_refuses_an_unknown_effect_or_too_few_pairs_in_one_line():
    for args, bad in ((("--effects", "ao,fog"), "fog"), (("--pairs", "1"), "--pairs 1")):
        got = run(*args)
        assert got.returncode == 2 and got.stdout == ""
        (line,) = got.stderr.splitlines()
        assert bad in line and "expected" in line


def test_bench_versions_skips_a_revision_this_checkout_lacks():
    got = run("0000000000000000000000000000000000000000", "--effects", "ao")
    assert got.returncode == 0
    assert got.stdout.strip() == (
        "# bench_versions: skipped, no git checkout here holds "
        "0000000000000000000000000000000000000000"
    )


def test_bench_sampler_refuses_an_unknown_effect_or_a_tiny_size_in_one_line():
    """Before any render: one line naming the value, exit 2, no results written."""
    results = BENCH / "results"
    before = {p: p.read_bytes() for p in results.glob("sampler.*")} if results.is_dir() else {}
    for args, bad in ((("--effects", "ao,fog"), "fog"), (("--size", "4"), "--size")):
        got = run(*args, script="bench_sampler.py")
        assert got.returncode == 2 and got.stdout == ""
        (line,) = got.stderr.splitlines()
        assert bad in line and "expected" in line
    after = {p: p.read_bytes() for p in results.glob("sampler.*")} if results.is_dir() else {}
    assert after == before


def test_bench_table1_refuses_a_root_without_evaluated_runs_in_one_line(tmp_path):
    (tmp_path / "runs" / "ao").mkdir(parents=True)  # trained perhaps, but not evaluated
    got = run("--root", str(tmp_path), script="bench_table1.py")
    assert got.returncode == 2 and got.stdout == ""
    (line,) = got.stderr.splitlines()
    assert str(tmp_path) in line and "no evaluated runs" in line


def test_bench_table1_refuses_a_reach_below_one_before_any_work(tmp_path):
    got = run("--root", str(tmp_path), "--reach", "0.5", script="bench_table1.py")
    assert got.returncode == 2 and got.stdout == ""
    (line,) = got.stderr.splitlines()
    assert "--reach 0.5" in line and "expected reach >= 1" in line
    assert list(tmp_path.iterdir()) == []


def test_bench_table1_refuses_a_command_for_no_evaluated_effect_before_any_work(tmp_path):
    run_dir = tmp_path / "runs" / "ao"
    run_dir.mkdir(parents=True)
    (run_dir / "eval-test.json").write_text("{}")  # read only after the arguments are checked
    got = run("--root", str(tmp_path), "--command", "gi=make reproduce", script="bench_table1.py")
    assert got.returncode == 2 and got.stdout == ""
    (line,) = got.stderr.splitlines()
    assert "--command 'gi=make reproduce'" in line and "['ao']" in line
    assert sorted(p.name for p in run_dir.iterdir()) == ["eval-test.json"]


def test_bench_table1_refuses_a_note_for_no_evaluated_effect_before_any_work(tmp_path):
    run_dir = tmp_path / "runs" / "ao"
    run_dir.mkdir(parents=True)
    (run_dir / "eval-test.json").write_text("{}")  # read only after the arguments are checked
    for note in ("ran beside a render", "gi=ran beside a render"):
        got = run("--root", str(tmp_path), "--note", note, script="bench_table1.py")
        assert got.returncode == 2 and got.stdout == ""
        (line,) = got.stderr.splitlines()
        assert f"--note {note!r}" in line and "EFFECT=TEXT" in line and "['ao']" in line


def test_bench_table1_refuses_effects_without_an_evaluated_run_before_any_work(tmp_path):
    """--effects names rows to measure again; one without an evaluated run (or no effect at all)
    is refused in one line before anything is read or timed."""
    for name in ("ao", "aa"):
        (tmp_path / "runs" / name).mkdir(parents=True)
    (tmp_path / "runs" / "ao" / "eval-test.json").write_text("{}")  # read only after the checks
    for effects, bad in (("ao,aa", "'aa'"), ("fog", "'fog'"), ("ao,", "''")):
        got = run("--root", str(tmp_path), "--effects", effects, script="bench_table1.py")
        assert got.returncode == 2 and got.stdout == ""
        (line,) = got.stderr.splitlines()
        assert f"--effects {bad}" in line and "evaluated run, of ['ao']" in line
    assert sorted(p.name for p in (tmp_path / "runs" / "ao").iterdir()) == ["eval-test.json"]


def test_bench_table1_refuses_a_command_for_an_effect_it_does_not_measure(tmp_path):
    """With --effects dof, a --command for ao (evaluated but not measured now) would be dropped:
    refused instead."""
    for name in ("ao", "dof"):
        (tmp_path / "runs" / name).mkdir(parents=True)
        (tmp_path / "runs" / name / "eval-test.json").write_text("{}")
    got = run(
        "--root", str(tmp_path), "--effects", "dof", "--command", "ao=x", script="bench_table1.py"
    )
    assert got.returncode == 2 and got.stdout == ""
    (line,) = got.stderr.splitlines()
    assert "--command 'ao=x'" in line and "['dof']" in line


def _row(effect: str, date: str, commit: str, ssim: float, cpu: str = "AMD EPYC") -> dict:
    head = [
        f"# Table 1 at the cpu profile  {date}  vm",
        f"# {cpu}, 2 threads",
        f"# commit {commit}",
    ]
    return {
        "row": {
            "ssim": ssim,
            "baseline": "gtao",
            "baseline_ssim": 0.7,
            "network_ms": 100.0,
            "baseline_ms": 90.0,
            "same_time": True,
            "holdout": None,
            "chosen": "step 10 (lowest val DSSIM)",
        },
        "trained": {"steps": 32000, "threads": 2, "train_min": 70.0},
        "time_to_shader_s": None,
        "measured": head,
        "command": f"make reproduce EFFECT={effect} PROFILE=cpu",
        "note": f"{effect} note from {date}",
        "bench": f"bench run of {date}",
        "plotted": f"plotted on {date}",
    }


def test_bench_table1_keeps_the_rows_whose_runs_are_not_here(tmp_path, monkeypatch):
    """A rerun that finds only dof's run replaces dof's row and keeps ao's and do's, each with its
    own date, CPU, commit, command and note, in the paper's order."""
    import json

    monkeypatch.syspath_prepend(str(BENCH))
    from bench_table1 import carried, markdown

    previous = tmp_path / "table1-cpu.json"
    old = {e: _row(e, "2026-12-20", "aaaaaaa", 0.5) for e in ("do", "dof", "ao")}
    previous.write_text(json.dumps({"header": [], "results": old}))
    fresh = {"dof": _row("dof", "2026-12-21", "bbbbbbb", 0.9, "Intel(R) Xeon(R) @ 2.00GHz")}
    rows = carried(previous, fresh)
    assert list(rows) == ["ao", "dof", "do"]
    assert rows["ao"] == old["ao"] and rows["do"] == old["do"] and rows["dof"] == fresh["dof"]
    assert carried(tmp_path / "none.json", fresh) == fresh
    text = "\n".join(markdown(rows, fresh["dof"]["measured"]))
    table = {line.split(" | ")[0]: line for line in text.splitlines() if line.startswith("| ")}
    assert table["| ao"].endswith("| 2026-12-20, AMD EPYC, aaaaaaa |")
    assert "| 0.500 |" in table["| ao"]
    assert table["| dof"].endswith("| 2026-12-21, Intel(R) Xeon(R) @ 2.00GHz, bbbbbbb |")
    assert "| 0.900 |" in table["| dof"]
    for words in ("ao note from 2026-12-20", "dof note from 2026-12-21", "bench run of 2026-12-20"):
        assert words in text
    assert "plots of ao, do plotted on 2026-12-20" in text
    assert "plots of dof plotted on 2026-12-21" in text


def test_bench_table1_redraws_only_fresh_rows_and_carried_rows_missing_a_picture(
    tmp_path, monkeypatch
):
    """A one-effect rerun draws that effect's PNGs, a carried row's only where one is missing."""
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_table1 import to_plot

    for e in ("ao", "do"):
        for n in ("curves", "quality-time"):
            (tmp_path / f"table1-{e}-{n}.png").write_bytes(b"png")
    (tmp_path / "table1-do-curves.png").unlink()
    rows = {e: _row(e, "2026-12-20", "aaaaaaa", 0.5) for e in ("ao", "gi", "do", "dof")}
    fresh = {"gi": rows["gi"]}
    assert to_plot(rows, fresh, tmp_path) == ["gi", "do", "dof"]
    assert to_plot({"ao": rows["ao"]}, {}, tmp_path) == []


def test_bench_table1_counts_an_effects_widths_but_not_an_effect_named_alike(tmp_path, monkeypatch):
    """runs/do-u08 is a do width; runs/dof (another effect) and runs/do-old are not."""
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_table1 import width_runs

    for name in ("do", "do-u08", "do-u032", "dof", "dof-u08", "do-old", "gi"):
        (tmp_path / name).mkdir()
    (tmp_path / "do-u016").write_text("a file, not a run")
    assert [p.name for p in width_runs(tmp_path, "do")] == ["do", "do-u032", "do-u08"]
    assert [p.name for p in width_runs(tmp_path, "dof")] == ["dof", "dof-u08"]


def _run_folder(path: Path, **settings) -> None:
    """A run folder as `dsgen train` and `evaluate` leave it, without the checkpoints."""
    import dataclasses
    import json

    from dsgen.learn.config import TrainConfig

    path.mkdir(parents=True)
    cfg = TrainConfig(**{"data": "../../aa", "out": str(path), "steps": 64000, "u0": 8, **settings})
    (path / "config.json").write_text(json.dumps(dataclasses.asdict(cfg)))
    (path / "eval-test.json").write_text(json.dumps({"overall": {"ssim": 0.97, "samples": 40}}))


def test_bench_table1_finds_an_effects_seeds_and_says_how_far_apart_they_land(
    tmp_path, monkeypatch
):
    """runs/aa-s1 and aa-s2 are seeds of aa's row; aa-u04 (a width), aa-s3 (not evaluated) and
    aa-old are not; the recipe check passes another seed, threads and out, and names u0."""
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_table1 import recipe_difference, seed_runs, spread

    _run_folder(tmp_path / "aa")
    _run_folder(tmp_path / "aa-s1", seed=1, threads=1)
    _run_folder(tmp_path / "aa-s2", seed=2)
    _run_folder(tmp_path / "aa-u04", u0=4)
    (tmp_path / "aa-s3").mkdir()
    (tmp_path / "aa-old").mkdir()
    assert [p.name for p in seed_runs(tmp_path, "aa")] == ["aa", "aa-s1", "aa-s2"]
    assert recipe_difference(tmp_path / "aa", tmp_path / "aa-s1") is None
    assert spread([{"ssim": 0.972}]) == spread([]) == "1"
    assert spread([{"ssim": 0.972}, {"ssim": 0.969}, {"ssim": 0.975}]) == "3: 0.969 to 0.975"
    two = [{"ssim": 0.756, "holdout": 0.652}, {"ssim": 0.754, "holdout": 0.644}]
    assert spread(two) == "2: 0.754 to 0.756 / 0.644 to 0.652"
    assert spread([two[0], {"ssim": 0.75, "holdout": None}]) == "2: 0.750 to 0.756"


def test_bench_table1_refuses_a_seed_run_of_another_recipe_before_any_work(tmp_path):
    """runs/aa-s1 trained at u0 4 is no seed of aa's u0-8 row: one line naming both, exit 2,
    and the results file untouched."""
    _run_folder(tmp_path / "runs" / "aa")
    _run_folder(tmp_path / "runs" / "aa-s1", seed=1, u0=4)
    results = BENCH / "results" / "table1-cpu.json"
    before = results.stat().st_mtime_ns if results.exists() else None
    got = run("--root", str(tmp_path), script="bench_table1.py")
    assert got.returncode == 2, got.stderr
    (line,) = got.stderr.splitlines()
    assert "aa-s1" in line and "u0 4, the row's run 8" in line and "--seed" in line
    assert (results.stat().st_mtime_ns if results.exists() else None) == before


def test_bench_table1_says_the_precisions_a_run_trained_at(tmp_path, monkeypatch):
    """A run resumed on a CPU without BF16 trained 'bf16 then fp32', said in the trained
    column; a run from before the rows recorded it says none, and its row no precision."""
    import json

    monkeypatch.syspath_prepend(str(BENCH))
    from bench_table1 import markdown, precisions

    from dsgen.learn.runs import read_metrics

    rows = [
        {"step": 10, "split": "train", "precision": "bf16"},
        {"step": 20, "split": "val", "dssim": 0.1},
        {"step": 20, "split": "train", "precision": "bf16"},
        {"step": 30, "split": "train", "precision": "fp32"},
    ]
    (tmp_path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert precisions(read_metrics(tmp_path)) == "bf16 then fp32"
    (tmp_path / "metrics.jsonl").write_text(json.dumps({"step": 10, "split": "train"}) + "\n")
    assert precisions(read_metrics(tmp_path)) is None
    ran = {e: _row(e, "2026-12-22", "ccccccc", 0.9) for e in ("ao", "aa")}
    ran["aa"]["trained"]["precision"] = "fp32"
    text = "\n".join(markdown(ran, ran["aa"]["measured"]))
    assert "| 32 k steps, 2 threads, fp32, 70 min |" in text
    assert "| 32 k steps, 2 threads, 70 min |" in text


def test_bench_table1_marks_a_shader_whose_cheapest_setting_is_over_the_network_time(
    tmp_path, monkeypatch
):
    """A row whose shader could not be brought down to the network's time says (over) beside
    its ms; a same-time row does not."""
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_table1 import markdown

    ran = {e: _row(e, "2026-12-25", "ddddddd", 0.8) for e in ("ao", "do")}
    ran["do"]["row"].update(same_time=False, baseline_ms=325.0)
    table = {
        line.split(" | ")[0]: line
        for line in markdown(ran, ran["do"]["measured"])
        if line.startswith("| ")
    }
    assert "| 100.0 | 325.0 (over) |" in table["| do"]
    assert "| 100.0 | 90.0 |" in table["| ao"]


@pytest.mark.parametrize(
    ("lo", "hi", "ticks"),
    [
        (60.0, 900.0, [100.0, 200.0, 500.0]),
        (250.0, 480.0, [300.0, 400.0]),
        (1.2, 4.5, [2.0, 3.0, 4.0]),
    ],
)
def test_bench_table1_labels_at_least_two_ticks_of_a_log_axis(lo, hi, ticks, monkeypatch):
    """1, 2, 5 per decade where two of them fall on the axis; every integer mantissa where the
    axis lies inside one 1-2-5 gap, as GI's 250 to 480 ms did, so its plot keeps ms labels."""
    monkeypatch.syspath_prepend(str(BENCH))
    from bench_table1 import log_subs

    subs = log_subs(lo, hi)
    decades = range(-1, 4)
    got = sorted(m * 10.0**e for e in decades for m in subs if lo <= m * 10.0**e <= hi)
    assert got == pytest.approx(ticks)
