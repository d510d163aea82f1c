"""The learner registry: every entry names a recipe that exists and flags that recipe accepts."""

from __future__ import annotations

import importlib

import pytest

from train.learners import LEARNERS, get_learner


@pytest.mark.parametrize("name", sorted(LEARNERS))
def test_every_learner_runs_a_recipe_that_accepts_its_flags(name):
    learner = LEARNERS[name]
    recipe = importlib.import_module(learner.module)
    if hasattr(recipe, "parse_args"):
        recipe.parse_args([*learner.flags, "--scenario", "open_water"])
    else:  # a sibling recipe of train.ppo: its main parses train.ppo's arguments with its own defaults
        from train import ppo

        ppo.parse_args([*learner.flags, "--scenario", "open_water"], getattr(recipe, "SCRATCH_DEFAULTS", None))
    assert learner.name == name and learner.policy and learner.description


def test_an_unknown_learner_is_refused_listing_the_known_ones():
    with pytest.raises(ValueError, match="unknown learner 'dqn'; known: ppo"):
        get_learner("dqn")
