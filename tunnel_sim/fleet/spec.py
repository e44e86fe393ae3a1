"""What a fleet is: its members, the product of seeds and ``--vary`` values, checked before anything starts (pure).

A member is one ``tunnel-sim campaign``: a seed, the configuration overrides of its ``--vary`` values (dotted keys
of the typed configuration, :mod:`tunnel_sim.config`), the campaign's plan and options shared by all members.
The overrides are applied to the base configuration (``--config`` or the defaults) and the result is built with
:func:`tunnel_sim.config_toml.config_from_dict`, so an unknown key, a wrong type or an out-of-range value fails
with the same :class:`~tunnel_sim.config.ConfigError` (the dotted key named) as ``tunnel-sim config``.
"""

from __future__ import annotations

import hashlib
import itertools
import re
import tomllib
from dataclasses import dataclass, field
from typing import Any, Sequence

from tunnel_sim.campaign.plan import CampaignPlan
from tunnel_sim.config import ConfigError, SimConfig, short_repr
from tunnel_sim.config_toml import config_from_dict, config_to_dict, dump_toml

__all__ = ["FleetError", "FleetSpec", "Member", "parse_seeds", "parse_vary", "member_config", "members_of",
           "MAX_MEMBERS"]

MAX_MEMBERS = 10_000
"""Most members a fleet may have (a typo like ``--seeds 1:1000000`` is refused, not queued)."""


class FleetError(RuntimeError):
    """A fleet cannot be set up or carried out (bad input, unusable output folder, unreachable scheduler)."""


def parse_seeds(text: str) -> tuple[int, ...]:
    """``"1:20"`` (inclusive) or ``"1,5,9"`` -> the seeds, in order, without repeats.

    Raises
    ------
    FleetError
        Empty, inverted (``5:1``), not integers, negative, or more than :data:`MAX_MEMBERS`.
    """
    raw = (text or "").strip()
    try:
        if ":" in raw:
            parts = raw.split(":")
            if len(parts) != 2:
                raise ValueError("expected FIRST:LAST")
            lo, hi = int(parts[0]), int(parts[1])
            if hi < lo:
                raise ValueError(f"inverted range: {hi} < {lo}")
            if hi - lo + 1 > MAX_MEMBERS:
                raise ValueError(f"{hi - lo + 1} seeds; at most {MAX_MEMBERS}")
            seeds = list(range(lo, hi + 1))
        else:
            seeds = [int(p) for p in raw.split(",") if p.strip()]
            if len(seeds) > MAX_MEMBERS:
                raise ValueError(f"{len(seeds)} seeds; at most {MAX_MEMBERS}")
    except ValueError as exc:
        detail = str(exc) if "invalid literal" not in str(exc) else "not integers"
        raise FleetError(f"--seeds {text!r}: {detail}; use FIRST:LAST (inclusive) or a,b,c") from None
    if not seeds:
        raise FleetError(f"--seeds {text!r} names no seed; use FIRST:LAST (inclusive) or a,b,c")
    if any(s < 0 or s >= 2**32 for s in seeds):
        raise FleetError(f"--seeds {text!r}: seeds are integers in [0, 2**32)")
    return tuple(dict.fromkeys(seeds))


def _parse_value(text: str) -> Any:
    """A ``--vary`` value as TOML reads it (``0.04`` a number, ``true`` a boolean), else the text as a string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except (tomllib.TOMLDecodeError, ValueError, RecursionError):
        return text


def parse_vary(items: Sequence[str]) -> dict[str, tuple[Any, ...]]:
    """``["structure.modal_damping=0.02,0.04"]`` -> ``{"structure.modal_damping": (0.02, 0.04)}``.

    Only the form is checked here (``KEY=V1,V2``, no key twice, no empty value); the keys and values are checked
    against the configuration by :func:`members_of`.
    """
    out: dict[str, tuple[Any, ...]] = {}
    for item in items or ():
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key or not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*", key):
            raise FleetError(f"--vary {item!r}: expected KEY=V1,V2,... with a dotted configuration key "
                             "(e.g. structure.modal_damping=0.02,0.04)")
        texts = [v.strip() for v in values.split(",")]
        if not texts or any(not v for v in texts):
            raise FleetError(f"--vary {item!r}: a value is empty")
        if key in out:
            raise FleetError(f"--vary {key}: given twice")
        parsed = tuple(_parse_value(v) for v in texts)
        if len(set(map(repr, parsed))) != len(parsed):
            raise FleetError(f"--vary {item!r}: a value is repeated")
        out[key] = parsed
    return out


def _set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    node = data
    parts = key.split(".")
    for i, part in enumerate(parts[:-1]):
        child = node.get(part)
        if not isinstance(child, dict):
            # the same message as an unknown key in a TOML file: the dotted path that does not exist
            where = ".".join(parts[:i + 1])
            if part not in node:
                allowed = ", ".join(sorted(node))
                raise ConfigError(where, f"unknown key (allowed: {allowed})")
            raise ConfigError(where, f"is a value, not a table: {key!r} names nothing inside it")
        node = child
    last = parts[-1]
    if last not in node:
        raise ConfigError(key, f"unknown key (allowed: {', '.join(sorted(node))})")
    if isinstance(node[last], dict):
        raise ConfigError(key, f"is a table; --vary sets a single value, got {short_repr(value)}")
    node[last] = value


def member_config(base: SimConfig, overrides: dict[str, Any]) -> SimConfig:
    """The base configuration with a member's overrides, built and range-checked like a TOML file.

    Raises
    ------
    ConfigError
        An unknown key, a wrong type or an out-of-range value (the dotted key named).
    """
    data = config_to_dict(base)
    for key, value in overrides.items():
        _set_dotted(data, key, value)
    return config_from_dict(data)


@dataclass(frozen=True)
class Member:
    """One campaign of a fleet.

    Attributes
    ----------
    index : int
        Position in the fleet (0-based; members are ordered by the ``--vary`` values, then the seed).
    seed : int
        The campaign's ``--seed`` (turbulence and noise).
    overrides : dict
        ``{dotted key: value}`` of the member's ``--vary`` values (empty without ``--vary``).
    config_toml : str
        The member's whole configuration as TOML (what its nodes and theory read).
    """

    index: int
    seed: int
    overrides: dict[str, Any]
    config_toml: str
    alpha_deg: float | None = None

    @property
    def name(self) -> str:
        """The member's folder name: ``seed<N>`` and its overrides, e.g. ``seed3_structure.modal_damping=0.04``
        (and ``_alpha<A>`` when the fleet splits the campaign's angles)."""
        parts = [f"seed{self.seed}"] + [f"{k}={_slug(v)}" for k, v in self.overrides.items()]
        if self.alpha_deg is not None:
            parts.append(f"alpha{self.alpha_deg:g}")
        return "_".join(parts)

    @property
    def config_sha256(self) -> str:
        return hashlib.sha256(self.config_toml.encode("utf-8")).hexdigest()


def _slug(value: Any) -> str:
    text = repr(value) if not isinstance(value, str) else value
    return re.sub(r"[^A-Za-z0-9.+-]", "-", text)[:40]


@dataclass(frozen=True)
class FleetSpec:
    """Everything a fleet's members share, and the fleet's identity (two fleets are the same if these are).

    Attributes
    ----------
    seeds : tuple of int
    vary : dict
        ``{dotted key: (values...)}`` in the order given.
    plan : CampaignPlan
        The campaign each member flies (angles, speeds, dwell).
    model : str
        ``"full"`` or ``"rom"``: the nodes' aerodynamics and the model's flutter speed.
    base_config_toml : str
        The base configuration (``--config`` or the defaults) as TOML.
    theory, replay : bool
        The members' theory comparison and Rerun file.
    campaign_args : tuple of str
        Further ``tunnel-sim campaign`` arguments passed to every member as they are (``--campaign-arg``).
    endpoint : str
        ``"unix"`` (a Unix socket per member, the default) or ``"tcp"`` (a free loopback port per member).
    split_angles : bool
        One member per angle of the plan as well (``tunnel-sim campaign --workers``): each flies the plan at
        its one angle.
    clearance : bool
        Each member flies the clearance plan (``tunnel-sim campaign --clearance``): the plan's angles are flown,
        its speeds and dwell are not used (the plan chooses them in flight).
    clearance_toml : str
        The ``[clearance]`` table every member's plan reads (``--clearance-config``), as TOML text; empty: the
        plan's documented defaults.
    """

    seeds: tuple[int, ...]
    vary: dict[str, tuple[Any, ...]] = field(default_factory=dict)
    plan: CampaignPlan = field(default_factory=CampaignPlan)
    model: str = "full"
    base_config_toml: str = ""
    theory: bool = True
    replay: bool = True
    campaign_args: tuple[str, ...] = ()
    endpoint: str = "unix"
    split_angles: bool = False
    clearance: bool = False
    clearance_toml: str = ""

    def __post_init__(self) -> None:
        if self.model not in ("full", "rom"):
            raise FleetError(f"model {self.model!r} is not one of full, rom")
        if self.endpoint not in ("unix", "tcp"):
            raise FleetError(f"endpoint {self.endpoint!r} is not one of unix, tcp")
        if not self.seeds:
            raise FleetError("a fleet needs at least one seed")
        if self.clearance_toml and not self.clearance:
            raise FleetError("a [clearance] table needs the clearance plan")
        if self.clearance and self.split_angles:
            raise FleetError("the clearance plan flies its angles one after the other in one member")

    def identity(self) -> dict[str, Any]:
        """What makes two fleets the same fleet (JSON-ready): a folder holding another identity is refused."""
        plan: dict[str, Any] = {"alphas_deg": list(self.plan.alphas_deg)}
        if self.clearance:  # the speeds and dwells are the plan's own choice in flight: its parameters say which
            plan["clearance_sha256"] = hashlib.sha256(self.clearance_toml.encode()).hexdigest()
        else:
            plan.update({"speeds_mps": list(self.plan.speeds_mps), "dwell_s": self.plan.dwell_s})
        return {"seeds": list(self.seeds), "vary": {k: list(v) for k, v in self.vary.items()},
                "plan": plan,
                "model": self.model, "base_config_sha256": hashlib.sha256(self.base_config_toml.encode()).hexdigest(),
                "theory": self.theory, "replay": self.replay, "campaign_args": list(self.campaign_args),
                "split_angles": self.split_angles}

    def campaign_arguments(self, alpha_deg: float | None = None) -> list[str]:
        """The ``tunnel-sim campaign`` arguments of a member (plan, model, options); ``alpha_deg``: a member that
        flies that one angle of the plan."""
        alphas = self.plan.alphas_deg if alpha_deg is None else (alpha_deg,)
        args = ["--alphas", ",".join(repr(float(a)) for a in alphas)]
        if self.clearance:  # the member's own clearance.toml (written from clearance_toml) is added by the member
            args.append("--clearance")
        else:
            args += ["--speeds", ",".join(repr(float(u)) for u in self.plan.speeds_mps),
                     "--dwell", repr(float(self.plan.dwell_s))]
        args += ["--model", self.model]
        if not self.theory:
            args.append("--no-theory")
        if not self.replay:
            args.append("--no-replay")
        return args + list(self.campaign_args)


def members_of(spec: FleetSpec, base: SimConfig) -> list[Member]:
    """Every member of the fleet, each configuration built and checked (before anything starts).

    Raises
    ------
    ConfigError
        A ``--vary`` key or value the configuration refuses (the same message as ``tunnel-sim config``).
    FleetError
        More than :data:`MAX_MEMBERS` members.
    """
    keys = list(spec.vary)
    combos = list(itertools.product(*(spec.vary[k] for k in keys))) if keys else [()]
    n = len(combos) * len(spec.seeds) * (len(spec.plan.alphas_deg) if spec.split_angles else 1)
    if n > MAX_MEMBERS:
        raise FleetError(f"{n} members; at most {MAX_MEMBERS}")
    configs = []
    for combo in combos:
        overrides = dict(zip(keys, combo))
        configs.append((overrides, dump_toml(member_config(base, overrides))))
    members: list[Member] = []
    angles: tuple[float | None, ...] = tuple(spec.plan.alphas_deg) if spec.split_angles else (None,)
    for overrides, toml_text in configs:
        for seed in spec.seeds:
            for alpha in angles:
                members.append(Member(len(members), seed, dict(overrides), toml_text, alpha))
    return members
