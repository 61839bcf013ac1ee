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


def test_effect_parameters_resolve_to_the_effects_dataclass_once():
    """A mapping of strings (the command line, TOML) becomes the effect's params dataclass, which
    the kernel receives and which is written as JSON; anything else is one clear error."""
    import pytest

    from dsgen.effects.ao import AOParams
    from dsgen.pipeline.config import RenderConfig

    cfg = RenderConfig(effect="ao", params={"radius": "0.7"}).resolved()
    assert cfg.params == AOParams(radius=0.7) and cfg.resolved().params is cfg.params
    assert cfg.to_json()["params"] == cfg.effect_params_json == {**cfg.effect_params_json}
    assert cfg.effect_params_json["radius"] == 0.7
    with pytest.raises(ValueError, match=r"effect parameters 3: expected NAME=VALUE settings"):
        RenderConfig(effect="ao", params=3).resolved()
    with pytest.raises(ValueError, match="'ao' has no parameter 'sigma'"):
        RenderConfig(effect="ao", params={"sigma": "1"}).resolved()
