"""Per-topic sequence numbers: the gaps (messages lost between publisher and recorder) and reordering.

:class:`SequenceTracker` follows a live stream message by message (the recorder); :func:`gaps_in` finds the
same gaps in a recorded, ordered sequence column at once (the reader).

Blocks of the wrong length: every sensor block of a run must hold the run's declared block size
(:func:`declared_block_samples`: the RunInfo configuration's ``instruments.daq.block_samples``, else the
most common length of the run's sensor blocks); :func:`malformed_blocks` flags the others, which the reader
keeps out of the data and ``daq info`` counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Gap", "SequenceTracker", "gaps_in", "declared_block_samples", "malformed_blocks"]


def declared_block_samples(config_toml: str | None, lengths: Any = ()) -> int | None:
    """The block size a run declared, samples per sensor block.

    Parameters
    ----------
    config_toml : str or None
        The RunInfo's configuration TOML (``[instruments.daq] block_samples``); unreadable or absent: ignored.
    lengths : array-like of int
        The run's sensor block lengths: their most common value (the smallest on a tie) when the TOML does
        not say.

    Returns
    -------
    int or None
        None when neither says (no TOML, no block).
    """
    import tomllib

    if config_toml:
        try:
            value = tomllib.loads(config_toml).get("instruments", {}).get("daq", {}).get("block_samples")
        except (tomllib.TOMLDecodeError, AttributeError, RecursionError):
            value = None
        if isinstance(value, int) and not isinstance(value, bool) and value > 0:
            return int(value)
    lengths = np.asarray(lengths, dtype=np.int64).ravel()
    if lengths.size == 0:
        return None
    values, counts = np.unique(lengths, return_counts=True)
    return int(values[np.argmax(counts)])


def malformed_blocks(lengths: Any, declared: int | None) -> np.ndarray:
    """Boolean mask of the blocks whose length is not ``declared`` (all False when nothing is declared)."""
    lengths = np.asarray(lengths, dtype=np.int64).ravel()
    if declared is None:
        return np.zeros(lengths.shape, dtype=bool)
    return lengths != int(declared)


@dataclass(frozen=True)
class Gap:
    """Missing sequence numbers on one key expression within one run.

    ``expected_sequence`` .. ``received_sequence - 1`` were not received; ``t_s`` is the simulation time of the
    message that revealed the gap.
    """

    topic: str
    run_id: str
    expected_sequence: int
    received_sequence: int
    t_s: float

    @property
    def missing(self) -> int:
        """Number of messages missing."""
        return self.received_sequence - self.expected_sequence

    def as_dict(self) -> dict[str, Any]:
        return {"topic": self.topic, "run_id": self.run_id, "expected_sequence": self.expected_sequence,
                "received_sequence": self.received_sequence, "missing": self.missing, "t_s": self.t_s}


class SequenceTracker:
    """Per (topic, run) sequence bookkeeping: first sequence, count, gaps, duplicates / reordering.

    A recorder joining a run late starts at whatever sequence arrives first: that is not a gap
    (``first_sequence`` says where it started), unless the run began while the recorder listened
    (:meth:`expect_from_start`).
    """

    def __init__(self) -> None:
        self.next_expected: dict[tuple[str, str], int] = {}
        self.first_sequence: dict[tuple[str, str], int] = {}
        self.count: dict[tuple[str, str], int] = {}
        self.gaps: list[Gap] = []
        self.out_of_order: int = 0
        self.from_start: set[str] = set()

    def expect_from_start(self, run_id: str) -> None:
        """``run_id`` began while the recorder listened: its first message on each topic should be sequence 0,
        and a later first sequence is a gap from 0 (e.g. a node that published before the recorder matched)."""
        self.from_start.add(run_id)

    def observe(self, topic: str, run_id: str, sequence: int, t_s: float) -> Gap | None:
        """Account one message; returns the gap it reveals, if any (duplicates count as out of order)."""
        key = (topic, run_id)
        self.count[key] = self.count.get(key, 0) + 1
        expected = self.next_expected.get(key)
        if expected is None:
            self.first_sequence[key] = sequence
            self.next_expected[key] = sequence + 1
            if run_id in self.from_start and sequence > 0:
                gap = Gap(topic, run_id, 0, sequence, t_s)
                self.gaps.append(gap)
                return gap
            return None
        if sequence == expected:
            self.next_expected[key] = sequence + 1
            return None
        if sequence > expected:
            gap = Gap(topic, run_id, expected, sequence, t_s)
            self.gaps.append(gap)
            self.next_expected[key] = sequence + 1
            return gap
        self.out_of_order += 1
        return None

    def forget_run(self, run_id: str) -> None:
        """Drop the expected-sequence state of ``run_id`` (its counters restart); counts and gaps stay."""
        for key in [k for k in self.next_expected if k[1] == run_id]:
            del self.next_expected[key]


def gaps_in(topic: str, run_id: str, sequence: np.ndarray, t_s: np.ndarray) -> list[Gap]:
    """The gaps of one recorded channel.

    Parameters
    ----------
    topic, run_id : str
    sequence : ndarray of int, shape (m,)
        The channel's sequence numbers in order of arrival (sorted).
    t_s : ndarray, shape (m,)
        Simulation time of each message, s.
    """
    if sequence.size < 2:
        return []
    jumps = np.nonzero(np.diff(sequence) > 1)[0]
    return [Gap(topic, run_id, int(sequence[j] + 1), int(sequence[j + 1]), float(t_s[j + 1])) for j in jumps]
