"""The malloc settings training runs under: a CPU training step stops faulting its pages back."""

import subprocess
import sys

import pytest

pytestmark = pytest.mark.heavy  # each case is a python process of its own with torch

STEP = """
import resource, sys
import torch
from dsgen import heap
kept = heap.keep_freed_memory() if sys.argv[1] == "keep" else None
torch.set_num_threads(1)
net = torch.nn.Sequential(
    torch.nn.Conv2d(3, 16, 3, padding=1), torch.nn.ReLU(), torch.nn.Conv2d(16, 1, 3, padding=1)
)
x = torch.randn(8, 3, 128, 128)
def step():
    net(x).square().mean().backward()
step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    step()
print(kept, (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 10)
"""


def faults_per_step(mode: str) -> tuple[str, float]:
    got = subprocess.run(
        [sys.executable, "-c", STEP, mode], capture_output=True, text=True, timeout=120, check=True
    )
    kept, faults = got.stdout.split()
    return kept, float(faults)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's mallopt")
def test_a_training_step_stops_faulting_its_activations_back_in():
    """By default glibc unmaps the step's freed activations (8 x 16 x 128 x 128 floats, 4 MiB
    each) and the next step faults them in again; with the heap kept, a fifth of that or less."""
    kept, faults = faults_per_step("keep")
    default_kept, default = faults_per_step("default")
    assert kept == "True" and default_kept == "None"
    assert default > 2000  # 6,700 measured on this VM: the waste the setting is for
    assert faults < default / 5  # 410 measured
