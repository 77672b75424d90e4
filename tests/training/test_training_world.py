"""The world a curriculum trains in is threaded from `train_curriculum(world=...)` to every lesson env."""

from __future__ import annotations

import dataclasses

import pytest

from tools.training import TRAINING_WORLD, TrainingWorld, build_lesson, lesson_spec


@pytest.fixture(scope="module")
def lesson_map():
    return build_lesson(lesson_spec(1), seed=0, n_maps=1, variants=1)[0]


def test_the_default_world_is_the_shipped_tables_world(lesson_map) -> None:
    env = lesson_map.env()
    assert (env.profile, env.perception, env.ignition_params.random_lambda) == ("paper", "omniscient", 0.0)
    assert TRAINING_WORLD.to_json() == {"profile": "paper", "perception": "omniscient", "ignitions": "staged",
                                        "simulator": "sim_lite"}


def test_another_world_reaches_the_lesson_env(lesson_map) -> None:
    kernel_like = dataclasses.replace(lesson_map, world=TrainingWorld("fire-era", "los", "profile"))
    env = kernel_like.env()
    assert (env.profile, env.perception) == ("fire-era", "los")
    assert env.ignition_params.random_lambda == pytest.approx(0.05)  # the profile's random ignitions
    assert env.world.civilian_model == "head"  # today's misc: fire does not hurt civilians


@pytest.mark.parametrize("bad, message", [(("kobe",), "unknown profile"), (("paper", "xray"), "unknown perception"),
                                          (("paper", "los", "some"), "ignitions must be")])
def test_a_bad_world_is_named(bad, message) -> None:
    with pytest.raises(ValueError, match=message):
        TrainingWorld(*bad)
