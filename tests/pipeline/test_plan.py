"""The render plan (`pipeline/plan.py`): held-out recipes keep the test scenes with other
generator seeds (`render --holdout`; the held-out set rendered and evaluated apart is in
tests/assess/test_heldout.py)."""

from __future__ import annotations

import numpy as np
import pytest

from dsgen.pipeline.plan import HOLDOUT_SEED, holdout_recipes
from dsgen.scene.model import SceneError
from dsgen.scene.recipe import builtin_recipes, load


def test_holdout_recipes_keep_test_scenes_with_other_generator_seeds():
    builtin = builtin_recipes()
    got = holdout_recipes(list(builtin.values()))
    assert {r.name for r in got} == {r.name for r in builtin.values() if r.split == "test"}
    for r in got:
        assert r.seed == builtin[r.name].seed + HOLDOUT_SEED
    temple = builtin["temple"]
    before, after = load(temple), load(holdout_recipes([temple])[0])
    assert sum(len(o.vertices) for o in before.objects) != sum(
        len(o.vertices) for o in after.objects
    ) or not np.allclose(before.objects[0].vertices, after.objects[0].vertices)
    with pytest.raises(SceneError, match="none of the scenes .* is a test scene"):
        holdout_recipes([r for r in builtin.values() if r.split == "train"])
