"""Defaults live in one place, the config dataclasses (depi.config; defaults: the paper's).

The Snakemake schema (workflow/schemas/config.schema.yaml) fills its ``default:`` values
into the config before depi reads it, so a schema default that disagreed with the
dataclass would make the workflow and the Python API run different experiments. Here the
schema and the dataclasses have the same keys, section by section, and every schema
default is, as the dataclass sees it, the dataclass's default.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from depi.config import ExperimentConfig, from_dict

ROOT = Path(__file__).resolve().parents[1]
SCHEMA = yaml.safe_load((ROOT / "workflow/schemas/config.schema.yaml").read_text())

# Keys whose dataclass default the schema deliberately does not write out, with the reason.
NO_SCHEMA_DEFAULT: dict[str, str] = {}


def field_default(f: dataclasses.Field):
    """A dataclass field's default, calling its default_factory if it has one."""
    return f.default_factory() if f.default is dataclasses.MISSING else f.default


def same(a, b) -> bool:
    """Equal values, lists and tuples alike; True is not 1."""
    if isinstance(a, dict) or isinstance(b, dict):
        return isinstance(a, dict) and isinstance(b, dict) and a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) or isinstance(b, (list, tuple)):
        return (isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)) and len(a) == len(b)
                and all(map(same, a, b)))  # fmt: skip
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    return a == b


def walk(cls=ExperimentConfig, schema=SCHEMA, where=()):
    """(dotted key, field, schema property or None) for every dataclass field and every
    schema property, descending into sections (fields whose default is a dataclass)."""
    props = schema.get("properties", {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for name in sorted(fields.keys() | props.keys(), key=lambda n: (n not in fields, n)):
        key = (*where, name)
        f, prop = fields.get(name), props.get(name)
        yield ".".join(key), f, prop
        if f is not None and prop is not None and dataclasses.is_dataclass(field_default(f)):
            yield from walk(type(field_default(f)), prop, key)


def loaded(key: str, value):
    """``value`` at ``key`` as depi reads it from a config (the other keys default)."""
    *sections, name = key.split(".")
    patch = {name: value}
    for section in reversed(sections):
        patch = {section: patch}
    cfg = from_dict(patch)
    for part in key.split("."):
        cfg = getattr(cfg, part)
    return cfg


def test_schema_and_dataclasses_have_the_same_keys():
    findings = []
    for key, f, prop in walk():
        if f is None:
            findings.append(f"{key}: a schema property with no dataclass field")
        elif prop is None:
            findings.append(f"{key}: a dataclass field with no schema property")
    assert not findings, "\n".join(findings)


def test_schema_defaults_are_the_dataclass_defaults():
    findings = []
    for key, f, prop in walk():
        if f is None or prop is None:
            continue  # test_schema_and_dataclasses_have_the_same_keys
        default = field_default(f)
        if "default" not in prop:
            if key not in NO_SCHEMA_DEFAULT:
                findings.append(f"{key}: no schema default; the dataclass's is {default!r}")
            continue
        if dataclasses.is_dataclass(default):
            # A section: its schema default must give the section's defaults (normally {},
            # which Snakemake then fills in key by key).
            if not isinstance(prop["default"], dict):
                findings.append(f"{key}: the section's schema default {prop['default']!r} is not a mapping")
                continue
        try:
            seen = loaded(key, prop["default"])
        except ValueError as exc:
            findings.append(f"{key}: depi refuses the schema default {prop['default']!r}: {exc}")
            continue
        if not same(seen, default):
            findings.append(f"{key}: schema default {prop['default']!r} (read as {seen!r}), "
                            f"dataclass default {default!r}")  # fmt: skip
    assert not findings, "\n".join(findings)


def test_deliberate_exceptions_are_still_needed():
    """Every key listed in NO_SCHEMA_DEFAULT exists and still has no schema default."""
    keys = {key: prop for key, f, prop in walk() if f is not None and prop is not None}
    for key in NO_SCHEMA_DEFAULT:
        assert key in keys and "default" not in keys[key], key


def test_the_schema_fills_in_the_dataclass_defaults():
    """What the workflow does: Snakemake fills the schema's defaults into an empty config,
    and depi reads the paper's experiment from it."""
    from snakemake.utils import validate

    config = {}
    validate(config, str(ROOT / "workflow/schemas/config.schema.yaml"))
    assert from_dict(config) == ExperimentConfig()


def _choices() -> dict[str, tuple[str, ...]]:
    """The values depi accepts for each key with a fixed set of choices, from the code."""
    from depi.config import LANDSCAPE_METHODS, MODES
    from depi.kernels import KERNELS
    from depi.kernels.common import MEASUREMENTS
    from depi.models import known_models
    from depi.schedule import BURNINS

    return {"mode": tuple(MODES), "model.name": tuple(known_models()), "action.measurement": tuple(MEASUREMENTS),
            "sampler.kernel": tuple(KERNELS), "sampler.burnin": tuple(BURNINS),
            "landscape.method": tuple(LANDSCAPE_METHODS)}  # fmt: skip


# Keys whose choices only the code knows: the schema has no enum to drift from it.
LEFT_TO_THE_CODE = ("mode", "model.name", "action.measurement", "sampler.kernel", "sampler.burnin",
                    "landscape.method")  # fmt: skip


def test_schema_leaves_the_choices_to_the_code():
    props = {key: prop for key, f, prop in walk()}
    assert sorted(LEFT_TO_THE_CODE) == sorted(_choices())
    for key in LEFT_TO_THE_CODE:
        assert props[key].get("type") == "string" and "enum" not in props[key], key


@pytest.mark.parametrize("key", LEFT_TO_THE_CODE)
def test_an_unknown_choice_is_refused_naming_the_choices(key):
    choices = _choices()[key]
    with pytest.raises(ValueError) as info:
        loaded(key, "no-such-choice")
    message = str(info.value)
    assert message.startswith(f"{key}: ") and "'no-such-choice'" in message, message
    assert all(choice in message for choice in choices), message
