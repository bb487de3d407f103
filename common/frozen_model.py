"""The base of every settings model (`FrozenModel`) and the one rule of identity: which
fields job ids, score hashes and checkpoints leave out (`identity_document`)."""

from __future__ import annotations

from typing import ClassVar

from pydantic import BaseModel, ConfigDict, field_validator, model_validator


class FrozenModel(BaseModel):
    """Base for settings: immutable; unknown fields, numbers that are not finite, text
    that is not valid Unicode and types that would need coercing ("3" for 3, true for 1)
    are errors, not guesses."""

    model_config = ConfigDict(frozen=True, extra="forbid", strict=True, allow_inf_nan=False)

    # The one rule of identity: fields added after job ids, score hashes and checkpoints
    # were first written are left out of them while they hold their defaults (or while
    # the field they serve holds its own: then they change nothing), so that what was
    # written before them still matches. A new field of that kind is named here by its
    # model, with the field it serves or None, and nowhere else.
    HASHED_WHEN_SET: ClassVar[dict[str, str | None]] = {}

    def identity(self) -> dict:
        """The settings as JSON, for job ids, score hashes and checkpoints (see
        `HASHED_WHEN_SET`)."""
        return identity_document(type(self), self.model_dump(mode="json"))

    @model_validator(mode="before")
    @classmethod
    def _arrays_as_tuples(cls, data: object) -> object:
        """A JSON array is how a tuple field is written (strict mode wants a tuple)."""
        if isinstance(data, dict):
            for name, field in cls.model_fields.items():
                if getattr(field.annotation, "__origin__", None) is tuple and isinstance(
                    data.get(name), list
                ):
                    data = {**data, name: tuple(data[name])}
        return data

    @field_validator("*")
    @classmethod
    def _valid_text(cls, value: object) -> object:
        for text in value if isinstance(value, list) else [value]:
            if isinstance(text, str):
                try:
                    text.encode("utf-8")
                except UnicodeEncodeError:
                    raise ValueError("text must be valid Unicode (no lone surrogates)") from None
        return value


def identity_document(model: type[FrozenModel], doc: dict) -> dict:
    """`doc` (settings of `model` as JSON, perhaps written by an older version) without
    the fields of `model.HASHED_WHEN_SET` that change nothing: those at their defaults,
    and those whose served field is at its default."""

    def at_default(name: str) -> bool:
        default = model.model_fields[name].get_default(call_default_factory=True)
        if isinstance(default, BaseModel):
            default = default.model_dump(mode="json")
        elif isinstance(default, tuple):
            default = list(default)
        return doc.get(name, default) == default

    return {
        name: value
        for name, value in doc.items()
        if name not in model.HASHED_WHEN_SET
        or not (
            at_default(name) or ((served := model.HASHED_WHEN_SET[name]) and at_default(served))
        )
    }
