"""Build-time pages of the documentation, each generated from the one source it documents.

An mkdocs hook (``hooks:`` in mkdocs.yml):

* the Python API: one page per package of ``src/auvtrack`` (mkdocstrings renders the
  docstrings), and the public names of ``auvtrack/__init__.py`` on the API's first page;
* the command line, from the parser ``auvtrack.cli.make_parser()``;
* the TOML schema of scenarios, vehicles and campaign specs, from the dataclasses that
  validate them (the fields, type hints and defaults ``auvtrack.schema.build`` walks, the
  units of ``auvtrack.model.units``, the checks of each ``__post_init__``);
* the output columns, metrics and NetCDF attributes, from the code that writes them.

A page asks for a generated part with a marker line ``<!-- generated: NAME -->``.
"""
from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import math
import os
import re
import sys
import textwrap
import typing
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGE = ROOT / "src" / "auvtrack"
if str(ROOT / "src") not in sys.path:  # a build without the package installed
    sys.path.insert(0, str(ROOT / "src"))

MARKER = re.compile(r"^<!-- generated: ([a-z0-9-]+) -->$", re.M)


# --- the Python API -------------------------------------------------------------------

def packages() -> list[str]:
    """The packages of auvtrack (a folder with ``__init__.py``), and its top-level modules."""
    names = [p.parent.name for p in sorted(PACKAGE.glob("*/__init__.py"))]
    mods = [p.stem for p in sorted(PACKAGE.glob("*.py")) if not p.stem.startswith("_")]
    return sorted(names + mods)


def modules_of(package: str) -> list[str]:
    folder = PACKAGE / package
    if not folder.is_dir():
        return [f"auvtrack.{package}"]
    out = [f"auvtrack.{package}"]
    out += [f"auvtrack.{package}.{p.stem}" for p in sorted(folder.glob("*.py"))
            if not p.stem.startswith("_")]
    return out


def api_page(package: str) -> str:
    lines = [f"# auvtrack.{package}", ""]
    for i, mod in enumerate(modules_of(package)):
        if i == 0 and (PACKAGE / package).is_dir():  # the package's own docstring
            lines += [f"::: {mod}", "    options:", "      show_root_heading: false",
                      "      members: false", ""]
            continue
        lines += [f"::: {mod}", "    options:", "      show_root_heading: true",
                  "      heading_level: 2", ""]
    return "\n".join(lines)


def public_api() -> list[tuple[str, list[tuple[str, str]]]]:
    """(group, [(name, module)]) of ``auvtrack._API``, in its order, grouped by its comments."""
    source = (PACKAGE / "__init__.py").read_text(encoding="utf-8")
    body = source[source.index("_API = {"):]
    body = body[: body.index("\n}\n")]
    groups: list[tuple[str, list]] = []
    for line in body.splitlines()[1:]:
        line = line.strip()
        if line.startswith("#"):
            groups.append((line.lstrip("# ").strip(), []))
        elif line.startswith('"'):
            name, module = re.findall(r'"([^"]+)"', line)
            groups[-1][1].append((name, module))
    return groups


def api_index() -> str:
    import importlib

    lines = ["Everything below is importable from the package itself, e.g. "
             "`from auvtrack import simulate, load_scenario`; each name is loaded on first "
             "use. Each links to its documentation in the module it lives in.", ""]
    for group, names in public_api():
        lines += [f"## {group.capitalize()}", "", "| name | module | what it is |",
                  "| --- | --- | --- |"]
        for name, module in names:
            obj = getattr(importlib.import_module(module), name)
            summary = (inspect.getdoc(obj) or "").split("\n\n")[0].replace("\n", " ")
            summary = re.sub(r":(?:func|class|data|meth|mod|attr):", "", summary)
            lines.append(f"| [`{name}`][{module}.{name}] | `{module}` | "
                         f"{summary.replace('|', chr(92) + '|')} |")
        lines.append("")
    return "\n".join(lines)


# --- the command line -----------------------------------------------------------------

def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return None


def _help(parser, action) -> str:
    if not action.help or action.help == argparse.SUPPRESS:
        return ""
    return parser._get_formatter()._expand_help(action).replace("|", "\\|")


def _argument_rows(parser) -> list[str]:
    rows = ["| argument | value | default | what |", "| --- | --- | --- | --- |"]
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        name = ", ".join(f"`{s}`" for s in action.option_strings) or f"`{action.dest}`"
        if action.choices is not None:
            value = " \\| ".join(f"`{c}`" for c in action.choices)
        elif action.nargs == 0:
            value = "(a flag)"
        else:  # as HTML: a | in a code span of a table cell would show its escape
            value = f"<code>{action.metavar or action.dest.upper()}</code>".replace("|", "&#124;")
        if isinstance(action, argparse._AppendAction):
            value += " (repeatable)"
        if action.required:
            default = "required"
        elif action.option_strings and action.default not in (None, False, [], argparse.SUPPRESS):
            default = f"`{action.default}`"
        else:
            default = "" if action.option_strings else "required"
        rows.append(f"| {name} | {value} | {default} | {_help(parser, action)} |")
    return rows if len(rows) > 2 else ["No options but `-h`, `--help`."]


def _usage(parser) -> str:
    """The usage lines as argparse wraps them (80 columns)."""
    return parser.format_usage().rstrip()


def cli_markdown() -> str:
    from auvtrack.cli import COMMANDS, make_parser

    os.environ["COLUMNS"] = "76"  # argparse wraps usage lines to the terminal's width
    parser = make_parser()
    sub = _subcommands(parser)
    lines = ["```text", _usage(parser), "```", "",
             "| command | what it does |", "| --- | --- |"]
    for name, (_, _, help_text) in COMMANDS.items():
        lines.append(f"| [`auvtrack {name}`](#auvtrack-{name}) | {help_text} |")
    lines.append("")
    for name in COMMANDS:
        p = sub.choices[name]
        lines += [f"## auvtrack {name} {{#auvtrack-{name}}}", "", p.description or "", "",
                  "```text", _usage(p), "```", "", *_argument_rows(p), ""]
    return "\n".join(lines)


# --- the TOML schema ------------------------------------------------------------------

# Name suffixes and the units they mean (longest first), normalized and SI.
SUFFIX_UNITS = (("_deg_per_T2", "deg/T²"), ("_deg_per_T", "deg/T"), ("_rad_per_T", "rad/T"),
                ("_U_per_T", "U/T"), ("_per_T", "1/T"), ("_m_per_s", "m/s"),
                ("_deg_per_s", "deg/s"), ("_deg", "deg"), ("_rad", "rad"), ("_L", "L"),
                ("_U", "U"), ("_T", "T"), ("_m", "m"))
POWERS = {(1, 0): ("L", "m"), (1, -1): ("U", "m/s"), (0, 1): ("T", "s"),
          (0, -1): ("1/T", "1/s")}


def _unit_tables() -> dict[str, dict[str, tuple]]:
    """Scenario table → {key: (SI key, power of L, power of T)}: the keys an SI scenario
    file reads in SI (:mod:`auvtrack.model.units`)."""
    from auvtrack.model import units

    tables = {k: dict(v) for k, v in units._INPUT.items()}
    tables["reference.y"] = {k: (k, *p) for k, p in units._SINE.items()}
    tables["reference.psi"] = {"omega": ("omega", *units._SINE["omega"])}
    tables["reference:waypoints"] = {k: (k, *p) for k, p in units._WAYPOINTS.items()}
    tables["reference:path"] = {k: (k, *p) for k, p in units._PATH.items()}
    tables["reference.pattern"] = {k: (k, *p) for k, p in units._PATTERN.items()}
    return tables


def unit_of(table: str, key: str) -> tuple[str, str]:
    """(unit in a normalized file, key and unit in an SI file) of ``table``'s ``key``."""
    spec = _unit_tables().get(table, {}).get(key)
    if spec is not None:
        si_key, a, b = spec
        norm, si = POWERS[(a, b)]
        norm = next((u for s, u in SUFFIX_UNITS if key.endswith(s)), norm)
        si = next((u for s, u in SUFFIX_UNITS if si_key.endswith(s)), si)
        return norm, (f"`{si_key}` in {si}" if si_key != key else si)
    for suffix, unit in SUFFIX_UNITS:
        if key.endswith(suffix):
            return unit, ""
    return "", ""


def _message(node, loop: dict[str, str]) -> str:
    """The text of a check's message: an f-string's fields shown as … (a loop variable as
    the name it stands for)."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return node.value
    if isinstance(node, ast.JoinedStr):
        parts = []
        for v in node.values:
            if isinstance(v, ast.Constant):
                parts.append(str(v.value))
            elif isinstance(v.value, ast.Name) and v.value.id in loop:
                parts.append(loop[v.value.id])
            else:
                parts.append("…")
        return "".join(parts)
    if isinstance(node, ast.BinOp) and isinstance(node.op, ast.Add):
        return _message(node.left, loop) + _message(node.right, loop)
    return ""


def _fields_read(node, loop: dict[str, str]) -> list[str]:
    out = []
    for n in ast.walk(node):
        if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id == "self":
            out.append(n.attr)
        elif isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id == "getattr" \
                and len(n.args) == 2 and isinstance(n.args[1], ast.Name) and n.args[1].id in loop:
            out.append(loop[n.args[1].id])
    return list(dict.fromkeys(out))


def post_init_checks(cls) -> tuple[dict[str, list[str]], list[str]]:
    """({field: [rule]}, [rules across fields]) read from ``cls.__post_init__``: each
    ``positive(name, ...)`` and each ``check(condition, message)``, a check on one field
    filed under it (a loop over names expanded)."""
    fn = cls.__dict__.get("__post_init__")
    if fn is None:
        return {}, []
    tree = ast.parse(textwrap.dedent(inspect.getsource(fn)))
    names = {f.name for f in dataclasses.fields(cls)}
    per_field: dict[str, list[str]] = {}
    general: list[str] = []

    def visit(node, loop):
        if isinstance(node, ast.For) and isinstance(node.target, ast.Name) \
                and isinstance(node.iter, ast.Tuple) \
                and all(isinstance(e, ast.Constant) for e in node.iter.elts):
            for e in node.iter.elts:
                for child in node.body:
                    visit(child, {**loop, node.target.id: e.value})
            return
        if isinstance(node, ast.For) and isinstance(node.target, ast.Name):
            for child in node.body:
                visit(child, {**loop, node.target.id: f"each of {ast.unparse(node.iter)}"})
            return
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
            if node.func.id == "positive" and node.args \
                    and isinstance(node.args[0], ast.Constant):
                per_field.setdefault(node.args[0].value, []).append("a positive finite number")
                return
            if node.func.id == "check" and len(node.args) >= 2:
                text = _message(node.args[1], loop)
                read = [n for n in _fields_read(node.args[0], loop) if n in names]
                if len(read) == 1:
                    per_field.setdefault(read[0], []).append(text)
                elif text:
                    general.append(text)
                return
        for child in ast.iter_child_nodes(node):
            visit(child, loop)

    visit(tree, {})
    return per_field, list(dict.fromkeys(general))


def _toml(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return f"{value:g}"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return str(value)


def _default(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
    else:
        return "required"
    if value is None:
        return "none"
    if dataclasses.is_dataclass(value):
        return "(its defaults)"
    if isinstance(value, tuple) and value and dataclasses.is_dataclass(value[0]):
        return f"{len(value)} entries"
    return f"`{_toml(value)}`".replace("|", "\\|")


def _nested(tp):
    """The dataclass a field holds (a table or a list of tables), or None."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, __import__("types").UnionType):
        return next((a for a in map(_nested, typing.get_args(tp)) if a), None)
    if origin is tuple:
        args = typing.get_args(tp)
        return _nested(args[0]) if len(args) == 2 and args[1] is Ellipsis else None
    return tp if dataclasses.is_dataclass(tp) else None


class Schema:
    """Markdown tables of dataclasses, each table documented once (later uses link to it)."""

    def __init__(self):
        self.done: dict[type, str] = {}
        self.out: list[str] = []

    def table(self, cls, title: str, anchor: str, units_table: str, level: int = 3,
              skip: tuple[str, ...] = (), extra_rows: tuple[str, ...] = (),
              note: str = "", prefix: str | None = None) -> None:
        """``units_table``: where :func:`unit_of` looks the keys up; ``prefix``: the
        table's name in a file (for the titles of its sub-tables)."""
        from auvtrack.schema import _type_name, key_of

        self.done[cls] = anchor
        hints = typing.get_type_hints(cls)
        checks, general = post_init_checks(cls)
        doc = inspect.getdoc(cls) or ""
        self.out += [f"{'#' * level} {title} {{#{anchor}}}", "",
                     f"Validated by `{cls.__module__}.{cls.__qualname__}`.", ""]
        if doc and cls.__doc__ is not None and "__doc__" in cls.__dict__:
            self.out += [doc, ""]
        if note:
            self.out += [note, ""]
        rows = ["| key | type | default | unit | in an SI file | allowed |",
                "| --- | --- | --- | --- | --- | --- |", *extra_rows]
        later = []
        for f in dataclasses.fields(cls):
            key = key_of(f)
            if not f.init or key in skip:
                continue
            tp = hints[f.name]
            nested = _nested(tp)
            type_name = _type_name(tp)
            if nested is not None:
                sub_anchor = self.done.get(nested) or f"{anchor}-{key}"
                is_list = typing.get_origin(tp) is tuple or "list of" in type_name
                type_name = (f"[list of tables](#{sub_anchor})" if is_list
                             else f"[table](#{sub_anchor})")
                if nested not in self.done:
                    later.append((nested, key, sub_anchor, is_list))
            unit, si = unit_of(units_table, key)
            allowed = list(checks.get(f.name, []))
            if f.metadata.get("inf"):
                allowed.append("`inf` allowed")
            rows.append(f"| `{key}` | {type_name.replace('|', '/')} | {_default(f)} | {unit} | "
                        f"{si} | {'; '.join(allowed).replace('|', '/')} |")
        self.out += rows + [""]
        if general:
            self.out += ["Checked together: " + "; ".join(general) + ".", ""]
        prefix = units_table.split(":")[0] if prefix is None else prefix
        for nested, key, sub_anchor, is_list in later:
            path = f"{prefix}.{key}" if prefix else key
            name = f"[[{path}]]" if is_list else f"[{path}]"
            self.table(nested, f"`{name}`", sub_anchor, f"{units_table.split(':')[0]}.{key}",
                       min(level + 1, 6), prefix=path)


def scenario_schema() -> str:
    from auvtrack.config import scenarios
    from auvtrack.control.laws import BUILTIN, CONTROLLERS
    from auvtrack.engine.simulate import Scenario
    from auvtrack.model.references import Shaping
    from auvtrack.model.vehicle import Coefficients, CrossflowDrag, Vehicle

    s = Schema()
    kinds_ref = ", ".join(f"`{k}`" for k in scenarios.REFERENCES)
    kinds_law = ", ".join(f"`{k}`" for k in BUILTIN)
    s.out += ["| top-level key | what |", "| --- | --- |",
              "| `name`, `description` | strings |",
              "| `vehicle` | a library name (`auvtrack vehicles`), a vehicle file, or a table "
              "`[vehicle]` with `base` (default `\"seed\"`) and changes of the [vehicle's "
              "keys](#vehicle-file) |",
              f"| `[controller]` | `kind`: {kinds_law}, a registered name or "
              "`\"package.module:Class\"`; the law's keys below |",
              f"| `[reference]` | `kind`: {kinds_ref}; the keys below, and "
              "[`shaping`, `shaping_margin`](#reference-shaping) |"]
    for key, cls in scenarios.TABLES.items():
        s.out.append(f"| `[{key}]` | [below](#{key}) |")
    for key, cls in scenarios.LISTS.items():
        s.out.append(f"| `[[{key}]]` | an array of tables, [below](#{key}) |")
    assert set(scenarios.TOP_KEYS) == {f.name for f in dataclasses.fields(Scenario)}, \
        "the scenario's top-level keys are its dataclass's fields"
    s.out.append("")
    s.done.update({Vehicle: "vehicle-file", Coefficients: "vehicle-file-coefficients",
                   CrossflowDrag: "vehicle-file-drag"})  # on the same page
    s.out += ["## `[controller]`", ""]
    for kind, cls in CONTROLLERS.items():
        s.table(cls, f'`kind = "{kind}"`', f"controller-{kind}", "controller",
                note=f"Also `\"{BUILTIN[kind]}\"`.")
    from auvtrack.control.nmpc import NMPC
    s.table(NMPC, '`kind = "nmpc"` (NMPC scenario files only)', "controller-nmpc",
            "controller", note="Read by `load_nmpc_scenario` and `auvtrack nmpc`.")
    s.out += ["## `[reference]`", ""]
    for kind, cls in scenarios.REFERENCES.items():
        s.table(cls, f'`kind = "{kind}"`', f"reference-{kind}",
                "reference:" + kind if kind in ("waypoints", "path") else "reference")
    s.table(Shaping, "Shaping (any `kind`)", "reference-shaping", "reference", level=3)
    for key, cls in {**scenarios.TABLES, **scenarios.LISTS}.items():
        title = f"`[[{key}]]`" if key in scenarios.LISTS else f"`[{key}]`"
        s.table(cls, title, key, key, level=2)
    return "\n".join(s.out)


def vehicle_schema() -> str:
    from auvtrack.model.vehicle import VEHICLE_KEYS, Vehicle

    s = Schema()
    fields = {f.name for f in dataclasses.fields(Vehicle)}
    rows = []
    for key in VEHICLE_KEYS:  # the file's keys that are no field of Vehicle
        if key == "rudder_unit":
            rows.append('| `rudder_unit` | "deg" / "rad" | `"deg"` | | | the unit the rudder '
                        "derivatives of `[coefficients]` are per (at the top of the file) |")
        elif key not in fields:
            rows.append(f"| `{key}` | | | | | read by `auvtrack.model.vehicle."
                        "vehicle_from_mapping` (see its docstring) |")
    s.table(Vehicle, "Vehicle file", "vehicle-file", "vehicle", level=2, extra_rows=tuple(rows),
            prefix="")
    return "\n".join(s.out)


SPEC_KEYS = {  # what each top-level key of a spec is (spec.TOP_KEYS is the list checked)
    "name": ("string", '`"campaign"`', "the campaign's name"),
    "description": ("string", '`""`', "what it is"),
    "scenario": ("string or table", "required", "the base scenario: a built-in name, a "
                 "scenario file (relative to the spec), or an inline `[scenario]` table"),
    "set": ("list of strings", "`[]`", "overrides of the base scenario, `\"KEY=VALUE\"` as "
            "`--set`"),
    "runs": ("integer ≥ 1", "`100`", "the number of runs (`--runs` overrides)"),
    "seed": ("integer ≥ 0", "`0`", "the campaign's seed: run i's draws and noise depend only "
             "on (seed, key, i)"),
    "chunk_runs": ("integer ≥ 1", None, "runs per results chunk (the resume granularity)"),
    "series_interval_T": ("number ≥ 0, T", "`0`", "time series saved every this long "
                          "(0: metrics only); a whole number of steps `settings.dt`"),
    "failure": ("table", "`{}`", "metric bounds: a run fails when its verdict is not stable "
                "or a metric is above its bound (the metrics below)"),
    "uncertain": ("table", "`{}`", "one distribution per scenario key (below)"),
}


def spec_schema() -> str:
    from auvtrack.config import spec
    from auvtrack.model import distributions

    assert tuple(SPEC_KEYS) == spec.TOP_KEYS, "every key of a spec is described here"
    lines = ["Read by `auvtrack.config.spec.from_data` (`load_spec`).", "",
             "| key | type | default | what |", "| --- | --- | --- | --- |"]
    for key, (tp, default, what) in SPEC_KEYS.items():
        default = default or f"`{spec.DEFAULT_CHUNK_RUNS}`"
        lines.append(f"| `{key}` | {tp} | {default} | {what} |")
    groups = ", ".join(f"`{k}` ({len(v)} keys: {', '.join(f'`{x}`' for x in v)})"
                       for k, v in spec.GROUPS.items())
    forbidden = ", ".join(f"`{k}`" for k in spec.FORBIDDEN)
    lines += ["", "### `[uncertain]` {#spec-uncertain}", "",
              "Keys are scenario keys in the grammar of `--set` ([scenario files]"
              "(../how-to/scenario-files.md#keys)); the groups " + groups + " set each of "
              "their keys alone, and an explicit key overrides its group. Not uncertain: "
              + forbidden + ". Values are in the model's normalized units.", "",
              inspect.getdoc(distributions).split("Spec tables (values in the units of the "
                                                  "quantity):")[1].strip(), "",
              "### `[failure]` metrics {#spec-failure}", "",
              ", ".join(f"`{m}`" for m in spec.METRIC_NAMES), ""]
    return "\n".join(lines)


def schema_rules() -> str:
    """The checks ``auvtrack.schema.convert`` applies to every value, with its bounds."""
    from auvtrack.schema import INT64_MAX, MAX_MAGNITUDE

    return "\n".join([
        "- an unknown key is refused, and the message lists the allowed ones;",
        "- a value must have the key's type: a number (an integer is taken as one), an "
        "integer, `true`/`false`, a string (a `kind` too), a list or a table;",
        f"- a number must be finite and within ±{MAX_MAGNITUDE:g} (`inf` only where the "
        f"table below allows it), an integer within 64 bits (±{INT64_MAX});",
        "- a single number given for a list of N numbers stands for every entry "
        "(`lambda = 5` is `lambda = [5, 5]`);",
        "- the checks in the column \"allowed\", and the checks across keys under each table.",
        "",
        "An error is one line naming the file, the table and the key, e.g. "
        "`my.toml: controller: unknown key 'lamda' (allowed: boundary_layer, design, k, lambda, "
        "switching)`, and `auvtrack` "
        "exits with status 2 before it has run or written anything."])


# --- output formats -------------------------------------------------------------------

def _unit_words(name: str) -> str:
    return next((u for s, u in SUFFIX_UNITS if name.endswith(s)), "")


def run_columns() -> str:
    from auvtrack.engine import simulate as sim

    lines = ["| column | unit |", "| --- | --- |", "| `t_T` | T |"]
    for col in (*sim.STATE_COLUMNS, *sim.REFERENCE_COLUMNS):
        lines.append(f"| `{col}` | {_unit_words(col)} |")
    lines += ["| `error_y_L`, `error_psi_deg` | L, deg |"]
    for col in sim.RUDDER_COLUMNS:
        lines.append(f"| `{col}` | {_unit_words(col)} |")
    return "\n".join(lines)


def metric_list() -> str:
    from auvtrack.campaign.chunks import cf_attrs
    from auvtrack.config.spec import METRIC_NAMES
    from auvtrack.core.sim import STATUS_NAMES

    lines = ["| metric | unit | NetCDF `units` | NetCDF `long_name` |", "| --- | --- | --- | --- |",
             f"| `verdict` | | | one of {', '.join(STATUS_NAMES)} (text) |",
             "| `reason` | | | the verdict in words |"]
    for name in METRIC_NAMES:
        attrs = cf_attrs(name)
        lines.append(f"| `{name}` | {_unit_words(name)} | `{attrs['units']}` | "
                     f"{attrs['long_name']} |")
    return "\n".join(lines)


def campaign_signals() -> str:
    from auvtrack.campaign.chunks import SIGNALS, cf_attrs

    lines = ["| variable (run, time) | `units` | `long_name` |", "| --- | --- | --- |"]
    for name in SIGNALS:
        attrs = cf_attrs(name)
        lines.append(f"| `{name}` | `{attrs['units']}` | {attrs['long_name']} |")
    return "\n".join(lines)


def law_layouts() -> str:
    """The fields a law reads: ``m`` (Measurement) and ``r`` (ReferenceSample)."""
    from auvtrack.control.contract import Measurement, ReferenceSample

    meas, ref = Measurement._fields, ReferenceSample._fields
    lines = ["| `m` (`Measurement`) | `r` (`ReferenceSample`) |", "| --- | --- |"]
    for i in range(max(len(meas), len(ref))):
        m = f"`m.{meas[i]}`" if i < len(meas) else ""
        r = f"`r.{ref[i]}`" if i < len(ref) else ""
        lines.append(f"| {m} | {r} |")
    return "\n".join(lines)


GENERATORS = {"law-layouts": law_layouts, "cli": cli_markdown, "scenario-schema": scenario_schema,
              "vehicle-schema": vehicle_schema, "spec-schema": spec_schema,
              "schema-rules": schema_rules, "run-columns": run_columns,
              "metrics": metric_list, "campaign-signals": campaign_signals,
              "api-index": api_index}


# --- the hooks ------------------------------------------------------------------------

def api_nav() -> list[dict]:
    return [{f"auvtrack.{p}": f"reference/api/{p}.md"} for p in packages()]


def on_config(config):
    """The API pages, one per package, into the nav's "Python API" list."""
    def fill(items):
        for item in items:
            if isinstance(item, dict):
                for key, value in item.items():
                    if key == "Python API" and isinstance(value, list):
                        value[:] = [v for v in value if not str(v).count("reference/api/")
                                    or "index.md" in str(v)] + api_nav()
                    elif isinstance(value, list):
                        fill(value)
    fill(config["nav"] or [])
    return config


def on_files(files, config):
    from mkdocs.structure.files import File

    for p in packages():
        files.append(File.generated(config, f"reference/api/{p}.md", content=api_page(p)))
    return files


def on_page_markdown(markdown, page, config, files):
    return MARKER.sub(lambda m: GENERATORS[m.group(1)](), markdown)


ROLE = re.compile(r":(?:func|class|data|meth|mod|attr|obj|exc):(<code>|`)")


def on_page_content(html, page, config, files):
    """Sphinx roles in docstrings (``:func:`x```) shown as the code they name."""
    return ROLE.sub(r"\1", html)
