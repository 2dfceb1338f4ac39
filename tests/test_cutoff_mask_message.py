"""Identify's refusal when every friction-mask level leaves the base regressor rank deficient
or ill-conditioned (review X3): the headline is the best level's (what the log itself
allows), and a stricter level that did worse is reported with what its masks removed,
not as the excitation's fault."""

from __future__ import annotations

import numpy as np
import pytest

from hubo_arm.stages.identify import conditioning_failure
from identification.errors import DataError
from identification.estimation.estimators import check_conditioning
from identification.logs.masks import MaskCounts

NAMES = [f"p_{k}" for k in range(6)]


def _refusal(w: np.ndarray) -> DataError:
    with pytest.raises(DataError) as caught:
        check_conditioning(w, 1e4, NAMES)
    return caught.value


def _counts(level: str, equations: int, **dropped: int) -> MaskCounts:
    counts = MaskCounts(level=level, equations=equations)
    counts.dropped.update(dropped)
    return counts


def test_the_headline_is_the_best_mask_level_and_the_masks_are_named():
    rng = np.random.default_rng(0)
    w = rng.standard_normal((200, 6))
    masked = w.copy()
    masked[:, 2] = 0.0  # the masks left no row that excites p_2: rank deficient
    weak = w.copy()
    weak[:, 5] = weak[:, 4] + 2e-5 * rng.standard_normal(200)  # ill-conditioned, full rank
    tried = [("all", _counts("all", 3423, slow=579, widened=2757), _refusal(masked)),
             ("none", _counts("none", 3423), _refusal(weak))]
    assert "rank deficient" in str(tried[0][2]) and "ill-conditioned" in str(tried[1][2])
    error = conditioning_failure("log.csv", tried, 5.0)
    text = str(error)
    head = text.split(";")[0]
    assert "ill-conditioned" in head and "rank deficient" not in head  # the best level's
    assert "with every equation kept" in head
    assert error.value == tried[1][2].value  # the best level's facts
    share = round(100 * (579 + 2757) / 3423)
    assert "the friction masks (all) made it worse" in text
    assert f"removed {share} % of the equations" in text
    assert "1/cut-off = 0.2 s" in text  # why: the widening at 5 Hz
    assert text.index("rank deficient") > text.index("made it worse")


def test_a_log_that_no_mask_level_helps_keeps_its_own_headline():
    rng = np.random.default_rng(1)
    w = rng.standard_normal((200, 6))
    w[:, 3] = 0.0  # never excited, whatever the masks
    refusal = _refusal(w)
    tried = [("all", _counts("all", 1200, slow=10, widened=20), refusal),
             ("none", _counts("none", 1200), refusal)]
    text = str(conditioning_failure("log.csv", tried, 10.0))
    assert text.startswith("log.csv: with every equation kept (friction masks none), base "
                           "regressor is rank deficient")
    assert "made it worse" not in text and "richer excitation" in text
