"""The goal topic's books: every goal taken gets exactly one final answer, and goals that DDS dropped before
primitives_node took them are counted from the gaps in their writers' sequence numbers.

DDS numbers the samples of each writer 1, 2, 3, ... (rmw's `publication_sequence_number`). FastDDS, as shipped in
the ROS wheels, reports no `message_lost` event when a reliable reader's KEEP_LAST history overflows: the oldest
samples are replaced in silence; a hole in a writer's numbers is the only trace they leave. (It does report
`message_lost` when a KEEP_LAST writer overwrote samples it had not delivered; those leave the same holes, so the
loss counted is the larger of the two counts, not their sum.) rclpy on Jazzy gives
the sequence number but not the writer's id, so the writers are told apart by continuity: a sample extends the
stream whose last number is one less; otherwise, when every matched writer already has a stream, it is a gap in
the stream that ended closest below it; otherwise it starts a new stream (a writer that matched late: what it
published before it matched was never delivered, so it is not counted as lost).
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class SequenceGaps:
    """Samples missing from the writers' numbering, over a bounded set of streams (one per live writer)."""

    streams: list[int] = field(default_factory=list)
    """The last sequence number of each stream, most recently extended last."""
    lost: int = 0

    def take(self, seq: int, writers: int) -> int:
        """Record sample `seq` with `writers` writers matched now; the number of samples it shows lost (0 or more)."""
        gap = 0
        if seq - 1 in self.streams:
            self.streams.remove(seq - 1)
        else:
            below = [s for s in self.streams if s < seq]
            if below and len(self.streams) >= max(writers, 1):
                tail = max(below)
                self.streams.remove(tail)
                gap = seq - tail - 1
        self.streams.append(seq)
        del self.streams[:-max(writers, 1)]  # writers that went away: their streams are forgotten
        self.lost += gap
        return gap


@dataclass
class GoalLedger:
    """Counters of primitives_node's goal topic, published in its diagnostics."""

    received: int = 0
    """Goals taken from the topic."""
    answered: int = 0
    """Goals given their final status (REJECTED, SUCCEEDED or FAILED)."""
    rejected: int = 0
    busy: int = 0
    """Of the rejected: because another goal was running."""
    accepted: int = 0
    gaps: SequenceGaps = field(default_factory=SequenceGaps)
    reported_lost: int = 0
    """Samples DDS said it lost (`message_lost` events): some of the holes, reported before a later sample shows
    them."""

    @property
    def lost(self) -> int:
        """Goals published to primitives_node that DDS dropped before it took them (never answered)."""
        return max(self.gaps.lost, self.reported_lost)

    @property
    def pending(self) -> int:
        """Goals taken and not yet answered (0 or 1: the goal running)."""
        return self.received - self.answered

    def as_dict(self) -> dict[str, int]:
        return {"goals received": self.received, "goals answered": self.answered, "goals rejected": self.rejected,
                "goals rejected as busy": self.busy, "goals accepted": self.accepted, "goals pending": self.pending,
                "goals lost by DDS": self.lost}
