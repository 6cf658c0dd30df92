"""The schema of the campaign (scenario) files and the study files, in pydantic models.

Every table and key is known: an unknown one, a wrong type, a value out of range (not
finite, not positive where it must be, not one of the kinds or modes) is a ``SchemaError``
whose one line names the file, the line (found in the text: tomllib gives none) and the
element, with the nearest valid key ("did you mean `disturbances`?"). The disturbance and
trajectory tables are made from their dataclasses (disturbances.py, controller/trajectory.py),
so that their keys are written once. Plant and controller parameters are checked against the
FMUs' model descriptions (``check_fmu_parameters``: the name, the causality, the type, the
FMU's min and max, a file that exists), not against a list of names.

``python -m harness.experiment.schema`` prints the file format's reference (the docs site's
page docs/file-format.md is made from it).
"""
from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import re
import tomllib
import typing
import zipfile
from pathlib import Path
from typing import Annotated, Any, Dict, List, Literal, Mapping, Optional, Tuple, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, Discriminator, Field, Strict,
                      StrictBool, StrictInt, StrictStr, Tag, ValidationError, create_model,
                      model_validator)

from controller.modes import MODES
from controller.trajectory import TRAJECTORIES

from . import disturbances
from ..engine.variables import check_value
from .flavours import RUN_FLAVOURS
from .scenario import SOURCES, START_CONDITIONS, Scenario, ScenarioError

Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
NonNegative = Annotated[float, Strict(), Field(allow_inf_nan=False, ge=0)]
Positive = Annotated[float, Strict(), Field(allow_inf_nan=False, gt=0)]
#: dataclass fields of the disturbances and trajectories that must be > 0 (a duration of 0,
#: a radius of 0); the other times (``*_s``) must be >= 0, every number finite
POSITIVE = {"width_s", "period_s", "frequency_hz", "radius_m", "duration_s", "half_width_m",
            "half_height_m"}
NON_NEGATIVE = {"stiffness_n_m"}


class SchemaError(ScenarioError):
    """A campaign or study file that does not fit its schema; the message is one line."""


def _fmu_value(v):
    """A value given to an FMU parameter: checked against its model description later."""
    if isinstance(v, float) and not math.isfinite(v):
        raise ValueError(f"{v!r} is not a finite number")
    if not isinstance(v, (bool, int, float, str)):
        raise ValueError(f"{v!r} is not a number, a boolean or a string")
    return v


FmuValue = Annotated[Any, AfterValidator(_fmu_value)]


class _Table(BaseModel):
    model_config = ConfigDict(extra="forbid")


def _number_type(name: str):
    return Positive if name in POSITIVE else NonNegative if (
        name.endswith("_s") or name in NON_NEGATIVE) else Finite


def _field_type(name: str, default):
    """The schema type of a dataclass field, from its default (bool, number, tuple)."""
    if isinstance(default, bool):
        return StrictBool
    if isinstance(default, (int, float)):
        return _number_type(name)
    if isinstance(default, tuple):
        return Annotated[List[Finite], Field(min_length=len(default), max_length=len(default))]
    return Any


def _dataclass_model(cls, model_name: str, doc: str, **extra):
    fields = {}
    for f in dataclasses.fields(cls):
        if f.name in ("name", "description"):
            continue
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        fields[f.name] = (_field_type(f.name, default),
                          Field(default, description=f"default {_shown(default)}"))
    return create_model(model_name, __base__=_Table, __doc__=doc, **extra, **fields)


def _shown(v) -> str:
    return repr(list(v)) if isinstance(v, tuple) else repr(v)


def _kind_of(v):
    return v.get("kind") if isinstance(v, Mapping) else getattr(v, "kind", None)


DISTURBANCE_MODELS = {
    kind: _dataclass_model(cls, f"Disturbance_{kind}", cls().description,
                           kind=(Literal[kind], Field(description="the disturbance's kind")))
    for kind, cls in disturbances.KINDS.items()}
DisturbanceTable = Annotated[
    Union[tuple(Annotated[m, Tag(k)] for k, m in DISTURBANCE_MODELS.items())],
    Discriminator(_kind_of)]
TRAJECTORY_MODELS = {name: _dataclass_model(cls, f"Trajectory_{name}", name)
                     for name, cls in TRAJECTORIES.items()}


class Noise(_Table):
    """The sensor noise's standard deviation on each measured signal (0: none)."""
    q: Optional[NonNegative] = Field(None, description="on the joint angles (rad)")
    qd: Optional[NonNegative] = Field(None, description="on the joint velocities (rad/s)")
    qdd: Optional[NonNegative] = Field(None, description="on the joint accelerations (rad/s2)")
    tau: Optional[NonNegative] = Field(None, description="on the motor torques (N.m)")


Mode = Literal[tuple(m.label for m in MODES)]


class ScenarioFields(_Table):
    """The keys of a scenario ([defaults], a [[controllers]] entry): each optional, the
    default is the scenario's."""
    disturbance: Optional[Literal[tuple(disturbances.KINDS)]] = Field(
        None, description="the disturbance's kind (a campaign sets it from [disturbances])")
    disturbance_params: Optional[Dict[str, Any]] = Field(
        None, description="the disturbance's parameters (a campaign: [disturbances.NAME])")
    mode: Optional[Mode] = Field(None, description="the controller FMU's control law")
    coupling: Optional[Literal["strong", "loose"]] = Field(
        None, description="strong: the algebraic loop solved at every point; loose: sampled")
    jacobi: Optional[StrictBool] = Field(None, description="loose coupling in Jacobi order")
    step_s: Optional[Annotated[float, Strict(), Field(gt=0, le=0.1)]] = Field(
        None, description="communication step (s), in (0, 0.1]")
    t_end_s: Optional[Positive] = Field(None, description="stop time (s)")
    trajectory: Optional[Literal[tuple(TRAJECTORIES)]] = Field(
        None, description="the reference path")
    trajectory_params: Optional[Dict[str, Any]] = Field(
        None, description="the path's parameters (keys of the trajectory's table below)")
    plant_parameters: Optional[Dict[str, FmuValue]] = Field(
        None, description="the plant FMU's parameters by variable name (its model "
        "description: name, type, min and max)")
    controller_parameters: Optional[Dict[str, FmuValue]] = Field(
        None, description="the controller FMU's parameters by variable name")
    record_every: Optional[Annotated[int, Strict(), Field(ge=1)]] = Field(
        None, description="rows of the result files: every n-th step")
    noise: Optional[Noise] = Field(None, description="sensor noise (table below)")
    noise_seed: Optional[Annotated[int, Strict(), Field(ge=0)]] = Field(
        None, description="the noise's seed")
    start: Optional[Literal[START_CONDITIONS]] = Field(
        None, description="rest: at rest on the path's start; on_path: moving with it")
    settle_s: Optional[NonNegative] = Field(
        None, description="the settled error is the max over t >= settle_s (default 0.1)")
    sources: Optional[Literal[SOURCES]] = Field(
        None, description="the reference and disturbance: the master's (python) or the "
        "source FMUs (fmu)")
    fmus: Optional[Literal[RUN_FLAVOURS]] = Field(None, description="which FMUs run it")
    controller_name: Optional[StrictStr] = Field(None, description="the controller column")
    disturbance_name: Optional[StrictStr] = Field(None, description="the scenario column")


class ControllerEntry(ScenarioFields):
    """A [[controllers]] entry: a name (the summary's controller column) and its mode."""
    name: Optional[StrictStr] = Field(None, description="the summary's controller column "
                                      "(default: the mode)")

    @model_validator(mode="after")
    def _named(self):
        if self.name is None and self.mode is None:
            raise ValueError("a controller entry needs a mode (or a name that is a mode)")
        return self


class CampaignMeta(_Table):
    """[campaign]: what the campaign is."""
    name: Optional[StrictStr] = Field(None, description="the campaign's name")
    description: Optional[StrictStr] = Field(None, description="one line on it")


class CampaignFile(_Table):
    """A campaign file: every [disturbances.NAME] runs with every [[controllers]] entry."""
    campaign: CampaignMeta = Field(default_factory=CampaignMeta,
                                   description="the campaign's name and description")
    defaults: ScenarioFields = Field(default_factory=ScenarioFields,
                                     description="every run's scenario keys")
    disturbances: Annotated[Dict[str, DisturbanceTable], Field(min_length=1)] = Field(
        description="one table per disturbance entry; kind (default: the table's name) "
        "and its parameters (tables below)")
    controllers: Annotated[List[ControllerEntry], Field(min_length=1)] = Field(
        description="the controller entries: name, mode and any scenario key")


# --- study files ------------------------------------------------------------------------------

SCENARIO_FIELDS = tuple(Scenario.__dataclass_fields__)
#: an axis of a study: a scenario field, a key of it, an element of a list
AXIS_PATH = re.compile(r"^(?P<field>[a-z_]+)(\.(?P<key>[A-Za-z_][\w\[\]]*?))?"
                       r"(\[(?P<index>\d+)\])?$")
#: the columns a study's table can have (RunSummary's fields)
DEFAULT_METRICS = ("max_error_mm", "settled_max_error_mm", "disturbance_error_mm",
                   "rms_error_mm", "diverged", "diverged_at_s", "wall_s")
METRICS = DEFAULT_METRICS + ("steps", "reason", "IN_min", "IN_max", "loop_iterations",
                             "settle_s", "start", "baseline_diverged")


def _axis(path: str) -> str:
    m = AXIS_PATH.match(path)
    field = m["field"] if m else path.partition(".")[0].partition("[")[0]
    if not m or field not in SCENARIO_FIELDS:
        raise ValueError(f"{path!r} does not name a scenario field{_did_you_mean(field, SCENARIO_FIELDS)}")
    return path


Axis = Annotated[str, AfterValidator(_axis)]


class StudyMeta(_Table):
    """[study]: the study's name, its base run and what it records."""
    name: Optional[StrictStr] = Field(None, description="the study's name (default: file's)")
    description: Optional[StrictStr] = Field(None, description="one line on it")
    campaign: Optional[StrictStr] = Field(
        None, description="the campaign file of base_run, beside the study file ('paper': "
        "the paper's)")
    base_run: StrictStr = Field(description="a run of the campaign: scenario-controller-coupling")
    metrics: Optional[List[Literal[METRICS]]] = Field(None, description="the table's columns")
    seed: Optional[StrictInt] = Field(None, description="the draws' seed")
    samples: Optional[Annotated[int, Strict(), Field(ge=0)]] = Field(
        None, description="how many draws (with [draws])")


def _one_draw(d):
    given = [k for k in ("uniform", "normal", "choice", "integers") if getattr(d, k) is not None]
    if len(given) != 1:
        raise ValueError("give exactly one of uniform, normal, choice, integers (and "
                         f"optionally step), got {given or 'none'}")
    if d.uniform is not None and d.uniform[0] > d.uniform[1]:
        raise ValueError(f"uniform = {d.uniform}: low > high")
    if d.normal is not None and d.normal[1] < 0:
        raise ValueError(f"normal = {d.normal}: a negative standard deviation")
    if d.integers is not None and d.integers[0] > d.integers[1]:
        raise ValueError(f"integers = {d.integers}: low > high")
    return d


Pair = Annotated[List[Finite], Field(min_length=2, max_length=2)]


class DrawSpec(_Table):
    """A drawn axis: one of uniform, normal, choice, integers, and optionally step."""
    uniform: Optional[Pair] = Field(None, description="[low, high]")
    normal: Optional[Pair] = Field(None, description="[mean, standard deviation]")
    choice: Optional[Annotated[List[Any], Field(min_length=1)]] = Field(
        None, description="values to draw from")
    integers: Optional[Annotated[List[StrictInt], Field(min_length=2, max_length=2)]] = Field(
        None, description="[low, high], inclusive")
    step: Optional[Positive] = Field(None, description="rounds a draw to multiples of it")

    _check = model_validator(mode="after")(_one_draw)


class StudyFile(_Table):
    """A study file: a base run, variants, grid axes and drawn axes."""
    study: StudyMeta = Field(description="the study's name, base run and metrics")
    base: Dict[Axis, Any] = Field(default_factory=dict,
                                  description="scenario keys set on the base run")
    variants: List[Dict[Axis, Any]] = Field(default_factory=list,
                                            description="sets of fields that go together")
    grid: Dict[Axis, Any] = Field(default_factory=dict,
                                  description="axis -> values: every combination runs")
    draws: Dict[Axis, DrawSpec] = Field(default_factory=dict,
                                        description="axis -> a distribution (samples draws)")


# --- reading, and one line per error ------------------------------------------------------------

def _did_you_mean(word, choices) -> str:
    close = difflib.get_close_matches(str(word), [str(c) for c in choices], n=1, cutoff=0.6)
    return f"; did you mean `{close[0]}`?" if close else ""


def _model_at(model, loc) -> Optional[type]:
    """The model a location inside ``model`` points into (for the keys it knows)."""
    t = model
    for part in loc:
        while True:  # through Optional, Annotated, Dict and List to a model
            origin = typing.get_origin(t)
            if origin is Annotated:
                t = typing.get_args(t)[0]
            elif origin is Union:
                args = [a for a in typing.get_args(t) if a is not type(None)]
                if len(args) != 1:
                    return None
                t = args[0]
            else:
                break
        if isinstance(t, type) and issubclass(t, BaseModel):
            if part not in t.model_fields:
                return t  # the part is the unknown key itself
            t = t.model_fields[part].annotation
        elif typing.get_origin(t) in (dict, list):
            t = typing.get_args(t)[-1]
        else:
            return None
    return t if isinstance(t, type) and issubclass(t, BaseModel) else None


def _clean_loc(loc) -> Tuple:
    """The location without pydantic's union tags and key markers."""
    out = []
    for i, part in enumerate(loc):
        if part == "[key]":
            continue
        if out[:1] == ["disturbances"] and len(out) == 2 and part in DISTURBANCE_MODELS:
            continue  # the tag of the disturbance's kind
        out.append(part)
    return tuple(out)


def _element(loc, key_known: bool = True) -> str:
    """A location as the file shows it: [disturbances.pulse] width_s, [[controllers]] #2 mode."""
    if not loc:
        return "the file"
    head, rest = loc[0], list(loc[1:])
    if head == "controllers" and rest and isinstance(rest[0], int):
        where = f"[[controllers]] #{rest.pop(0) + 1}"
    elif head == "variants" and rest and isinstance(rest[0], int):
        where = f"[[variants]] #{rest.pop(0) + 1}"
    elif head == "disturbances" and rest:
        where = f"[disturbances.{rest.pop(0)}]"
    else:
        where = f"[{head}]"
    key = ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in rest).replace(".[", "[")
    return f"{where} {key}".strip()


def _value_at(doc, loc):
    for part in loc:
        try:
            doc = doc[part]
        except (KeyError, IndexError, TypeError):
            return None
    return doc


def _line_of(text: str, loc) -> Optional[int]:
    """The line of a location in the TOML text (its table's header, then its key)."""
    if not loc:
        return None
    lines = text.splitlines()
    head = loc[0]
    start, count = None, -1
    if head in ("controllers", "variants") and len(loc) > 1 and isinstance(loc[1], int):
        header, rest = re.compile(rf"^\s*\[\[\s*{head}\s*\]\]"), list(loc[2:])
        for i, line in enumerate(lines):
            if header.match(line):
                count += 1
                if count == loc[1]:
                    start = i
                    break
    elif head == "disturbances" and len(loc) > 1:
        header = re.compile(rf"^\s*\[\s*disturbances\.\"?{re.escape(str(loc[1]))}\"?\s*\]")
        start = next((i for i, line in enumerate(lines) if header.match(line)), None)
        rest = list(loc[2:])
    else:
        header = re.compile(rf"^\s*\[\s*\"?{re.escape(str(head))}\"?\s*[.\]]")
        start = next((i for i, line in enumerate(lines) if header.match(line)), None)
        rest = list(loc[1:])
    if start is None:
        return None
    keys = [p for p in rest if isinstance(p, str)]
    found = start
    for key in keys:
        pattern = re.compile(rf"(^|[{{,\s])\"?{re.escape(key)}\"?\s*=")
        for i in range(found, len(lines)):
            if i > start and lines[i].lstrip().startswith("["):
                break
            if pattern.search(lines[i]):
                found = i
                break
    return found + 1


def _message(e: dict, model, doc) -> Tuple[tuple, str]:
    """(the location, what is wrong there): ``= value: why`` or ``: why``."""
    loc = _clean_loc(e["loc"])
    kind, ctx = e["type"], e.get("ctx") or {}
    value = _value_at(doc, loc)
    if kind == "extra_forbidden":
        known = _model_at(model, loc[:-1])
        if loc[:1] == ("disturbances",) and len(loc) == 3:  # the model of the table's kind
            known = DISTURBANCE_MODELS.get(_kind_of(_value_at(doc, loc[:2])))
        choices = list(known.model_fields) if known else []
        what = "table" if isinstance(e.get("input"), Mapping) else "key"
        return loc, (f": unknown {what} `{loc[-1]}`{_did_you_mean(loc[-1], choices)}"
                     + (f" (the keys: {', '.join(choices)})" if choices and not
                        _did_you_mean(loc[-1], choices) else ""))
    if kind == "union_tag_invalid":
        return loc + ("kind",), (f": unknown disturbance {ctx.get('tag')!r}; choose one of "
                                 f"{sorted(DISTURBANCE_MODELS)}")
    if kind == "missing":
        if loc in (("disturbances",), ("controllers",)):
            return loc, ": missing: a campaign needs [disturbances.NAME] tables and [[controllers]]"
        return loc, ": missing: it must be given"
    if kind == "literal_error":
        return loc, f" = {value!r} must be one of {ctx.get('expected')}{_did_you_mean(value, re.findall(chr(39) + '(.*?)' + chr(39), str(ctx.get('expected', ''))))}"
    if kind in ("too_short", "too_long") and loc in (("disturbances",), ("controllers",)):
        return loc, ": empty: a campaign needs [disturbances.NAME] tables and [[controllers]]"
    msg = e["msg"].removeprefix("Value error, ")
    if "[key]" in e["loc"]:  # a key that is not valid: the key named, not its value
        return loc[:-1], f": axis {msg}"
    return loc, (f" = {value!r}: {msg.lower()[:1] + msg[1:]}" if value is not None
                 else f": {msg}")


def _raise(path: Path, text: str, doc, model, error: ValidationError, exc=SchemaError):
    # an unknown key first (a misspelt one is often why another is missing), a missing one
    # last
    errors = sorted(error.errors(), key=lambda e: {"extra_forbidden": 0, "missing": 2}.get(
        e["type"], 1))
    loc, msg = _message(errors[0], model, doc)
    line = _line_of(text, loc)
    if msg.startswith(": unknown"):  # the key is in the message: the element is its table
        loc = loc[:-1]
    more = f" (and {len(errors) - 1} more problem{'s' * (len(errors) > 2)})" \
        if len(errors) > 1 else ""
    raise exc(f"{path}{f':{line}' if line else ''}: {_element(loc)}{msg}{more}") from None


def _read(path: Path, what: str, exc) -> Tuple[str, dict]:
    path = Path(path)
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as e:
        raise exc(f"cannot read {what} {path}: {e}") from None
    try:
        return text, tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise exc(f"cannot read {what} {path}: {e}") from None


def _extra_problems(doc: dict) -> List[Tuple[tuple, str]]:
    """What the models alone cannot see: a trajectory's parameters against its table."""
    problems = []
    default = doc.get("defaults", {}).get("trajectory", "circle")
    tables = [(("defaults",), doc.get("defaults", {}))] + [
        (("controllers", i), c) for i, c in enumerate(doc.get("controllers", []))]
    for loc, table in tables:
        params = table.get("trajectory_params")
        name = table.get("trajectory", default)
        if params is None or name not in TRAJECTORY_MODELS:
            continue
        try:
            TRAJECTORY_MODELS[name].model_validate(params)
        except ValidationError as e:
            problems.append((e, loc + ("trajectory_params",), TRAJECTORY_MODELS[name], params))
    return problems


def validate_campaign(path: Path, exc=SchemaError) -> dict:
    """The campaign file as a dict, checked against CampaignFile; each disturbance table
    gets its kind (default: the table's name)."""
    path = Path(path)
    text, doc = _read(path, "campaign", exc)
    tables = doc.get("disturbances")
    for name, table in (tables.items() if isinstance(tables, dict) else ()):
        if isinstance(table, dict):
            table.setdefault("kind", name)
    try:
        CampaignFile.model_validate(doc)
    except ValidationError as e:
        _raise(path, text, doc, CampaignFile, e, exc)
    for error, loc, model, params in _extra_problems(doc):
        e = error.errors()[0]
        inner, msg = _message(e, model, params)
        full = loc + inner
        line = _line_of(text, full)
        if msg.startswith(": unknown"):
            full = full[:-1]
        raise exc(f"{path}{f':{line}' if line else ''}: {_element(full)}{msg}")
    return doc


def validate_study(path: Path, exc=SchemaError) -> dict:
    """The study file as a dict, checked against StudyFile (and its campaign file named)."""
    path = Path(path)
    text, doc = _read(path, "study", exc)
    try:
        StudyFile.model_validate(doc)
    except ValidationError as e:
        _raise(path, text, doc, StudyFile, e, exc)
    campaign = doc["study"].get("campaign")
    if campaign not in (None, "paper") and not (path.parent / campaign).is_file():
        raise exc(f"{path}:{_line_of(text, ('study', 'campaign'))}: [study] campaign = "
                  f"{campaign!r}: no such file beside the study file")
    return doc


# --- FMU parameters against the model descriptions -------------------------------------------

@functools.lru_cache(maxsize=32)
def _variables(fmu: str, mtime: float) -> Dict[str, object]:
    from fmpy import read_model_description
    return {v.name: v for v in read_model_description(fmu).modelVariables}


def fmu_variables(fmu) -> Dict[str, object]:
    """The model variables of an FMU by name (read once while the file is unchanged)."""
    fmu = Path(fmu)
    if not fmu.is_file():
        raise FileNotFoundError(f"no FMU {fmu}: run `make fmus`")
    return _variables(str(fmu), fmu.stat().st_mtime)


@functools.lru_cache(maxsize=32)
def _resources(fmu: str, mtime: float) -> frozenset:
    with zipfile.ZipFile(fmu) as z:
        return frozenset(n.removeprefix("resources/") for n in z.namelist()
                         if n.startswith("resources/"))


def check_parameters(fmu, parameters: Mapping[str, object], where: str) -> None:
    """Every parameter a variable of the FMU that can take the value, else a ScenarioError
    naming ``where`` (e.g. ``plant_parameters``), the name and what is wrong."""
    variables = fmu_variables(fmu)
    files = _resources(str(fmu), Path(fmu).stat().st_mtime)
    for name, value in parameters.items():
        v = variables.get(name)
        if v is None:
            settable = [n for n, x in variables.items() if x.causality == "parameter"]
            raise ScenarioError(f"{where}.{name}: {Path(fmu).name} has no variable "
                                f"{name!r}{_did_you_mean(name, settable)}")
        problem = check_value(v, value, lambda f: f in files)
        if problem:
            raise ScenarioError(f"{where}.{name} = {value!r}: {Path(fmu).name}'s {name} "
                                f"{problem}")


def check_fmu_parameters(scenario: Scenario, fmu_dir) -> None:
    """The scenario's plant and controller parameters against its FMUs' model descriptions
    (the flavour it runs on, in the build folder ``fmu_dir``)."""
    from .flavours import fmu_paths
    plant, controller = fmu_paths(scenario.fmus, fmu_dir)
    check_parameters(plant, scenario.plant_parameters, "plant_parameters")
    check_parameters(controller, scenario.controller_parameters, "controller_parameters")


def line_of_key(path, key: str) -> Optional[int]:
    """The first line of a TOML file that sets ``key`` (for a message naming it), or None."""
    try:
        text = Path(path).read_text()
    except OSError:
        return None
    pattern = re.compile(rf"(^|[{{,\s])\"?{re.escape(key)}\"?\s*=")
    return next((i + 1 for i, line in enumerate(text.splitlines())
                 if not line.lstrip().startswith("#") and pattern.search(line)), None)


# --- the reference of the file format ---------------------------------------------------------

def _type_text(t) -> str:
    origin = typing.get_origin(t)
    if origin is Annotated:
        args = typing.get_args(t)
        base = _type_text(args[0])
        for meta in args[1:]:
            for m in getattr(meta, "metadata", []) + [meta]:
                for attr, sign in (("gt", ">"), ("ge", ">="), ("le", "<="), ("min_length", "len >=")):
                    if getattr(m, attr, None) is not None:
                        base += f", {sign} {getattr(m, attr)}"
        return base
    if origin is Union:
        return " or ".join(dict.fromkeys(_type_text(a) for a in typing.get_args(t)
                                         if a is not type(None)))
    if origin is Literal:
        return " \\| ".join(repr(a) for a in typing.get_args(t))
    if origin in (dict, list):
        return f"{'table' if origin is dict else 'list'} of {_type_text(typing.get_args(t)[-1])}"
    if t is float:
        return "finite number"
    if isinstance(t, type) and issubclass(t, BaseModel):
        return "table (below)"
    return getattr(t, "__name__", str(t)).replace("Strict", "").lower()


def reference() -> str:
    """The campaign and study files' keys, as markdown tables made from the models."""
    parts = []
    models = [("campaign file", CampaignFile), ("[campaign]", CampaignMeta),
              ("[defaults], [[controllers]]", ControllerEntry), ("noise", Noise)]
    models += [(f"[disturbances.NAME] kind = {k!r}", m) for k, m in DISTURBANCE_MODELS.items()]
    models += [(f"trajectory_params of {k!r}", m) for k, m in TRAJECTORY_MODELS.items()]
    models += [("study file", StudyFile), ("[study]", StudyMeta), ("[draws] AXIS", DrawSpec)]
    for title, model in models:
        doc = (model.__doc__ or "").strip().splitlines()[0]
        parts.append(f"{title}: {doc.removeprefix(title + ': ')}\n\n"
                     "| key | type | |\n| --- | --- | --- |")
        for name, f in model.model_fields.items():
            parts.append(f"| `{name}` | {_type_text(f.annotation)} | {f.description or ''} |")
        parts.append("")
    return "\n".join(parts)


if __name__ == "__main__":
    print(reference())
