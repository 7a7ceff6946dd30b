"""The goal ledger's gap count: holes in a writer's sequence numbers are goals DDS dropped; interleaved writers,
late joiners and writers that went away are not."""

from __future__ import annotations

from qdp_primitives.core.ledger import GoalLedger, SequenceGaps


def test_a_contiguous_stream_loses_nothing() -> None:
    gaps = SequenceGaps()
    assert [gaps.take(s, 1) for s in range(1, 50)] == [0] * 49
    assert gaps.lost == 0


def test_a_hole_in_one_writer_is_counted() -> None:
    gaps = SequenceGaps()
    for s in (1, 2, 3, 10, 11):
        gaps.take(s, 1)
    assert gaps.lost == 6


def test_a_late_joiner_starting_above_one_is_not_a_loss() -> None:
    gaps = SequenceGaps()
    gaps.take(1, 1)
    gaps.take(2, 1)
    assert gaps.take(41, 2) == 0  # a second writer that published 40 goals before it matched
    assert gaps.take(3, 2) == 0 and gaps.take(42, 2) == 0
    assert gaps.lost == 0


def test_two_interleaved_writers_and_a_hole_in_one() -> None:
    gaps = SequenceGaps()
    for a, b in zip(range(1, 21), range(1, 21)):
        gaps.take(a, 2)
        gaps.take(b, 2)
    assert gaps.lost == 0
    gaps.take(30, 2)  # writer A jumped from 20 to 30: 9 lost
    gaps.take(21, 2)
    assert gaps.lost == 9


def test_a_writer_that_went_away_is_forgotten() -> None:
    gaps = SequenceGaps()
    for s in range(1, 6):
        gaps.take(s, 1)
    assert gaps.take(1, 1) == 0  # the only writer restarted: a new stream, not a loss
    assert gaps.streams == [1]


def test_the_ledger_reports_pending_and_lost() -> None:
    book = GoalLedger(received=5, answered=4)
    book.gaps.take(1, 1)
    book.gaps.take(4, 1)
    assert book.pending == 1 and book.lost == 2
    assert book.as_dict()["goals lost by DDS"] == 2
    book.reported_lost = 1  # DDS's own report of some of those holes: not added to them
    assert book.lost == 2
    book.reported_lost = 3  # reported before a later sample showed the hole
    assert book.lost == 3
