"""`QPolicy`: the learned strategy — features → state → action (greedy, or ε-greedy while learning) → target.

While learning (a `Sarsa` learner is given) the policy runs SARSA per brigade:

- Each brigade (keyed by its entity id, ``view.brigade_ids[me]``, so per-brigade views work) keeps its last
  (state, action). All brigades share one table, as one team sharing experience.
- **Reward is per decision**: the reward of a transition is the step reward (`step_reward`, in the table's
  reward reading ``qtable.reward``) of the view in
  which the brigade makes its next decision, plus the step rewards of any steps in between that the world
  reported with `observe(view, me)` (e.g. while the tactics refill and do not ask for a target). A world that
  calls `choose` every step gets exactly the per-step reward of seed §4.2.
- On each `choose` with fire present: a′ = ε-greedy action of the new state s′, then the update of eq. (1) for
  the previous (s, a) with (r, s′, a′), and (s′, a′) becomes the pending pair.
- **No fire** (`compute_features` is None): nothing to decide, `choose` returns None. A pending transition is
  closed as terminal (target r, no bootstrap): the fire is out, and what follows no longer depends on the
  brigade's choices. A later fire starts a fresh transition.
- `end_episode(final_view)` closes every pending transition as terminal with the final view's step reward
  (plus observed steps) and decays ε once. Do not also `choose` on the final view.

Without a learner the policy is greedy on the table (`QTable.greedy`: best known action, ties to the lowest
index, the table's default action in never-updated states) and changes nothing.
"""

from __future__ import annotations

import logging

from agent.decision import rules
from agent.decision.actions import target_of
from agent.decision.features import FeatureBins, Features, FireAnalysis, analyse, features_of, state_index
from agent.decision.qtable import QTable, QTableError
from agent.decision.reward import reward_reading, step_reward
from agent.decision.sarsa import Sarsa
from agent.fireview import FireConfig, FireView

log = logging.getLogger(__name__)


class QPolicy:
    def __init__(self, qtable: QTable, bins: FeatureBins | None = None, learner: Sarsa | None = None) -> None:
        if bins is not None and bins != qtable.bins:
            raise QTableError(f"feature bins {bins.to_json()} differ from the table's {qtable.bins.to_json()}")
        if learner is not None and learner.q is not qtable:
            raise ValueError("the Sarsa learner must update the same QTable the policy reads")
        self.qtable = qtable
        self.bins = qtable.bins
        self.learner = learner
        self.reading = reward_reading(qtable.reward)  # learning uses the reading the table was trained with
        self.name = "sarsa" if learner is not None else "qtable"
        self.updates = 0
        self._pending: dict[int, tuple[int, int]] = {}  # brigade id -> (state, action) awaiting its update
        self._accrued: dict[int, float] = {}  # brigade id -> reward of observed steps since its last decision
        self._last: dict[int, tuple[int, int] | None] = {}  # brigade id -> last (state, action), for logging
        self._reward_view: FireView | None = None
        self._reward_total = 0.0
        self._situation_view: FireView | None = None
        self._situation_cache: tuple[FireAnalysis, Features | None] | None = None

    # Strategy protocol ---------------------------------------------------------------------------------

    def choose(self, view: FireView, me: int) -> int | None:
        key = int(view.brigade_ids[me])
        analysis, features = self._situation(view)
        learner = self.learner
        reward = self._collect(key, view) if learner is not None else 0.0
        if features is None:
            if learner is not None and key in self._pending:
                s, a = self._pending.pop(key)
                learner.update(s, a, reward, None, None, terminal=True)
                self.updates += 1
            self._last[key] = None
            return None
        state = state_index(features)
        if learner is None:
            action = self.qtable.greedy(state)
        else:
            action = learner.select(state)
            previous = self._pending.get(key)
            if previous is not None:
                learner.update(previous[0], previous[1], reward, state, action)
                self.updates += 1
            self._pending[key] = (state, action)
        self._last[key] = (state, action)
        return target_of(analysis, me, action)

    def refill_threshold(self, config: FireConfig) -> int:
        return rules.refill_threshold(config)

    # Learning bookkeeping ------------------------------------------------------------------------------

    def observe(self, view: FireView, me: int) -> None:
        """Report a step in which brigade `me` made no decision, so its reward still counts."""
        key = int(view.brigade_ids[me])
        if self.learner is not None and key in self._pending:
            self._accrued[key] = self._accrued.get(key, 0.0) + self._step_total(view)

    def end_episode(self, final_view: FireView | None = None) -> int:
        """Terminal updates for every pending transition, then ε decay. Returns the number of updates."""
        done = 0
        if self.learner is not None:
            final = self._step_total(final_view) if final_view is not None else 0.0
            for key, (s, a) in sorted(self._pending.items()):
                self.learner.update(s, a, self._accrued.get(key, 0.0) + final, None, None, terminal=True)
                done += 1
            self.updates += done
            eps = self.learner.decay_epsilon()
            log.debug("episode end: %d terminal updates, epsilon now %.4f", done, eps)
        self._pending.clear()
        self._accrued.clear()
        self._last.clear()
        self._reward_view = self._situation_view = self._situation_cache = None
        return done

    def last_state(self, brigade_id: int) -> int | None:
        """State of brigade `brigade_id`'s last decision (None: none yet, or no fire then)."""
        last = self._last.get(int(brigade_id))
        return None if last is None else last[0]

    def last_action(self, brigade_id: int) -> int | None:
        last = self._last.get(int(brigade_id))
        return None if last is None else last[1]

    def _situation(self, view: FireView) -> tuple[FireAnalysis, Features | None]:
        # All brigades of a team decide on the same view object in one step: analyse it once. (A FireView is
        # one step's snapshot; a world builds a new one each step.)
        if view is not self._situation_view or self._situation_cache is None:
            analysis = analyse(view)
            self._situation_cache = (analysis, features_of(analysis, self.bins))
            self._situation_view = view
        return self._situation_cache

    def _collect(self, key: int, view: FireView) -> float:
        return self._accrued.pop(key, 0.0) + self._step_total(view)

    def _step_total(self, view: FireView) -> float:
        # Several brigades decide on the same view in one step: compute its reward once.
        if view is not self._reward_view:
            self._reward_view = view
            self._reward_total = step_reward(view, self.reading).total
        return self._reward_total
