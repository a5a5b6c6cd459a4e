"""Reading, validating, changing and writing scenarios."""

from __future__ import annotations

import copy
import re
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

import tomli_w
from pydantic import ValidationError

from imptune.scenario.schema import Scenario


class ScenarioError(ValueError):
    """A scenario that does not validate; the message names every bad field."""


#: what a union member's type tag (pydantic puts it into an error's location) accepts
_TAG_NAMES = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a text"}
#: errors that only say the input is of another member's type
_TYPE_ERRORS = {
    "float_type", "float_parsing", "int_type", "int_parsing", "int_from_float", "list_type",
    "bool_type", "bool_parsing", "string_type", "dict_type", "model_type",
    "model_attributes_type",
}  # fmt: skip
#: a message that starts with a field name (a nested model's check names its own field)
_NAMED = re.compile(r"^([A-Za-z_]\w*(?:\[\d+\])*(?:\.[A-Za-z_]\w*(?:\[\d+\])*)*): ")


def _is_tag(part: Any) -> bool:
    """Whether a location part is pydantic's tag of a union member (never a field name)."""
    text = str(part)
    return part in _TAG_NAMES or "-" in text or "[" in text


def _tag_name(tag: str) -> str:
    if tag.startswith("list["):
        inner = _tag_name(tag[5:-1])
        return "a list of numbers" if inner == "a number" else "a list"
    return _TAG_NAMES.get(tag.removeprefix("constrained-"), tag)


def _loc(loc: tuple[Any, ...], key: bool = False) -> str:
    """A location as a dotted path; ``key``: its last part is a key the user wrote."""
    out = ""
    for k, part in enumerate(loc):
        if isinstance(part, int):
            out += f"[{part}]"
        elif _is_tag(part) and not (key and k == len(loc) - 1):
            continue
        else:
            out += ("." if out else "") + str(part)
    return out


def _merge_unions(errors: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One error per field of a union (``1.0 | list[float]``), not one per member.

    A member whose type did not fit says nothing about the value: of the
    members' errors, the ones about the value are kept; when every member's type
    failed, one error says which types the field takes.
    """
    order: list[Any] = []
    groups: dict[str, list[dict[str, Any]]] = {}
    for e in errors:
        tags = [p for p in e["loc"] if isinstance(p, str) and _is_tag(p)]
        if not tags or e["type"] == "extra_forbidden":
            order.append(e)
            continue
        key = _loc(e["loc"])
        if key not in groups:
            groups[key] = []
            order.append(key)
        groups[key].append({**e, "tag": tags[-1]})
    merged: list[dict[str, Any]] = []
    for e in order:
        if isinstance(e, dict):
            merged.append(e)
            continue
        members = groups[e]
        about_value = [m for m in members if m["type"] not in _TYPE_ERRORS]
        if about_value:
            merged.extend(about_value)
            continue
        kinds = " or ".join(dict.fromkeys(_tag_name(m["tag"]) for m in members))
        first = members[0]
        merged.append({**first, "type": "union_type",
                       "msg": f"expected {kinds}, got {first['input']!r}"})  # fmt: skip
    return merged


_MESSAGES = {
    "greater_than": lambda c: f"must be > {c['gt']}",
    "greater_than_equal": lambda c: f"must be >= {c['ge']}",
    "less_than": lambda c: f"must be < {c['lt']}",
    "less_than_equal": lambda c: f"must be <= {c['le']}",
    "extra_forbidden": lambda c: "unknown key",
    "missing": lambda c: "required",
    "finite_number": lambda c: "must be a finite number",
}


def format_validation_error(err: ValidationError, prefix: str = "") -> str:
    lines = []
    for e in _merge_unions(err.errors()):
        where = _loc(e["loc"], key=e["type"] == "extra_forbidden")
        where = f"{prefix}{'.' if prefix and where else ''}{where}" or "scenario"
        make = _MESSAGES.get(e["type"])
        msg = make(e.get("ctx", {})) if make else e["msg"]
        msg = msg.removeprefix("Value error, ")
        if e["type"] == "literal_error":
            msg = f"must be one of {e['ctx']['expected']}, got {e['input']!r}"
        named = _NAMED.match(msg)
        if named and where != "scenario":
            # a nested model's check names its field: field and table read as one path
            lines.append(f"{where}.{msg}")
        else:
            # a cross-field check already names its field
            lines.append(msg if where == "scenario" and ": " in msg else f"{where}: {msg}")
    return "\n".join(lines)


def scenario_from_dict(
    data: dict[str, Any], source: str = "scenario", strict: bool = False
) -> Scenario:
    """Validate a scenario table; ``strict`` (files): no text read as a number."""
    try:
        return Scenario.model_validate(data, strict=strict)
    except ValidationError as err:
        raise ScenarioError(f"{source}:\n" + format_validation_error(err)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises
    ------
    ScenarioError
        naming each invalid field, e.g. ``task.segments[3].duration: must be > 0``.
    """
    path = Path(path)
    data = read_toml(path, "scenario")
    robot = data.get("robot")
    if isinstance(robot, dict) and isinstance(robot.get("file"), str):
        # a robot file next to the scenario, wherever the scenario is run from
        robot["file"] = str((path.parent / Path(robot["file"]).expanduser()).resolve())
    for key in ("surface", "plate"):  # a height map's file likewise
        table = data.get(key)
        if isinstance(table, dict) and isinstance(table.get("heights_file"), str):
            table["heights_file"] = str((path.parent / Path(table["heights_file"])).resolve())
    return scenario_from_dict(data, str(path), strict=True)


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """A TOML file's table; a missing file, a folder, non-UTF-8 or bad TOML named clearly."""
    if path.is_dir():
        raise ScenarioError(f"{path}: is a folder; expected a {what} TOML file")
    if not path.is_file():
        raise ScenarioError(f"{path}: no such {what} file")
    try:
        text = path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as err:
        raise ScenarioError(
            f"{path}: not UTF-8 text (byte {err.object[err.start]:#04x} at offset {err.start}); "
            f"a {what} file is TOML, which is UTF-8"
        ) from None
    except OSError as err:
        raise ScenarioError(f"{path}: cannot read the {what} file ({err.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{path}: not valid TOML: {err}") from None


def bundled_scenario(name: str) -> Scenario:
    """A scenario shipped with the package (``paper``, ``paper-calibrated``, ...)."""
    res = resources.files("imptune") / "data" / "scenarios" / f"{name}.toml"
    if not res.is_file():
        raise ScenarioError(f"no bundled scenario {name!r}; known: {bundled_scenarios()}")
    return scenario_from_dict(tomllib.loads(res.read_text()), f"bundled:{name}", strict=True)


def bundled_scenarios() -> list[str]:
    folder = resources.files("imptune") / "data" / "scenarios"
    return sorted(
        p.name.removesuffix(".toml") for p in folder.iterdir() if p.name.endswith(".toml")
    )


def as_scenario(scenario: Scenario | str | Path) -> Scenario:
    """A Scenario as given, or read from a TOML path, or a bundled one by name."""
    if isinstance(scenario, Scenario):
        return scenario
    if isinstance(scenario, (str, Path)):
        path = Path(scenario)
        if path.suffix == ".toml" or path.exists():
            return load_scenario(path)
        return bundled_scenario(str(scenario))
    raise TypeError(
        f"scenario: expected a Scenario, a TOML path or a bundled name, got "
        f"{type(scenario).__name__}"
    )


def paper_scenario() -> Scenario:
    """The paper's scenario (``scenarios/paper.toml``), the default everywhere."""
    return bundled_scenario("paper")


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    return scenario.model_dump(mode="json", exclude_none=True)


def save_scenario(scenario: Scenario, path: str | Path) -> None:
    Path(path).write_text(tomli_w.dumps(scenario_to_dict(scenario)))


def _set_path(data: dict[str, Any], dotted: str, value: Any) -> None:
    node: Any = data
    parts = dotted.replace("]", "").replace("[", ".").split(".")
    if any(p.startswith("-") for p in parts):
        raise KeyError(dotted)  # negative indices would silently pick from the end
    for key in parts[:-1]:
        node = node[int(key)] if key.isdigit() else node.setdefault(key, {})
    last = parts[-1]
    if last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value


def with_values(scenario: Scenario, values: dict[str, Any]) -> Scenario:
    """A new scenario with dotted-path fields replaced and everything revalidated.

    ``with_values(s, {"plate.stiffness": 2e4, "task.segments[0].duration": 1.5})``
    """
    data = copy.deepcopy(scenario_to_dict(scenario))
    for key, value in values.items():
        key = _canonical_path(key)
        try:
            _set_path(data, key, value)
        except (KeyError, IndexError, TypeError, AttributeError, ValueError):
            raise ScenarioError(f"{key}: no such field in the scenario") from None
    return scenario_from_dict(data, "changed scenario")


def _canonical_path(dotted: str) -> str:
    """``surface.*`` is the same table as ``plate.*`` (saved files write ``plate``)."""
    return "plate" + dotted[len("surface") :] if dotted.split(".")[0] == "surface" else dotted


def get_value(scenario: Scenario, dotted: str) -> Any:
    """The value at a dotted path (``None`` for an unset optional field)."""
    node: Any = scenario.model_dump(mode="json")
    for key in _canonical_path(dotted).replace("]", "").replace("[", ".").split("."):
        try:
            node = node[int(key)] if key.isdigit() else node[key]
        except (KeyError, IndexError, TypeError):
            raise ScenarioError(f"{dotted}: no such field in the scenario") from None
    return node
