"""`bench sim --digest`: the same episodes give the same digest, and a different play a different one."""

from __future__ import annotations

import json

from tools.bench_sim_digest import episode_digests
from tools.cli import main
from tools.datapaths import shipped_maps_dir


def test_the_digest_repeats_and_tells_episodes_apart(capsys) -> None:  # noqa: ANN001
    maps = shipped_maps_dir()
    one = episode_digests(maps, seeds=1, sakae_steps=0)
    assert one == episode_digests(maps, seeds=1, sakae_steps=0)
    assert one["test 2 fires adf omniscient"] != one["test 2 fires adf los"]  # what the team sees is in it
    two = episode_digests(maps, seeds=2, sakae_steps=0)
    assert all(two[k] != one[k] for k in one if k.startswith("test 2 fires"))
    assert main(["bench", "sim", "--digest", "--digest-seeds", "1", "--digest-sakae-steps", "0", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["digest_seeds"] == 1 and out["digests"]["test 2 fires adf los"] == one["test 2 fires adf los"]
