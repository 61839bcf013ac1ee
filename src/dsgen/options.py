"""Command-line options made from a config dataclass: one option per field, with the field's
type, default and docstring (its help), so a config field and its option cannot drift apart.

The configs are imported: they live in light modules (pipeline/config.py, learn/config.py,
datasets/ingest_config.py) that import nothing heavy at module level, so `dsgen --help` stays
fast.
"""

from __future__ import annotations

import ast
import dataclasses
import functools
import inspect
import textwrap
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import typer
from rich.markup import escape


def opt(help: str, **kw):
    """A typer option whose help is shown as written: Rich markup would take the "[ray]" of
    "pip install 'dsgen-deep-shading[ray]'" for a style and drop it."""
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


def config_fields(cls: type) -> list[Field]:
    """The fields of config dataclass `cls`: name, type (resolved by typing), default, and the
    docstring under it in the class's source (every field must have one: it is the help)."""
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    out = []
    for f in dataclasses.fields(cls):
        if f.name not in docs:
            raise TypeError(f"{cls.__name__}.{f.name} has no docstring (it is the option's help)")
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = FACTORY
        else:
            default = inspect.Parameter.empty
        out.append(Field(f.name, hints[f.name], default, docs[f.name]))
    return out


def field_docs(cls: type) -> dict[str, str]:
    """Each field's docstring (the string literal under it), from the class's source."""
    top = ast.parse(textwrap.dedent(inspect.getsource(cls))).body[0]
    assert isinstance(top, ast.ClassDef)  # the source of a class
    body = top.body
    docs = {}
    for node, doc in zip(body, [*body[1:], None], strict=True):
        if isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            if isinstance(doc, ast.Expr) and isinstance(doc.value, ast.Constant):
                docs[node.target.id] = " ".join(str(doc.value.value).split())
    return docs


def config_options(cls: type, exclude: tuple[str, ...] = ()):
    """Decorator: the command gets a --option per field of config dataclass `cls` (but
    `exclude`), in field order where its parameter `fields` stands, and is called with them as
    the dict `fields`."""
    fields = [f for f in config_fields(cls) if f.name not in exclude]
    made = [f.name for f in fields if f.default is FACTORY]
    if made:
        raise TypeError(f"{cls.__name__} fields {made} have factory defaults: exclude them")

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
        generated += [
            inspect.Parameter(
                "config",
                inspect.Parameter.KEYWORD_ONLY,
                annotation=Annotated[Path | None, opt(CONFIG_HELP, metavar="FILE")],
                default=None,
            ),
            inspect.Parameter("ctx", inspect.Parameter.KEYWORD_ONLY, annotation=typer.Context),
        ]
        params = []
        for p in inspect.signature(command, eval_str=True).parameters.values():
            if p.name == "fields":
                params += generated
            else:
                params.append(p.replace(kind=inspect.Parameter.KEYWORD_ONLY))

        @functools.wraps(command)
        def wrapped(**kwargs):
            ctx, path = kwargs.pop("ctx"), kwargs.pop("config")
            values = {f.name: kwargs.pop(f.name) for f in fields}
            if path is not None:
                given = {n for n in values if ctx.get_parameter_source(n).name == "COMMANDLINE"}
                for name, value in read_config(path, fields).items():
                    if name not in given:  # a flag on the command line wins
                        values[name] = value
            return command(fields=values, **kwargs)

        wrapped.__signature__ = inspect.Signature(params)  # type: ignore[attr-defined]
        wrapped.__annotations__ = {p.name: p.annotation for p in params}
        return wrapped

    return decorate


CONFIG_HELP = (
    "A TOML file of this command's settings, named as its options (batch_size or batch-size); "
    "options given on the command line override it."
)


def read_config(path: Path, fields: list[Field]) -> dict[str, Any]:
    """The settings of a --config TOML file, each checked against its field's type."""
    import tomllib

    try:
        data = tomllib.loads(Path(path).read_text())
    except OSError as e:
        raise ValueError(f"--config '{path}': {e.strerror or e}") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"--config '{path}' is not valid TOML ({e})") from None
    by_name = {f.name: f for f in fields}
    out = {}
    for key, value in data.items():
        name = key.replace("-", "_")
        if name not in by_name:
            known = ", ".join(f.name for f in fields)
            raise ValueError(f"--config '{path}': unknown setting {key!r}; known: {known}")
        out[name] = checked(by_name[name], value, path)
    return out


def checked(f: Field, value: Any, path: Path) -> Any:
    """`value` if it fits the field's type (int, float, str, bool, a Literal's choices, or
    None where the field may be None); else one clear error."""
    kinds = typing.get_args(f.type) if typing.get_origin(f.type) in UNIONS else (f.type,)
    for kind in kinds:
        if kind is type(None) and value is None:
            return value
        if typing.get_origin(kind) is Literal and value in typing.get_args(kind):
            return value
        if kind is float and isinstance(value, int | float) and not isinstance(value, bool):
            return float(value)
        if kind in (int, str, bool) and type(value) is kind:
            return value
    want = " or ".join(
        "one of " + ", ".join(map(repr, typing.get_args(k)))
        if typing.get_origin(k) is Literal
        else getattr(k, "__name__", str(k))
        for k in kinds
    )
    raise ValueError(f"--config '{path}': {f.name} = {value!r}; expected {want}")


UNIONS = (typing.Union, types.UnionType)
