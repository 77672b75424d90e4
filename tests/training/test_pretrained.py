"""The shipped table loads with today's feature definitions and re-evaluates to the same numbers."""

from __future__ import annotations

import pytest

from agent.decision.features import FeatureBins
from agent.decision.qtable import QTable
from tools import evaluation
from tools.cmd_evaluate import default_qtable
from tools.training import RECIPE_WORLD, TrainingWorld


@pytest.fixture(scope="module")
def pretrained() -> QTable:
    return QTable.load(default_qtable())  # raises QTableError if the feature definition or layout changed


def test_pretrained_loads_with_current_features_and_says_how_it_was_made(pretrained):
    assert pretrained.bins == FeatureBins.default()
    prov = pretrained.provenance
    assert prov["made_by"] == "firebrigade train"
    assert isinstance(prov["seed"], int)
    assert [lesson["lesson"] for lesson in prov["lessons"]] == [1, 2, 3, 4, 5, 6]
    assert prov["hyperparameters"]["alpha"] == pytest.approx(0.7)
    assert "check" in prov, "the shipped table carries its own re-evaluation figures"
    # Trained with visit counts: unvisited states fall back to the default action, not to action 0.
    assert pretrained.visits.sum() > 0 and (pretrained.visits > 0).any(axis=1).sum() < 270
    assert pretrained.reward == "paper" and pretrained.actions[pretrained.default_action] == \
        "extinguish_nearest_to_civilian"


def _check(table: QTable, spec: dict) -> dict:
    world = TrainingWorld(**{k: v for k, v in spec["world"].items() if k != "simulator"})
    ev = evaluation.evaluate(table, spec["scenarios"], seeds=spec["seeds"], strategies=spec["strategies"],
                             world=world)
    return ev.results_json()


def test_pretrained_was_trained_in_the_world_finetuning_and_the_kernel_play(pretrained):
    # The kernel's fire-era profile (fire never hurts a civilian), by line of sight: what `finetune` meets.
    assert pretrained.world_profile == "fire-era"
    assert pretrained.provenance["world"] == RECIPE_WORLD.to_json() == pretrained.provenance["check"]["world"]
    assert TrainingWorld.of_table(pretrained) == RECIPE_WORLD


def test_pretrained_reevaluates_deterministically(pretrained):
    spec = pretrained.provenance["check"]
    first = _check(pretrained, spec)
    assert first == _check(pretrained, spec), "same seeds must give the same numbers"
    assert [r["scenario"] for r in first["results"]] == [r["scenario"] for r in spec["results"]]


def test_pretrained_reevaluates_to_the_numbers_recorded_when_it_was_made(pretrained):
    # A change here means sim_lite or the decision module no longer plays this table as it did (regenerate it:
    # `firebrigade train --seed <its seed> --check --out qtables/pretrained.npz`).
    spec = pretrained.provenance["check"]
    assert _check(pretrained, spec)["results"] == spec["results"]


def test_evaluate_plays_a_table_in_its_own_world_unless_told_otherwise(pretrained):
    import argparse

    from tools.cmd_evaluate import world_for
    from tools.training import TRAINING_WORLD

    flags = argparse.Namespace(profile=None, perception=None)
    assert world_for(flags, pretrained) == RECIPE_WORLD
    assert world_for(argparse.Namespace(profile="paper", perception=None), pretrained) == \
        TrainingWorld("paper", "los", "staged")
    assert world_for(flags, None) == TRAINING_WORLD  # fixed rules only: sim_lite's default world
