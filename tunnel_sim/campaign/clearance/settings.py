"""The clearance plan's parameters from TOML: a ``[clearance]`` table of :class:`.planner.ClearancePlanConfig`.

Read as hostile input like the rest of the configuration (:mod:`tunnel_sim.config_toml`): bounded size, UTF-8,
parse errors, unknown keys and wrong types become one :class:`~tunnel_sim.config.ConfigError` naming the file
or the dotted key. Example::

    [clearance]
    start_speed_mps = 16.0
    bound_fraction = 0.95
    methods = ["zimmerman_weissenburger", "arma_jury"]
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping

from tunnel_sim.campaign.clearance.planner import ClearancePlanConfig
from tunnel_sim.config import ConfigError
from tunnel_sim.config_toml import dataclass_from_dict, read_toml

__all__ = ["load_clearance_config", "clearance_config_from_dict", "clearance_config_to_dict"]


def clearance_config_from_dict(data: Mapping[str, Any]) -> ClearancePlanConfig:
    """Build the plan's parameters from the ``[clearance]`` table (defaults for what is absent).

    Raises
    ------
    ConfigError
        An unknown key, a wrong type or an out-of-range value, named ``clearance.<key>``.
    """
    table = dict(data)
    methods = table.pop("methods", None)
    cfg = dataclass_from_dict(ClearancePlanConfig, table, "clearance")
    if methods is None:
        return cfg
    if not isinstance(methods, list) or not all(isinstance(m, str) for m in methods):
        raise ConfigError("clearance.methods", f"expected a list of method names, got {methods!r}"[:200])
    return dataclasses.replace(cfg, methods=tuple(methods))


def load_clearance_config(path: str | Path | None) -> ClearancePlanConfig:
    """The ``[clearance]`` table of a TOML file (None: the defaults); other tables are not read here."""
    if path is None:
        return ClearancePlanConfig()
    p = Path(path)
    data = read_toml(p)
    extra = sorted(set(data) - {"clearance"})
    if extra:
        raise ConfigError(str(p), f"unknown table(s) {', '.join(extra)}: a clearance file holds [clearance] only")
    table = data.get("clearance", {})
    if not isinstance(table, dict):
        raise ConfigError("clearance", "expected a table")
    return clearance_config_from_dict(table)


def clearance_config_to_dict(cfg: ClearancePlanConfig) -> dict[str, Any]:
    """JSON-ready dict of the parameters (for the plan table)."""
    out = dataclasses.asdict(cfg)
    out["methods"] = list(cfg.methods)
    return out
