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


def config_fields(module: str, cls: str) -> list[Field]:
    """The fields of dataclass `cls` in `module`, from the source: name, type, literal default
    and the docstring under it (every field must have one)."""
    source = Path(importlib.util.find_spec(module).origin).read_text()
    tree = ast.parse(source)
    names = {"__builtins__": builtins, "Literal": Literal, **literal_aliases(tree)}
    body = next(n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == cls).body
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
        kind = eval(ast.unparse(node.annotation), names)  # noqa: S307
        fields.append(Field(name, kind, default, " ".join(doc.value.value.split())))
    return fields


def literal_aliases(tree: ast.Module) -> dict[str, Any]:
    """The module's `Name = Literal[...]` aliases (a field's choices), evaluated."""
    return {
        n.targets[0].id: eval(ast.unparse(n.value), {"Literal": Literal})  # noqa: S307
        for n in tree.body
        if isinstance(n, ast.Assign)
        and isinstance(n.targets[0], ast.Name)
        and isinstance(n.value, ast.Subscript)
        and ast.unparse(n.value.value) == "Literal"
    }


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

        wrapped.__signature__ = inspect.Signature(params)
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
