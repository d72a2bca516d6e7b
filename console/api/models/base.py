"""What every response model is: `ApiModel` (extra fields allowed: a newer console may add fields; frozen;
its schema built on first use) and `model_of`, a model generated from a state dataclass."""

from __future__ import annotations

import dataclasses
import typing
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, create_model

__all__ = ["ApiError", "ApiModel", "model_of"]


class ApiModel(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True, defer_build=True)


def model_of(cls: type, name: str, doc: str | None = None, **extra: Any) -> type[ApiModel]:
    """The response model of a state dataclass (console.state): its fields, types, defaults and descriptions
    (`console.state.doc`), declared once there; `extra` adds computed fields (name=(type, Field(...)))."""
    hints = typing.get_type_hints(cls)
    spec: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        default = ... if f.default is dataclasses.MISSING else f.default
        spec[f.name] = (hints[f.name], Field(default, description=f.metadata.get("doc")))
    m = create_model(name, __base__=ApiModel, __doc__=doc or cls.__doc__, __module__=__name__, **spec, **extra)
    return m


class ApiError(ApiModel):
    error: str = Field(description="the reason, one line")
