"""`bench sim --digest`: the same episodes give the same digest, and a different play a different one."""

from __future__ import annotations

import json

import tools.bench_sim_digest as digest
from tools.cli import main
from tools.datapaths import shipped_maps_dir


def test_the_digest_repeats_and_tells_episodes_apart() -> None:
    maps = shipped_maps_dir()
    one = digest.episode_digests(maps, seeds=1, sakae_steps=0, only="test 2 fires")
    assert set(one) == {"test 2 fires adf omniscient", "test 2 fires adf los", "all"}
    assert one == digest.episode_digests(maps, seeds=1, sakae_steps=0, only="test 2 fires")
    assert one["test 2 fires adf omniscient"] != one["test 2 fires adf los"]  # what the team sees is in it
    two = digest.episode_digests(maps, seeds=2, sakae_steps=0, only="test 2 fires adf los")
    assert two["test 2 fires adf los"] != one["test 2 fires adf los"]  # and every seed's play


def test_bench_sim_digest_cli(monkeypatch, capsys) -> None:  # noqa: ANN001
    asked = []

    def fake(maps, seeds, sakae_steps, sakae_seeds):  # noqa: ANN001, ANN202
        asked.append((seeds, sakae_steps, sakae_seeds))
        return {"a case": "ab" * 32, "all": "cd" * 32}

    monkeypatch.setattr(digest, "episode_digests", fake)
    assert main(["bench", "sim", "--digest", "--digest-seeds", "3", "--digest-sakae-steps", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out) == {"digest_seeds": 3, "digests": {"a case": "ab" * 32, "all": "cd" * 32}}
    assert asked == [(3, 0, 1)]
    assert main(["bench", "sim", "--digest", "--digest-sakae-seeds", "4", "--json"]) == 0
    assert asked[-1] == (6, 60, 4)
    capsys.readouterr()
    assert main(["bench", "sim", "--digest", "--digest-seeds", "0"]) == 2
    assert "--digest-seeds" in capsys.readouterr().err
    assert main(["bench", "sim", "--digest", "--digest-sakae-seeds", "0"]) == 2
    assert "--digest-sakae-seeds" in capsys.readouterr().err
