"""Scenario files (TOML): loading, ``--set`` overrides, validation, and the built-ins.

A scenario file has the top-level keys ``name``, ``description`` and the tables
``vehicle`` (``coefficients``, ``drag``), ``controller`` (``kind`` = a law's name or
``module:Class``, then its gains), ``reference`` (``kind`` = sines | waypoints),
``initial``, ``rudders``, ``noise``, ``settings``, and the arrays of tables
``disturbances`` and ``variations``. Every key is checked; see ``scenarios/*.toml``.
"""
from __future__ import annotations

import copy
import dataclasses
import tomllib
import warnings
from importlib import resources
from pathlib import Path

from auvtrack.model import keys
from auvtrack.model.actuators import Rudders
from auvtrack.schema import ConfigError, build, key_of, out_of_range
from auvtrack.control.laws import CONTROLLERS, SPRWarning, controller_class
from auvtrack.model.currents import Current
from auvtrack.model.disturbances import ParameterVariation, SensorNoise, StepDisturbance
from auvtrack.control.guidance import Path as PathReference
from auvtrack.model.references import Shaping, SumOfSines, Waypoints
from auvtrack.engine.simulate import Initial, Scenario, Settings
from auvtrack.model.units import check_units, scenario_to_normalized
from auvtrack.model.vehicle import vehicle_from_mapping, vehicle_mapping_for_scenario

REFERENCES = {"sines": SumOfSines, "waypoints": Waypoints, "path": PathReference}
TABLES = {"initial": Initial, "rudders": Rudders, "noise": SensorNoise, "settings": Settings,
          "current": Current}
LISTS = {"disturbances": StepDisturbance, "variations": ParameterVariation}
TOP_KEYS = ("name", "description", "vehicle", "controller", "reference", *TABLES, *LISTS,
            "estimator", "sensors")


def builtin_dir():
    return resources.files("auvtrack") / "data" / "scenarios"


def builtin_names() -> list[str]:
    return sorted(p.name[:-5] for p in builtin_dir().iterdir() if p.name.endswith(".toml"))


def read_text(path: Path) -> str:
    """A UTF-8 text file, or one line saying why not."""
    try:
        return path.read_text(encoding="utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(f"{path}: not UTF-8 text (byte {e.start})") from None
    except OSError as e:
        raise ConfigError(f"{path}: cannot read: {e.strerror}") from None


def read_source(source: str) -> tuple[dict, str]:
    """(raw mapping, label) for a built-in name or a TOML file path."""
    path = Path(source)
    if source in builtin_names():
        text, label = (builtin_dir() / f"{source}.toml").read_text(), source
    elif path.suffix == ".toml" or path.exists():
        if path.is_dir():
            raise ConfigError(f"{source}: is a directory, not a scenario file")
        if not path.is_file():
            raise ConfigError(f"{source}: no such scenario file")
        text, label = read_text(path), str(path)
    else:
        raise ConfigError(f"unknown scenario {source!r} (built-in: {', '.join(builtin_names())};"
                          " or give a .toml file)")
    try:
        return tomllib.loads(text), label
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{label}: invalid TOML: {e}") from None


def parse_override(text: str) -> tuple[str, object]:
    """``KEY=VALUE`` → (key, value), in the grammar of :mod:`auvtrack.model.keys`; VALUE is read
    as a TOML value, else a string."""
    return keys.parse_assignment(text, "--set")


def apply_override(data: dict, key: str, value, text: str) -> None:
    """Set ``key`` (any form of the key grammar, aliases included) in raw scenario tables.
    An index picks the entry of the list as validated: a list a file gives in short form
    (``lambda = 5`` for both channels, ``gamma = [0.01]`` for all eight) is written out in
    full first, so that ``--set`` means what a sweep axis of the same key means."""
    where = f"--set {text}"
    for path in keys.mapping_targets(data, key, where, default_reference_mapping):
        _write_out_lists(data, path)
        keys.set_path(data, path, value, where)


def _write_out_lists(data: dict, path: str) -> None:
    parts = path.split(".")
    built = None
    for i, part in enumerate(parts):
        if not part.isdigit() or i == 0:
            continue
        if built is None:
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore", SPRWarning)
                    built = from_mapping(copy.deepcopy(data), "")
            except ConfigError:
                return  # not valid yet: the raw lists are all there is
        try:
            full = keys.get_value(built, ".".join(parts[:i]))
        except ConfigError:
            return
        raw = keys.raw_at(data, parts[:i])
        if isinstance(full, tuple) and not (isinstance(raw, list) and len(raw) == len(full)):
            keys.set_path(data, ".".join(parts[:i]),
                          [to_mapping(x) if dataclasses.is_dataclass(x) else x for x in full], "")


def to_mapping(obj) -> dict:
    """A frozen configuration written back as the tables of a scenario file."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if v is None or not f.init:
            continue
        if dataclasses.is_dataclass(v):
            v = to_mapping(v)
        elif isinstance(v, tuple):
            v = [to_mapping(x) if dataclasses.is_dataclass(x) else x for x in v]
        out[key_of(f)] = v
    return out


def _kind_of(obj, registry) -> str:
    return next((k for k, cls in registry.items() if type(obj) is cls),
                getattr(obj, "kind", type(obj).__name__))


def scenario_mapping(scenario: Scenario) -> dict:
    """The full tables of a scenario, every default written out (``kind`` included)."""
    data = to_mapping(scenario)
    for key, registry in (("controller", CONTROLLERS), ("reference", REFERENCES)):
        data[key] = {"kind": _kind_of(getattr(scenario, key), registry), **data[key]}
    return data


def canonical_text(scenario: Scenario) -> str:
    """One text per scenario (JSON, sorted keys): what its provenance hash is taken of."""
    import json

    return json.dumps(scenario_mapping(scenario), sort_keys=True)


def default_reference_mapping() -> dict:
    return scenario_mapping(Scenario())["reference"]


def from_mapping(data: dict, label: str) -> Scenario:
    """Validate a raw scenario mapping into a :class:`Scenario`."""
    unknown = [k for k in data if k not in TOP_KEYS]
    if unknown:
        raise ConfigError(f"{label}: unknown key {unknown[0]!r} (allowed: {', '.join(TOP_KEYS)})")
    kwargs = {}
    for key in ("name", "description"):
        if key in data:
            if not isinstance(data[key], str):
                raise ConfigError(f"{label}: {key} must be a string")
            kwargs[key] = data[key]
    # The vehicle: a library name, a file, or a table of overrides (see vehicle.py).
    base_map, vehicle_map = vehicle_mapping_for_scenario(data.get("vehicle", {}),
                                                         f"{label}: vehicle")
    vehicle = kwargs["vehicle"] = vehicle_from_mapping(vehicle_map, f"{label}: vehicle")
    settings = data.get("settings")
    units_si = False
    if isinstance(settings, dict) and "units" in settings:  # an SI file: see units.py
        if check_units(settings["units"], f"{label}: settings.units") == "si":
            data = scenario_to_normalized(data, vehicle, label)
            units_si = True
    for key, registry in (("controller", CONTROLLERS), ("reference", REFERENCES)):
        if key in data:
            table = dict(data[key]) if isinstance(data[key], dict) else None
            if table is None:
                raise ConfigError(f"{label}: {key} must be a table")
            kind = table.pop("kind", None)
            if key == "reference":
                table.pop("shaping", None), table.pop("shaping_margin", None)
            if key == "controller":
                cls = controller_class(kind, f"{label}: {key}.kind")
                _controller_on_vehicle(cls, table, vehicle, base_map, label)
            elif isinstance(kind, str) and kind in registry:
                cls = registry[kind]
            else:
                raise ConfigError(f"{label}: {key}.kind must be one of {', '.join(registry)}, "
                                  f"got {kind!r}")
            kwargs[key] = build(cls, table, f"{label}: {key}")
    for key, cls in TABLES.items():
        if key in data:
            if not isinstance(data[key], dict):
                raise ConfigError(f"{label}: {key} must be a table")
            kwargs[key] = build(cls, data[key], f"{label}: {key}")
    if "rudders" not in kwargs:  # the vehicle file's [actuators], else the default rudders
        kwargs["rudders"] = vehicle.default_rudders()
    for key, cls in LISTS.items():
        if key in data:
            items = data[key]
            if not isinstance(items, list) or not all(isinstance(x, dict) for x in items):
                raise ConfigError(f"{label}: {key} must be an array of tables ([[{key}]])")
            kwargs[key] = tuple(build(cls, x, f"{label}: {key}[{i}]") for i, x in enumerate(items))
    if "estimator" in data or "sensors" in data:  # the navigation filter (model.sensors)
        _estimator_tables(data, kwargs, vehicle, units_si, label)
    shaping = None
    if isinstance(data.get("reference"), dict):
        shaping = reference_shaping(data["reference"], f"{label}: reference")
    try:
        scenario = Scenario(**kwargs)
        if shaping is not None and shaping.mode != "none":
            scenario = shape_reference(scenario, shaping)
        scenario.kernel_inputs()  # checks across tables (e.g. a parameter varied twice)
    except ValueError as e:
        if isinstance(e, ConfigError):
            raise
        raise ConfigError(f"{label}: {e}") from None
    except ArithmeticError as e:
        raise out_of_range(label, {}, e) from None
    return scenario


def _estimator_tables(data: dict, kwargs: dict, vehicle, si: bool, label: str) -> None:
    """``[estimator]`` and ``[[sensors]]`` (``auvtrack.model.sensors``) into ``kwargs``; a
    filter needs sensors, and ``[noise]`` beside it may only set the seed."""
    from auvtrack.model.sensors import estimator_from_mapping, sensors_from_list

    if "sensors" in data:
        kwargs["sensors"] = sensors_from_list(data["sensors"], f"{label}: sensors", vehicle, si)
    if "estimator" not in data:
        raise ConfigError(f"{label}: [[sensors]] without [estimator] (the filter that fuses "
                          "them)")
    kwargs["estimator"] = estimator_from_mapping(data["estimator"], f"{label}: estimator",
                                                 vehicle, si)
    if not kwargs.get("sensors"):
        raise ConfigError(f"{label}: [estimator] needs [[sensors]]")
    noise = kwargs.get("noise")
    if noise is not None and any(noise.std()):
        raise ConfigError(f"{label}: noise: with [estimator] the sensors carry their noise; "
                          "[noise] may only set seed")
    settings = kwargs.get("settings")
    if settings is None or not settings.control_period > 0:
        raise ConfigError(f"{label}: [estimator] needs settings.control_period > 0 (the law "
                          "is sampled and held on the estimate)")


def reference_shaping(table: dict, where: str) -> Shaping:
    """``[reference] shaping = "none" | "time_scale" | "join" | "both"`` and
    ``shaping_margin`` (see :class:`auvtrack.model.references.Shaping`)."""
    return build(Shaping, {k: table[k] for k in ("shaping", "shaping_margin") if k in table},
                 where)


def shape_reference(scenario: Scenario, shaping: Shaping) -> Scenario:
    """The scenario with its reference shaped to its rudders (a warning if it cannot be)."""
    import warnings

    from auvtrack.model.shaping import shape

    if isinstance(scenario.reference, PathReference):
        raise ConfigError(f"{scenario.name}: reference.shaping applies to time references; a "
                          "path is shaped by its fillet_radius")
    shaped, outcome = shape(scenario, shaping)
    if not outcome.feasible:
        warnings.warn(f"{scenario.name}: reference shaping ({shaping.mode}) cannot meet the "
                      f"rudder limit: {outcome.reason}", stacklevel=3)
    return shaped


def _controller_on_vehicle(cls, table: dict, vehicle, base_map: dict, label: str) -> None:
    """A law's design model is the scenario's library vehicle (``[vehicle.coefficients]``
    changes the truth only), with ``[controller.design]`` changes in that vehicle's units;
    a two-rudder law on a single-rudder vehicle is refused."""
    if getattr(cls, "needs_two_rudders", True):
        try:
            vehicle.check_two_rudders(getattr(cls, "kind", cls.__name__))
        except ConfigError as e:
            raise ConfigError(f"{label}: {e}") from None
    if "design" in {f.name for f in dataclasses.fields(cls)}:
        design = table.get("design", {})
        if isinstance(design, dict):
            base = dict(base_map.get("coefficients", {}))
            base["rudder_unit"] = base_map.get("rudder_unit", "deg")
            table["design"] = {**base, **design}


def load_scenario(source: str, overrides: list[str] = ()) -> Scenario:
    """A built-in scenario name or a TOML file, with ``KEY=VALUE`` overrides applied."""
    data, label = read_source(source)
    data = copy.deepcopy(data)
    for text in overrides:
        key, value = parse_override(text)
        apply_override(data, key, value, text)
    return from_mapping(data, label)


def describe_builtins() -> list[tuple[str, str]]:
    out = []
    for name in builtin_names():
        data, _ = read_source(name)
        out.append((name, data.get("description", "")))
    return out


# --- NMPC scenario files ----------------------------------------------------------------

def nmpc_builtin_path(name: str):
    from importlib import resources

    return resources.files("auvtrack") / "data" / "scenarios" / "nmpc" / f"{name}.toml"


def load_nmpc_scenario(source: str):
    """(Scenario, NMPC) from a scenario file whose ``[controller]`` has ``kind = "nmpc"``
    (a built-in name such as ``baseline-nmpc`` or a path). The scenario's own controller
    is a placeholder whose command is never applied."""
    from pathlib import Path

    from auvtrack.control.nmpc import NMPC

    path = nmpc_builtin_path(source)
    if path.is_file():
        text, label = path.read_text(encoding="utf-8"), source
    else:
        text, label = read_text(Path(source)), source
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{label}: invalid TOML: {e}") from None
    table = dict(data.get("controller") or {})
    if table.pop("kind", None) != "nmpc":
        raise ConfigError(f"{label}: controller.kind must be \"nmpc\"")
    config = build(NMPC, table, f"{label}: controller")
    rest = {k: v for k, v in data.items() if k != "controller"}
    if "estimator" in rest or "sensors" in rest:
        raise ConfigError(f"{label}: [estimator]: the NMPC baseline flies on the true state, "
                          "not on a filter's estimate (not supported); remove [estimator] "
                          "and [[sensors]]")
    return from_mapping(rest, label), config
