"""The fleet's status line and its estimate of the time left (pure: streams in memory, a clock of our own)."""

from __future__ import annotations

import io
import math

import pytest

from support.terminal import Terminal
from tunnel_sim.fleet import progress as progress_module
from tunnel_sim.fleet.progress import ProgressLine, format_duration, time_left_s


def test_time_left_counts_the_running_members_rest_and_the_queue_over_the_slots():
    # two slots; members take 100 s; one running for 30 s (70 left), one for 120 s (0 left), three queued
    assert time_left_s(100.0, [30.0, 120.0], 3, 2) == pytest.approx((70.0 + 0.0 + 300.0) / 2)
    assert time_left_s(None, [5.0], 2, 2) != time_left_s(None, [5.0], 2, 2)  # NaN: nothing finished yet
    assert time_left_s(None, [], 0, 4) == 0.0  # nothing left
    assert time_left_s(10.0, [], 4, 0) == 40.0  # no slot known: one


def test_durations_read_as_minutes_and_seconds_or_unknown():
    assert format_duration(12.4) == "12 s"
    assert format_duration(245.0) == "4 min 05 s"
    assert format_duration(math.nan) == "?" and format_duration(math.inf) == "?"
    assert format_duration(-3.0) == "0 s"


def test_on_a_terminal_the_status_is_one_line_rewritten_in_place():
    screen = Terminal()
    line = ProgressLine(screen)
    assert line.tty
    line.update("fleet: 0/4 done, 2 running, 0 failed, about ? left")
    line.update("fleet: 0/4 done, 2 running, 0 failed, about ? left")  # unchanged: nothing written
    line.update("fleet: 1/4 done, 2 running, 0 failed, about 30 s left")
    line.message("fleet: seed3 failed: boom")
    line.update("fleet: 4/4 done, 0 running, 1 failed, about 0 s left")
    line.close()
    text = screen.getvalue()
    assert text.count("fleet: 0/4 done") == 1
    # the message is a line of its own: the status is wiped first, then drawn again below it
    before, after = text.split("fleet: seed3 failed: boom\n")
    assert "\n" not in before and before.endswith("\r" + " " * len("fleet: 1/4 done, 2 running, 0 failed, about 30 s left") + "\r")
    assert after == "\rfleet: 4/4 done, 0 running, 1 failed, about 0 s left\n"
    # a shorter status pads over the longer one before it
    screen2 = Terminal()
    line2 = ProgressLine(screen2)
    line2.update("fleet: 10/12 done, about 1 min 40 s left")
    line2.update("fleet: 12/12 done")
    assert screen2.getvalue().endswith("\rfleet: 12/12 done" + " " * len(", about 1 min 40 s left"))


def test_off_a_terminal_the_status_is_plain_lines_at_most_every_interval_unless_urgent(monkeypatch):
    clock = [1000.0]
    monkeypatch.setattr(progress_module.time, "monotonic", lambda: clock[0])
    log = io.StringIO()
    line = ProgressLine(log, min_interval_s=5.0)
    assert not line.tty
    line.update("fleet: 0/4 done, 2 running")
    clock[0] += 1.0
    line.update("fleet: 0/4 done, 2 running, about 60 s left")  # changed, but too soon: not written
    line.update("fleet: 1/4 done, 2 running", urgent=True)  # a member finished: at once
    clock[0] += 6.0
    line.update("fleet: 1/4 done, 2 running")  # unchanged: not written
    line.update("fleet: 1/4 done, 2 running, about 40 s left")
    line.message("fleet: seed2 failed: boom")
    line.close()
    assert log.getvalue() == ("fleet: 0/4 done, 2 running\nfleet: 1/4 done, 2 running\n"
                              "fleet: 1/4 done, 2 running, about 40 s left\nfleet: seed2 failed: boom\n")
    assert "\r" not in log.getvalue()


def test_a_stream_that_cannot_say_is_not_a_terminal():
    class Closed(io.StringIO):
        def isatty(self) -> bool:
            raise ValueError("I/O operation on closed file")

    assert not ProgressLine(Closed()).tty
