"""Name -> constructor registries (datasets, models, pipelines) with "did you mean" errors."""

from __future__ import annotations

import importlib
import fnmatch
import inspect
import numbers
from typing import Any, Callable, Dict, List, Mapping, Sequence

from .errors import GStereoError, did_you_mean


def import_modules(package: str, modules: Sequence[str]) -> None:
    """Import the modules that fill a registry (each registers its entries on import). A module that is
    missing or fails to import is an error, never a registry silently left without its entries."""
    for mod in modules:
        importlib.import_module(f"{package}.{mod}")


class Registry:
    """A mapping from names to constructors, filled with the :meth:`register` decorator.

    >>> r = Registry("model")
    >>> @r.register("foo")
    ... def make_foo(): return 1
    >>> r.create("foo")
    1
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._entries: Dict[str, Callable[..., Any]] = {}
        self._doc: Dict[str, str] = {}

    def register(self, name: str, doc: str = "") -> Callable:
        def deco(fn: Callable) -> Callable:
            if name in self._entries:
                raise ValueError(f"{self.kind} {name!r} registered twice")
            self._entries[name] = fn
            self._doc[name] = doc or (fn.__doc__ or "").strip().split("\n")[0]
            return fn

        return deco

    def names(self, pattern: str = "*") -> List[str]:
        return sorted(n for n in self._entries if fnmatch.fnmatch(n, pattern))

    def __contains__(self, name: str) -> bool:
        return name in self._entries

    def get(self, name: str) -> Callable[..., Any]:
        if name not in self._entries:
            raise GStereoError(f"unknown {self.kind} {name!r}{did_you_mean(name, self._entries)}; "
                               f"known: {', '.join(self.names())}")
        return self._entries[name]

    def parameters(self, name: str) -> Dict[str, inspect.Parameter]:
        """The parameters of ``name``'s constructor by name (what ``create`` checks, what callers may offer)."""
        return dict(inspect.signature(self.get(name)).parameters)

    def create(self, name: str, **kwargs: Any) -> Any:
        """Build ``name``; keyword arguments that are ``None`` are dropped (defaults win).

        Unknown keywords (when the constructor has no ``**kwargs``) and values whose type differs
        from the default's are a :class:`GStereoError` naming the option (see :func:`check_options`).
        """
        fn = self.get(name)
        kw = {k: v for k, v in kwargs.items() if v is not None}
        params = self.parameters(name).values()
        named = {p.name: (None if p.default is p.empty else p.default) for p in params
                 if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        open_ended = any(p.kind == p.VAR_KEYWORD for p in params)
        check_options(kw, named, f"{self.kind} {name!r}", open_ended)
        return fn(**kw)

    def describe(self, name: str) -> str:
        return self._doc.get(name, "")


def _kind(default: Any) -> str:
    if isinstance(default, bool):
        return "true or false"
    if isinstance(default, numbers.Integral):
        return "an integer"
    if isinstance(default, numbers.Real):
        return "a number"
    if isinstance(default, str):
        return "a string"
    if isinstance(default, (list, tuple)):
        return "a list"
    if isinstance(default, Mapping):
        return "a mapping"
    return ""


def _fits(value: Any, default: Any) -> bool:
    kind = _kind(default)
    if kind == "true or false":
        return isinstance(value, bool)
    if kind == "an integer":
        return isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if kind == "a number":
        return isinstance(value, numbers.Real) and not isinstance(value, bool)
    if kind == "a string":
        return isinstance(value, str)
    if kind == "a list":
        return isinstance(value, (list, tuple))
    if kind == "a mapping":
        return isinstance(value, Mapping)
    return True  # no default to compare with (None or an object): the constructor checks


def check_options(options: Mapping[str, Any], defaults: Mapping[str, Any], what: str, open_ended: bool = False,
                  numbers_only: bool = False) -> None:
    """Refuse option names ``what`` does not take (with "did you mean") and values of another type
    than the default's (``P2=abc`` where P2 is a number), so a typo never reaches the code as a
    TypeError. ``open_ended``: names beyond ``defaults`` are passed on (a ``**kwargs`` constructor).
    ``numbers_only``: check only options whose default is a number (others may take several types)."""
    for key, value in options.items():
        if key not in defaults:
            if open_ended:
                continue
            raise GStereoError(f"unknown option {key!r} for {what}{did_you_mean(key, defaults)}; known: {', '.join(sorted(defaults)) or 'none'}")
        if numbers_only and _kind(defaults[key]) not in ("an integer", "a number"):
            continue
        if value is not None and not _fits(value, defaults[key]):
            raise GStereoError(
                f"option {key}={value!r} for {what} must be {_kind(defaults[key])} (default {defaults[key]!r})"
            )
