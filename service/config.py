"""One TOML loader for every configuration table, with the same rules everywhere.

A file holds the tables a command knows (``[service]``, ``[core]``, ``[limits]`` for the daemon;
``[vehicle]``, ``[plant]`` for the SITL). Keys are the dataclass fields of the table; an unknown
table or key, a value of the wrong kind or out of range is a :class:`ConfigError` that names it,
raised before anything flies. TOML arrays become tuples. Command-line overrides are applied on top
of the file.
"""

from __future__ import annotations

import dataclasses
import tomllib

from sitl.ball import BallConfig
from sitl.pendulum import PendulumConfig
from sitl.plant import PlantConfig
from sitl.vehicle import VehicleConfig

from .core import CoreConfig
from .daemon import ServiceConfig
from .planning.decoupling import VehicleLimits
from .planning.generator import PlannerSettings


#: ``[planner] jerk_bound`` in a service file: the daemon chooses by the autopilot's mixer
#: (:attr:`.daemon.ServiceConfig.jerk_bound_auto`)
AUTO = "auto"


class ConfigError(ValueError):
    """A configuration file or value that cannot be used; the message names it."""


def toml_value(value) -> str:
    """A scalar or array as TOML (the writers of :mod:`service.harness` and ``skylap identify``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    return repr(value)


def load_toml(path: str | None, tables: tuple[str, ...]) -> dict[str, dict]:
    """The tables of the file at ``path`` (all empty without a file)."""
    data: dict = {}
    if path:
        try:
            with open(path, "rb") as fh:
                data = tomllib.load(fh)
        except (OSError, tomllib.TOMLDecodeError) as exc:
            raise ConfigError(f"--config {path}: {exc}") from None
    unknown = set(data) - set(tables)
    if unknown:
        raise ConfigError(f"--config: unknown tables {sorted(unknown)} (use "
                          + ", ".join(f"[{t}]" for t in tables) + ")")
    for name in tables:
        if not isinstance(data.get(name, {}), dict):
            raise ConfigError(f"--config: [{name}] must be a table")
    return {name: dict(data.get(name, {})) for name in tables}


def build(cls, name: str, values: dict, **nested):
    """``cls(**values, **nested)`` with unknown keys and bad values reported for table ``name``."""
    unknown = set(values) - {f.name for f in dataclasses.fields(cls)}
    if unknown:
        raise ConfigError(f"--config: unknown [{name}] keys {sorted(unknown)}")
    values = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
    try:
        return cls(**values, **nested)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"[{name}]: {exc}") from None


def service_config(path: str | None, overrides: dict) -> ServiceConfig:
    """The daemon's configuration: the file's tables, then ``overrides`` of ``[service]`` keys."""
    tables = load_toml(path, ("service", "core", "limits", "planner"))
    defaults = CoreConfig()
    limits = build(VehicleLimits, "limits", {**dataclasses.asdict(defaults.limits), **tables["limits"]})
    chosen = dict(tables["planner"])
    auto = chosen.get("jerk_bound", AUTO) == AUTO
    if auto:
        chosen.pop("jerk_bound", None)  # the core's own, until the autopilot names its mixer
    planner = build(PlannerSettings, "planner", {**dataclasses.asdict(defaults.planner), **chosen})
    core = build(CoreConfig, "core", tables["core"], limits=limits, planner=planner)
    return build(ServiceConfig, "service", {"jerk_bound_auto": auto, **tables["service"], **overrides}, core=core)


def vehicle_config(path: str | None, overrides: dict) -> VehicleConfig:
    """The SITL's configuration: the file's tables, then ``overrides`` of ``[vehicle]`` keys."""
    tables = load_toml(path, ("vehicle", "plant", "ball", "pendulum"))
    plant = build(PlantConfig, "plant", tables["plant"])
    ball = build(BallConfig, "ball", tables["ball"])
    pendulum = build(PendulumConfig, "pendulum", tables["pendulum"])
    return build(VehicleConfig, "vehicle", {**tables["vehicle"], **overrides}, plant=plant, ball=ball,
                 pendulum=pendulum)
