"""scripts/reproduce.sh, the Table 1 row job, with a stand-in dsgen that records its calls: the
steps each profile gives, a bad profile refused, and a run that survives its script being edited
while it runs (bash reads a script as it goes: an editor saving it in place mid-run must not
rerun or skip steps)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "reproduce.sh"

FAKE = """#!/usr/bin/env bash
echo "$*" >> "$CALLS"
if [ -n "${EDIT:-}" ] && [ ! -e "$EDIT.done" ]; then
    touch "$EDIT.done"
    { printf '# %s\\n' $(seq 1 40); cat "$EDIT"; } > "$EDIT.new" && cat "$EDIT.new" > "$EDIT"
fi
"""


def reproduce(tmp_path: Path, *args: str, edit: bool = False) -> tuple[int, str, list[str]]:
    """Run a copy of the script in tmp_path with the stand-in; exit code, stderr, the calls."""
    script = tmp_path / "reproduce.sh"
    shutil.copy(SCRIPT, script)
    fake = tmp_path / "dsgen"
    fake.write_text(FAKE)
    fake.chmod(0o755)
    calls = tmp_path / "calls.txt"
    env = {"PATH": "/usr/bin:/bin", "DSGEN": str(fake), "CALLS": str(calls)}
    if edit:
        env["EDIT"] = str(script)
    got = subprocess.run(
        ["bash", str(script), *args], cwd=tmp_path, env=env, capture_output=True, text=True
    )
    lines = calls.read_text().splitlines() if calls.exists() else []
    return got.returncode, got.stderr, lines


@pytest.mark.parametrize(
    ("effect", "steps", "recipe"),
    [
        ("ao", 64000, {}),
        ("aa", 64000, {}),
        ("gi", 60000, {"--u0": "8", "--levels": "6", "--lr": "0.0003"}),
        ("sss", 32000, {}),
        ("dof", 26000, {}),
        ("multi", 20000, {}),
        ("ibl", 12000, {}),
    ],
)
def test_the_cpu_profile_renders_trains_evaluates_and_reports(tmp_path, effect, steps, recipe):
    """Render, the held-out render, train to the profile's steps and recipe (u0-8 networks twice
    the u0-16 ones' steps, gi at u0 8, 6 levels and lr 0.0003 for 60 k, dof's slower u0-16
    network 13/16, multi's 5/8 and ibl's per-pixel u0-300 network 3/8 of them, to fit two hours;
    Table 1's width and the default lr elsewhere), evaluate on test and held-out, report: once
    each, in order."""
    code, err, calls = reproduce(tmp_path, effect, "cpu")
    assert code == 0, err
    assert [c.split()[0] for c in calls] == [
        "render", "render", "train", "evaluate", "evaluate", "report",
    ]  # fmt: skip
    assert "--holdout" in calls[1].split() and "--holdout" not in calls[0].split()
    train = calls[2].split()
    assert train[train.index("--steps") + 1] == str(steps) and "--resume" in train
    for flag in ("--u0", "--levels", "--lr"):
        assert (train[train.index(flag) + 1] if flag in train else None) == recipe.get(flag)
    assert calls[4].split()[2] == f"data/reproduce/cpu/holdout/{effect}"


def test_an_edit_of_the_script_mid_run_changes_nothing(tmp_path):
    """Forty lines written in front of the script, in place, during its first render shift every
    offset: the run still makes its six calls once each and exits 0."""
    code, err, calls = reproduce(tmp_path, "gi", "quick", edit=True)
    assert code == 0, err
    assert [c.split()[0] for c in calls] == [
        "render", "render", "train", "evaluate", "evaluate", "report",
    ]  # fmt: skip
    assert (tmp_path / "reproduce.sh").read_text().startswith("# 1\n")  # the edit happened


def test_an_unknown_profile_is_one_line_exit_2_and_runs_nothing(tmp_path):
    code, err, calls = reproduce(tmp_path, "ao", "gpu")
    assert code == 2
    assert err.strip().splitlines() == [
        "reproduce: unknown profile 'gpu'; expected quick, cpu or paper"
    ]
    assert calls == []


def test_make_reproduce_passes_run_data_and_holdout_through(tmp_path):
    """RUN, DATA and HOLDOUT from the environment reach the script through `make reproduce`:
    a Makefile variable named RUN (the demo's) once shadowed RUN, and a width run trained into
    data/runs/demo-ao instead (`-o setup`: the stand-in needs no venv)."""
    fake = tmp_path / "dsgen"
    fake.write_text(FAKE)
    fake.chmod(0o755)
    calls = tmp_path / "calls.txt"
    places = {k: str(tmp_path / k.lower()) for k in ("RUN", "DATA", "HOLDOUT")}
    env = {"PATH": "/usr/bin:/bin", "DSGEN": str(fake), "CALLS": str(calls), **places}
    got = subprocess.run(
        ["make", "-s", "-C", str(SCRIPT.parents[1]), "-o", "setup", "reproduce", "EFFECT=aa"],
        env=env,
        capture_output=True,
        text=True,
    )
    assert got.returncode == 0, got.stderr
    train, evaluate, held = (c.split() for c in calls.read_text().splitlines()[2:5])
    assert train[:3] == ["train", places["DATA"], "--out"] and train[3] == places["RUN"]
    assert evaluate[1:3] == [places["RUN"], places["DATA"]]
    assert held[1:3] == [places["RUN"], places["HOLDOUT"]]
