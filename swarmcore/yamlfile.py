"""YAML configuration files into validated models, with one-line errors: the one place that does
it (companion configuration, bus configuration, detection scenarios)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from swarmcore.errors import ConfigError, one_line

M = TypeVar("M", bound=BaseModel)


def read_mapping(path: str | Path, what: str, *, empty_ok: bool = False) -> dict[str, Any]:
    """The mapping a YAML (or JSON) file holds; ConfigError names `what` and the file."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        text = " ".join(str(exc).split())  # YAML errors span lines; the message is one
        raise ConfigError(f"cannot read {what} {path}: {text}") from None
    if data is None and empty_ok:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{what} {path} is not a mapping")
    return data


def validated(model: type[M], data: dict[str, Any], what: str) -> M:
    """`model` validated from `data`; ConfigError on one line saying what is wrong."""
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"bad {what}: {one_line(exc)}") from None
