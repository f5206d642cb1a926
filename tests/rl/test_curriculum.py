"""Algorithm 3's stage logic, with the timeout-counts-as-success bug fixed."""

from __future__ import annotations

import pytest
import torch

from ur10rl.rl.curriculum import Curriculum, CurriculumConfig, Stage

PAPER = [
    Stage(0.10, 0.6),
    Stage(0.15, 0.7),
    Stage(0.20, 0.8),
    Stage(None, 0.85),
]  # independent of the defaults


def test_advances_only_on_a_full_window_at_the_threshold():
    c = Curriculum(CurriculumConfig(window=20, stages=PAPER))
    assert c.radius == 0.10
    assert not c.record(torch.ones(19, dtype=torch.bool))  # window not full yet
    assert c.record(torch.tensor([True]))
    assert c.stage == 1 and c.radius == 0.15 and len(c.window) == 0  # cleared
    c.record(torch.tensor([False] * 7 + [True] * 13))  # 65% < 70%
    assert c.stage == 1
    c.record(torch.tensor([True]))  # the window slides: 14 of the last 20 = 70%
    assert c.stage == 2 and c.events[-1]["stage"] == 3


def test_last_stage_never_advances_and_timeouts_are_failures():
    c = Curriculum(CurriculumConfig(window=5, stages=[Stage(0.1, 0.6), Stage(None, 0.85)]))
    c.record(torch.ones(5, dtype=torch.bool))
    assert c.is_last and c.radius is None
    c.record(torch.ones(50, dtype=torch.bool))
    assert c.stage == 1
    c2 = Curriculum(CurriculumConfig(window=5, stages=PAPER))
    c2.record(torch.zeros(5, dtype=torch.bool))  # 5 timeouts: not successes
    assert c2.stage == 0 and c2.mean() == 0.0


def test_state_round_trip():
    c = Curriculum(CurriculumConfig(window=4, stages=PAPER))
    c.record(torch.tensor([True, True, True, True, True, False]))
    d = c.state_dict()
    c2 = Curriculum(CurriculumConfig(window=4, stages=PAPER))
    c2.load_state_dict(d)
    assert (c2.stage, list(c2.window), c2.events) == (c.stage, list(c.window), c.events)


@pytest.mark.parametrize(("window", "stages", "match"), [(0, PAPER, "window"), (5, [], "at least one"),
                                                          (5, [Stage(0.1, 1.5)], "threshold")])  # fmt: skip
def test_bad_curricula_are_rejected(window, stages, match):
    with pytest.raises(ValueError, match=match):
        Curriculum(CurriculumConfig(window=window, stages=stages))


def test_episodes_of_a_stage_s_first_frames_are_not_recorded():
    # right after a stage starts only the quick successes have finished: they must not advance it
    c = Curriculum(
        CurriculumConfig(window=4, stages=[Stage(0.1, 0.5), Stage(0.2, 0.5), Stage(None, 1.0)]), 100
    )
    assert not c.record(torch.ones(10, dtype=torch.bool), step=0)
    assert not c.record(torch.ones(10, dtype=torch.bool), step=99) and c.stage == 0 and not c.window
    assert c.record(torch.ones(4, dtype=torch.bool), step=100) and c.stage == 1
    assert not c.record(torch.ones(4, dtype=torch.bool), step=150) and c.stage == 1  # settling again
    # one batch advances one stage at most: its later episodes began in the stage before
    fresh = Curriculum(c.cfg, 100)
    assert fresh.record(torch.ones(12, dtype=torch.bool), step=100) and fresh.stage == 1 and not fresh.window
    restored = Curriculum(c.cfg, 100)
    restored.load_state_dict(c.state_dict())
    assert restored.stage_start == 100 and restored.record(torch.ones(4, dtype=torch.bool), step=200)
