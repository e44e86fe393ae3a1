"""Every command line's help renders: a stray ``%`` in a help string (argparse formats them) is a traceback."""

from __future__ import annotations

import argparse

import pytest

import analysis.cli
import daq.cli
import tunnel_sim.cli


def _subparsers(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


@pytest.mark.parametrize("module", [tunnel_sim.cli, daq.cli, analysis.cli], ids=["tunnel-sim", "daq", "analysis"])
def test_every_subcommand_help_renders(module):
    parser = module.build_parser()
    assert "usage" in parser.format_help()
    subcommands = _subparsers(parser)
    assert subcommands  # the probe did find the subcommands
    for name, sub in subcommands.items():
        text = sub.format_help()
        assert name in text, name
