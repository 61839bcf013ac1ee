"""Command-line options made from a config dataclass: one option per field, with the field's
type, default and docstring (its help), so a config field and its option cannot drift apart.

The dataclass is read from its module's source, not imported: `dsgen --help` stays fast while
the configs live beside torch and the renderer.
"""

from __future__ import annotations

import ast
import builtins
import functools
import importlib.util
import inspect
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.markup import escape


def opt(help: str, **kw):
    """A typer option whose help is shown as written: Rich markup would take the "[ray]" of
    "pip install 'dsgen[ray]'" for a style and drop it."""
    return typer.Option(help=escape(help), **kw)


FACTORY = object()
"""The default of a field made by a factory (`field(default_factory=...)`): no literal."""


@dataclass(frozen=True)
class Field:
    """One field of a config dataclass as its source writes it."""

    name: str
    type: Any
    default: Any
    """The literal default, inspect.Parameter.empty for a required field, or FACTORY."""
    doc: str


def config_fields(module: str, cls: str) -> list[Field]:
    """The fields of dataclass `cls` in `module`, from the source: name, type, literal default
    and the docstring under it (every field must have one)."""
    source = Path(importlib.util.find_spec(module).origin).read_text()
    body = next(
        n for n in ast.parse(source).body if isinstance(n, ast.ClassDef) and n.name == cls
    ).body
    fields = []
    for node, doc in zip(body, [*body[1:], None], strict=True):
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        name = node.target.id
        if not (isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant)):
            raise TypeError(f"{module}.{cls}.{name} has no docstring (it is the option's help)")
        try:
            default = (
                inspect.Parameter.empty if node.value is None else ast.literal_eval(node.value)
            )
        except ValueError:
            default = FACTORY
        kind = eval(ast.unparse(node.annotation), {"__builtins__": builtins})  # noqa: S307
        fields.append(Field(name, kind, default, " ".join(doc.value.value.split())))
    return fields


def config_options(module: str, cls: str, exclude: tuple[str, ...] = ()):
    """Decorator: the command gets a --option per field of `module.cls` (but `exclude`), in field
    order where its parameter `fields` stands, and is called with them as the dict `fields`."""
    fields = [f for f in config_fields(module, cls) if f.name not in exclude]
    made = [f.name for f in fields if f.default is FACTORY]
    if made:
        raise TypeError(f"{cls} fields {made} have factory defaults: exclude them")

    def decorate(command):
        generated = [
            inspect.Parameter(
                f.name,
                inspect.Parameter.KEYWORD_ONLY,
                annotation=Annotated[f.type, opt(f.doc)],
                default=f.default,
            )
            for f in fields
        ]
        params = []
        for p in inspect.signature(command, eval_str=True).parameters.values():
            if p.name == "fields":
                params += generated
            else:
                params.append(p.replace(kind=inspect.Parameter.KEYWORD_ONLY))

        @functools.wraps(command)
        def wrapped(**kwargs):
            values = {f.name: kwargs.pop(f.name) for f in fields}
            return command(fields=values, **kwargs)

        wrapped.__signature__ = inspect.Signature(params)
        wrapped.__annotations__ = {p.name: p.annotation for p in params}
        return wrapped

    return decorate
