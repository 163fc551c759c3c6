"""The validation pass: resolve the config leaf by leaf, check each group against its schema and
the rules between groups, and report each root problem once, as one line."""

from __future__ import annotations

import re
import types
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Annotated, Any, Literal, Union, get_args, get_origin

from omegaconf import DictConfig, ListConfig, OmegaConf
from pydantic import BaseModel, ValidationError
from pydantic.fields import FieldInfo

from ssm_imitation.config import conf_dir
from ssm_imitation.config_schema.base import ABSENT, RULES, Dispatch, Group, InvalidConfig, Problem, RuleError, show
from ssm_imitation.config_schema.groups import GROUPS, Run


def validate_config(cfg, choices: Mapping | None = None, require: tuple[str, ...] = ("model",)) -> dict:
    """The whole config as plain resolved data, or InvalidConfig listing every problem.

    `choices`: Hydra's runtime choices (group -> option), for rules about what was chosen;
    `require`: top-level keys that must be there (the app needs a model, collection does not).
    """
    data, problems = _validate(cfg, dict(choices or {}), require)
    if problems:
        raise InvalidConfig(problems)
    return data


def config_problems(cfg, choices: Mapping | None = None, require: tuple[str, ...] = ("model",)) -> list[str]:
    """The problems of `cfg` as lines ([] when it can run); see `validate_config`."""
    return _validate(cfg, dict(choices or {}), require)[1]


def check_encoder(model: Mapping) -> tuple[str, dict]:
    """(`_target_`, arguments) of an encoder config, checked against `ENCODERS`; else InvalidConfig."""
    problems = _group_problems("model", GROUPS["model"], dict(model))
    if problems:
        raise InvalidConfig([str(p) for p in problems])
    args = dict(model)
    return args.pop("_target_"), args


def _validate(cfg, choices: dict, require: tuple[str, ...]) -> tuple[dict, list[str]]:
    res = _resolve(cfg)
    data = res.data
    found: list[Problem] = []
    for key in require:
        if key not in data and key not in res.unresolved and key not in res.missing:
            found.append(Problem(key, ABSENT, _required_hint(key)))
    clean = set()
    top = {k: v for k, v in data.items() if k in Run.model_fields}
    for key, value in data.items():
        if key in Run.model_fields:
            continue
        spec = GROUPS.get(key)
        if spec is None:
            known = ", ".join(sorted([*Run.model_fields, *GROUPS]))
            found.append(Problem(key, value, f"unknown key; the config's top-level keys are {known}"))
            continue
        group = _group_problems(key, spec, value) if isinstance(value, dict) else [
            Problem(key, value, "must be a config group (a mapping)")]
        found += group
        clean |= set() if group else {key}
    run = _schema_problems(Run, top, ())
    found += run
    clean |= set() if run else {"run"}
    for groups, check in RULES:
        if all(g in clean for g in groups):
            found += list(check(data, choices))
    return data, [str(p) for p in _root_causes(found, res)]


def _required_hint(key: str) -> str:
    if key == "model":
        models = ", ".join(sorted(p.stem for p in (conf_dir() / "model").glob("*.yaml")))
        return f"missing; choose a model with +model=NAME ({models})"
    return "missing"


def _group_problems(name: str, spec: type[Group] | Dispatch, value: dict) -> list[Problem]:
    if isinstance(spec, Dispatch):
        choice = value.get(spec.key, ABSENT)
        options = ", ".join(show(o) for o in spec.options)
        if choice is ABSENT:
            return [Problem(f"{name}.{spec.key}", ABSENT, f"missing; must be one of {options}")]
        if not isinstance(choice, str) or choice not in spec.options:
            return [Problem(f"{name}.{spec.key}", choice, f"must be one of {options}")]
        schema = spec.options[choice]
        if spec.consumed:
            value = {k: v for k, v in value.items() if k != spec.key}
        return _schema_problems(schema, value, (name,))
    return _schema_problems(spec, value, (name,))


def _schema_problems(schema: type[Group], value: dict, prefix: tuple[str, ...]) -> list[Problem]:
    """One Problem per key that `schema` rejects in `value` (keys prefixed with `prefix`)."""
    try:
        schema.model_validate(value)
        return []
    except ValidationError as e:
        errors = e.errors()
    out: dict[str, Problem] = {}
    for err in errors:
        names, container, owner, field = _walk(schema, err["loc"])
        cause = (err.get("ctx") or {}).get("error")
        if isinstance(cause, RuleError):
            names = [*names, *cause.key.split(".")]
            given = _lookup(value, names)  # as written, not as the schema converted it
            problem_value, reason = (cause.value if given is ABSENT else given), cause.reason
        elif err["type"] == "extra_forbidden":
            names = [*names, str(err["loc"][len(names)])]
            problem_value = err["input"]
            reason = f"unknown key; {'.'.join([*prefix, *names[:-1]])} has {', '.join(container.model_fields)}"
        else:
            problem_value = _lookup(value, names)
            if isinstance(cause, ValueError) or field is None:  # a validator's own message
                reason = str(cause) if cause is not None else err["msg"]
            elif err["type"] == "missing":
                reason = f"missing; must be {describe(owner.model_fields[field])}"
            else:
                reason = f"must be {describe(owner.model_fields[field])}"
        key = ".".join([*prefix, *names])
        out.setdefault(key, Problem(key, problem_value, reason))
    return list(out.values())


def _walk(schema: type[Group], loc: tuple) -> tuple[list[str], type[Group], type[Group], str | None]:
    """Along `loc` (union tags and list indexes dropped): the field names, the last model looked
    into, the model owning the last field and that field's name."""
    names: list[str] = []
    container, owner, field = schema, schema, None
    for part in loc:
        model = _model_in(owner.model_fields[field].annotation) if field is not None else schema
        if model is None:
            break
        container = model
        if not isinstance(part, str) or part not in model.model_fields:
            break
        owner, field = model, part
        names.append(part)
    return names, container, owner, field


def _model_in(annotation) -> type[Group] | None:
    """The schema class an annotation holds (itself, or the one member of an Optional)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    if get_origin(annotation) in (Union, types.UnionType):
        models = [m for a in get_args(annotation) if (m := _model_in(a)) is not None]
        return models[0] if len(models) == 1 else None
    return None


def _lookup(value, names: list[str]):
    for n in names:
        if not isinstance(value, dict) or n not in value:
            return ABSENT
        value = value[n]
    return value


def describe(field: FieldInfo | Any, meta: tuple = ()) -> str:
    """What a field (or a type) allows, in words: "an integer >= 1", "null or a number > 0"."""
    if isinstance(field, FieldInfo):
        return describe(field.annotation, tuple(field.metadata))
    tp = field
    origin = get_origin(tp)
    if origin is Annotated:
        base, *extra = get_args(tp)
        return describe(base, (*meta, *extra))
    limits = _limits(meta)
    if origin in (Union, types.UnionType):
        members = [describe(a) for a in get_args(tp) if a is not type(None)]
        text = " or ".join(members)
        return f"null or {text}" if type(None) in get_args(tp) else text
    if origin is Literal:
        values = get_args(tp)
        return show(values[0]) if len(values) == 1 else "one of " + ", ".join(show(v) for v in values)
    if origin is list:
        lo, hi = limits.pop("min_length", None), limits.pop("max_length", None)
        size = f"a list of {lo}" if lo is not None and lo == hi else "a non-empty list" if lo == 1 else "a list"
        return f"{size}, each {describe(get_args(tp)[0])}"
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return "a mapping with keys " + ", ".join(tp.model_fields)
    words = {bool: "true or false", int: "an integer", float: "a number", str: "a string"}.get(tp, getattr(tp, "__name__", str(tp)))
    if tp is str and limits.pop("min_length", None):
        words = "a non-empty string"
    bounds = [f"{op} {limits[k] if isinstance(limits[k], int) else format(limits[k], 'g')}"
              for k, op in (("ge", ">="), ("gt", ">"), ("le", "<="), ("lt", "<")) if k in limits]
    return " ".join([words, " and ".join(bounds)]) if bounds else words


def _limits(meta: tuple) -> dict:
    out = {}
    for m in meta:
        for item in (m.metadata if isinstance(m, FieldInfo) else [m]):
            for k in ("ge", "gt", "le", "lt", "min_length", "max_length"):
                if getattr(item, k, None) is not None:
                    out[k] = getattr(item, k)
    return out


# ---------------------------------------------------------------- resolving the config


@dataclass
class _Resolution:
    data: dict  # the resolved config as plain data (keys that did not resolve left out)
    missing: list[str]  # keys set to ??? (MISSING)
    unresolved: dict[str, str]  # key -> why its interpolation failed
    refs: dict[str, set[str]]  # interpolated key -> the keys its interpolation reads


_REF = re.compile(r"\$\{([^${}:]+)\}")  # a node reference ${a.b} or ${.b} (resolver calls have a ':')


def _resolve(cfg) -> _Resolution:
    res = _Resolution({}, [], {}, {})
    if isinstance(cfg, (DictConfig, ListConfig)):
        res.data = _plain(cfg, "", res)
    else:
        res.data = dict(cfg)
    return res


def _plain(node, path: str, res: _Resolution):
    keys = range(len(node)) if isinstance(node, ListConfig) else list(node.keys())
    out: list | dict = [] if isinstance(node, ListConfig) else {}
    for k in keys:
        key = f"{path}.{k}" if path else str(k)
        if OmegaConf.is_missing(node, k):
            res.missing.append(key)
            continue
        if OmegaConf.is_interpolation(node, k):
            raw = OmegaConf.to_container(node, resolve=False)[k]
            res.refs[key] = {_absolute(r, key) for r in _REF.findall(str(raw))}
        try:
            v = node[k]
        except Exception as e:  # a resolver's own error (ZeroDivisionError, ...) or OmegaConf's
            res.unresolved[key] = str(e).splitlines()[0]
            continue
        v = _plain(v, key, res) if isinstance(v, (DictConfig, ListConfig)) else v
        if isinstance(out, list):
            out.append(v)
        else:
            out[k] = v
    return out


def _absolute(ref: str, key: str) -> str:
    """The absolute key of an interpolation reference `ref` found at `key` (`.x` = a sibling)."""
    if not ref.startswith("."):
        return ref
    depth = len(ref) - len(ref.lstrip("."))
    parent = key.split(".")[:-depth]
    return ".".join([*parent, ref.lstrip(".")])


def _touches(a: str, b: str) -> bool:
    return a == b or a.startswith(b + ".") or b.startswith(a + ".")


def _root_causes(found: list[Problem], res: _Resolution) -> list[Problem]:
    """The problems that are not a consequence of another. Keys set to ??? are reported as such, and
    so are keys whose interpolation failed unless what they read is itself bad; dropped are the
    schema's complaints about those keys and problems at keys interpolated from a bad key."""
    bad = {p.key for p in found} | set(res.unresolved) | set(res.missing)

    def derived(key: str) -> bool:
        parts = key.split(".")
        for i in range(1, len(parts) + 1):
            refs = res.refs.get(".".join(parts[:i]), ())
            if any(_touches(r, b) for r in refs for b in bad if not _touches(b, key)):
                return True
        return False

    gaps = [*res.unresolved, *res.missing]
    out = [p for p in found if not any(_touches(p.key, g) for g in gaps) and not derived(p.key)]
    missing = [Problem(k, ABSENT, "has no value (???); set it") for k in res.missing]
    unresolved = [Problem(k, ABSENT, f"cannot be resolved: {why}") for k, why in res.unresolved.items()]
    roots = [p for p in unresolved if not derived(p.key)]
    return missing + out + (roots or ([] if out or missing else unresolved))
