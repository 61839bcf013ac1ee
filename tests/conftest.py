"""Shared fixtures: the renderer variant once per session, one torch thread for small images."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="module")
def one_thread():
    """Small images gain nothing from torch threads, and lose much on a shared 2-core machine."""
    import torch

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="session")
def mi():
    """Mitsuba with dsgen's variant set (llvm_ad_rgb here) and dsgen's plugins registered."""
    from dsgen import backend

    backend.variant()
    import mitsuba

    import dsgen.render.integrators.ao  # noqa: F401

    return mitsuba
