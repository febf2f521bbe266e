"""The data format of the window <-> control core channel: JSON of plain values, each value
converted to and from its declared Python type. No code crosses: a message is parsed as JSON
(never unpickled) and rebuilt only into the types its declaration names.

`converter(annotation)` compiles, once per annotation, a pair of functions:
- `encode(value)` checks that `value` is of the declared type and returns plain JSON values;
- `decode(plain)` checks that the JSON has the declared shape and rebuilds the value.
Both raise `WireTypeError` (a TypeError) naming where the value went wrong.

How each declared type crosses:

| declared | on the wire | notes |
| --- | --- | --- |
| `None`, `bool`, `str` | itself | |
| `int` | a JSON integer | a bool is not an int here |
| `float` | a JSON number | NaN and infinities as Python's json writes them |
| `Literal[...]` | the value | one of the listed ones |
| `enum.Enum` subclass | its `.value` | |
| `X \\| Y`, `Optional[X]` | the first arm that fits | |
| `tuple[...]`, `list[X]`, `Sequence[X]` | a JSON array | rebuilt as the declared kind |
| `dict[str, V]`, `Mapping[str, V]` | a JSON object | keys are text |
| a dataclass, a NamedTuple | a JSON object of its fields | every field, so new ones cross too |
| `pathlib.Path` | its text | |
| `Any`, `object` | plain JSON only | dicts, lists, text, numbers, bools, None |

Anything else (a callable, a Future, an object of a class the declaration does not name) does
not cross: compiling its converter fails, which the surface test catches at once.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import enum
import numbers
import operator
import os
import threading
import types
import typing
from collections.abc import Callable
from pathlib import Path, PurePath
from typing import Any

Plain = Any  # None | bool | int | float | str | list[Plain] | dict[str, Plain]


class WireTypeError(TypeError):
    """A value that is not of its declared type; `where` is its place ("limits.speed_max",
    "[2]"), `words` what was wrong."""

    def __init__(self, words: str, where: str = "") -> None:
        super().__init__(f"{where}: {words}" if where else words)
        self.words = words
        self.where = where


class Converter:
    """`encode` (value -> plain JSON values) and `decode` (plain -> value) for one type;
    `parts()` gives the converters it is made of (compiling a record's fields)."""

    __slots__ = ("decode", "encode", "name", "parts")

    def __init__(
        self,
        name: str,
        encode: Callable[[Any], Plain],
        decode: Callable[[Plain], Any],
        parts: Callable[[], list[Converter]] = list,
    ) -> None:
        self.name = name
        self.encode = encode
        self.decode = decode
        self.parts = parts

    def __repr__(self) -> str:
        return f"Converter({self.name})"


_cache: dict[Any, Converter] = {}
_cache_lock = threading.RLock()


def converter(annotation: Any) -> Converter:
    """The converter of `annotation` (compiled once; thread-safe). Raises TypeError at once for
    a type that cannot cross."""
    try:
        return _cache[annotation]
    except (KeyError, TypeError):
        pass
    with _cache_lock:
        found = _cache.get(annotation)
        if found is None:
            found = _compile(annotation)
            _cache[annotation] = found
        return found


def check_crosses(annotation: Any) -> None:
    """Compile `annotation`'s converter and every one it is made of (the fields of its records,
    at every depth): raises TypeError naming the first part that cannot cross."""
    seen: set[int] = set()
    todo = [converter(annotation)]
    while todo:
        conv = todo.pop()
        if id(conv) not in seen:
            seen.add(id(conv))
            todo.extend(conv.parts())


def type_name(annotation: Any) -> str:
    if isinstance(annotation, type):
        return annotation.__name__
    return str(annotation).replace("typing.", "")


def _fail(expected: str, value: Any) -> typing.NoReturn:
    shown = repr(value)
    if len(shown) > 80:
        shown = shown[:77] + "..."
    raise WireTypeError(f"expected {expected}, got {type(value).__name__} {shown}")


def _at(where: str, exc: WireTypeError) -> WireTypeError:
    """`exc` one level up: `where` (a field name, "[i]") put in front of its place."""
    inner = exc.where
    if inner and not inner.startswith("["):
        inner = "." + inner
    return WireTypeError(exc.words, where + inner)


# ----- plain values (Any) ------------------------------------------------------------------------


def _encode_plain(value: Any) -> Plain:
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return float(value)
    if isinstance(value, (list, tuple)):
        return [_encode_plain(v) for v in value]
    if isinstance(value, collections.abc.Mapping):
        out = {}
        for key, item in value.items():
            if not isinstance(key, str):
                _fail("text keys", key)
            out[key] = _encode_plain(item)
        return out
    if isinstance(value, numbers.Integral):  # numpy integers
        return operator.index(value)
    if isinstance(value, numbers.Real):  # numpy floats that are not Python floats
        return float(value)
    if type(value).__module__ == "numpy" and hasattr(value, "item"):  # numpy.bool_
        return _encode_plain(value.item())
    _fail("plain data (text, numbers, lists, dicts)", value)


def _decode_plain(value: Plain) -> Any:
    return value  # json.loads gives nothing but plain values


_PLAIN = Converter("Any", _encode_plain, _decode_plain)


# ----- scalars -----------------------------------------------------------------------------------


def _encode_none(value: Any) -> None:
    if value is not None:
        _fail("None", value)
    return None


def _check_bool(value: Any) -> bool:
    if value is True or value is False:
        return value
    if type(value).__module__ == "numpy" and type(value).__name__ == "bool_":
        return bool(value)
    _fail("bool", value)


def _encode_int(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        _fail("int", value)
    return operator.index(value)


def _decode_int(value: Any) -> int:
    if type(value) is not int:
        _fail("int", value)
    return value


def _to_float(value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        _fail("float", value)
    return float(value)


def _check_str(value: Any) -> str:
    if not isinstance(value, str):
        _fail("str", value)
    return value


def _encode_path(value: Any) -> str:
    if isinstance(value, PurePath):
        return os.fspath(value)
    if isinstance(value, str):
        return value
    _fail("a path", value)


def _decode_path(value: Any) -> Path:
    return Path(_check_str(value))


_SCALARS = {
    type(None): Converter("None", _encode_none, _encode_none),
    bool: Converter("bool", _check_bool, _check_bool),
    int: Converter("int", _encode_int, _decode_int),
    float: Converter("float", _to_float, _to_float),
    str: Converter("str", _check_str, _check_str),
    Path: Converter("Path", _encode_path, _decode_path),
}


# ----- compiling ---------------------------------------------------------------------------------


def _compile(tp: Any) -> Converter:
    if tp is Any or tp is object:
        return _PLAIN
    if tp is None:
        tp = type(None)
    if tp in _SCALARS:
        return _SCALARS[tp]
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is typing.Literal:
        return _literal(tp, args)
    if origin is typing.Union or origin is types.UnionType:
        return _union(tp, args)
    if origin is typing.Annotated:
        return converter(args[0])
    if tp is tuple or origin is tuple:
        return _tuple(tp, args)
    if tp in (list, collections.abc.Sequence) or origin in (list, collections.abc.Sequence):
        item = converter(args[0]) if args else _PLAIN
        return _sequence(tp, item, list if (tp is list or origin is list) else tuple)
    if tp in (dict, collections.abc.Mapping) or origin in (dict, collections.abc.Mapping):
        key = args[0] if args else str
        if key is not str:
            raise TypeError(f"{type_name(tp)} cannot cross the core's channel: keys must be str")
        return _mapping(tp, converter(args[1]) if args else _PLAIN)
    if isinstance(tp, type):
        if issubclass(tp, enum.Enum):
            return _enum(tp)
        if dataclasses.is_dataclass(tp):
            return _record(tp, [f.name for f in dataclasses.fields(tp) if f.init])
        if issubclass(tp, tuple) and hasattr(tp, "_fields"):
            return _record(tp, list(tp._fields))
        if issubclass(tp, PurePath):
            return _SCALARS[Path]
    raise TypeError(f"{type_name(tp)} cannot cross the control core's channel")


def _literal(tp: Any, values: tuple) -> Converter:
    allowed = frozenset((type(v), v) for v in values)

    def check(value: Any) -> Any:
        try:
            if (type(value), value) in allowed:
                return value
        except TypeError:
            pass
        if isinstance(value, enum.Enum) and (type(value.value), value.value) in allowed:
            return value.value
        _fail(f"one of {list(values)}", value)

    return Converter(type_name(tp), check, check)


def _union(tp: Any, arms: tuple) -> Converter:
    has_none = type(None) in arms
    others = [converter(a) for a in arms if a is not type(None)]
    name = type_name(tp)
    if len(others) == 1:
        (only,) = others

        def encode_optional(value: Any) -> Plain:
            return None if value is None else only.encode(value)

        def decode_optional(value: Plain) -> Any:
            return None if value is None else only.decode(value)

        return Converter(name, encode_optional, decode_optional, lambda: [only])

    def pick(how: str) -> Callable[[Any], Any]:
        def convert(value: Any) -> Any:
            if value is None and has_none:
                return None
            for arm in others:
                try:
                    return getattr(arm, how)(value)
                except WireTypeError:
                    continue
            _fail(name, value)

        return convert

    return Converter(name, pick("encode"), pick("decode"), lambda: list(others))


def _tuple(tp: Any, args: tuple) -> Converter:
    if not args or (len(args) == 2 and args[1] is Ellipsis):
        item = converter(args[0]) if args else _PLAIN
        return _sequence(tp, item, tuple)
    if args == ((),):  # tuple[()]
        args = ()
    items = [converter(a) for a in args]
    name = type_name(tp)
    n = len(items)

    def build(how: str, kind: type) -> Callable[[Any], Any]:
        def convert(value: Any) -> Any:
            if not isinstance(value, (list, tuple)) or len(value) != n:
                _fail(f"{name} ({n} items)", value)
            out = []
            for i, (conv, item) in enumerate(zip(items, value, strict=True)):
                try:
                    out.append(getattr(conv, how)(item))
                except WireTypeError as exc:
                    raise _at(f"[{i}]", exc) from None
            return kind(out)

        return convert

    return Converter(name, build("encode", list), build("decode", tuple), lambda: list(items))


def _sequence(tp: Any, item: Converter, kind: type) -> Converter:
    name = type_name(tp)

    def build(how: str, out_kind: type) -> Callable[[Any], Any]:
        convert_item = getattr(item, how)

        def convert(value: Any) -> Any:
            if not isinstance(value, (list, tuple)):
                _fail(name, value)
            if item is _PLAIN and how == "decode":
                return out_kind(value)
            try:
                return out_kind([convert_item(v) for v in value])
            except WireTypeError as exc:
                for i, v in enumerate(value):  # say which item (only on the way out)
                    try:
                        convert_item(v)
                    except WireTypeError as inner:
                        raise _at(f"[{i}]", inner) from None
                raise exc from None

        return convert

    return Converter(name, build("encode", list), build("decode", kind), lambda: [item])


def _mapping(tp: Any, value_conv: Converter) -> Converter:
    name = type_name(tp)

    def build(how: str) -> Callable[[Any], Any]:
        convert_value = getattr(value_conv, how)

        def convert(value: Any) -> Any:
            if not isinstance(value, collections.abc.Mapping):
                _fail(name, value)
            out = {}
            for key, item in value.items():
                if not isinstance(key, str):
                    _fail("text keys", key)
                try:
                    out[key] = convert_value(item)
                except WireTypeError as exc:
                    raise _at(f"[{key!r}]", exc) from None
            return out

        return convert

    return Converter(name, build("encode"), build("decode"), lambda: [value_conv])


def _enum(tp: type[enum.Enum]) -> Converter:
    def encode(value: Any) -> Plain:
        if isinstance(value, tp):
            return value.value
        return decode(value).value  # a raw value of one of its members

    def decode(value: Plain) -> Any:
        try:
            return tp(value)
        except (ValueError, TypeError):
            _fail(f"a {tp.__name__} value", value)

    return Converter(tp.__name__, encode, decode)


def _record(cls: type, names: list[str]) -> Converter:
    """A dataclass or NamedTuple as a JSON object of its fields. The field converters are
    compiled on first use, so a record may name itself (and import order does not matter)."""
    table: list[tuple[str, Converter]] = []
    by_name: dict[str, Converter] = {}

    def fields() -> list[tuple[str, Converter]]:
        with _cache_lock:
            if not table:
                hints = typing.get_type_hints(cls)
                compiled = []
                for name in names:
                    try:
                        compiled.append((name, converter(hints[name])))
                    except TypeError as exc:
                        raise TypeError(f"{cls.__name__}.{name}: {exc}") from None
                by_name.update(compiled)
                table.extend(compiled)
        return table

    def encode(value: Any) -> Plain:
        if not isinstance(value, cls):
            _fail(cls.__name__, value)
        out = {}
        for name, conv in table or fields():
            try:
                out[name] = conv.encode(getattr(value, name))
            except WireTypeError as exc:
                raise _at(name, exc) from None
        return out

    def decode(value: Plain) -> Any:
        if not isinstance(value, dict):
            _fail(f"{cls.__name__} (an object of its fields)", value)
        if not by_name:
            fields()
        kwargs = {}
        for name, item in value.items():
            conv = by_name.get(name)
            if conv is None:
                raise WireTypeError(f"{cls.__name__} has no field {name!r}")
            try:
                kwargs[name] = conv.decode(item)
            except WireTypeError as exc:
                raise _at(name, exc) from None
        try:
            return cls(**kwargs)
        except (TypeError, ValueError) as exc:  # a missing field, a value its checks refuse
            raise WireTypeError(f"{cls.__name__}: {exc}") from None

    return Converter(cls.__name__, encode, decode, lambda: [conv for _, conv in fields()])
