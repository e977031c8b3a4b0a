"""Tables of named objects that a configuration selects from and a plugin extends.

A :class:`Registry` is the one place where a kind of thing is known by name
(:data:`sagin.config.CHANNEL_MODELS`: the channel models of ``scenario.channel.model``). The
configuration checks a name against it when it is loaded, so a command refuses an unknown
name before it creates anything; the layer that implements the things looks their objects up
in the same table. This module sits at the bottom of the package (it imports nothing of it),
so both can use it.

The built-in names of a table are declared where the table is made, because the
configuration may be loaded before the layer that implements them is imported; that layer
registers their objects when it is imported, plugins register more.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Generic, TypeVar

__all__ = ["Registry"]

T = TypeVar("T")


class Registry(Generic[T]):
    """Names -> objects of one kind, each registered once.

    :param what: what the objects are, for messages (``"channel model"``).
    :param builtin: names that are valid from the start; their objects are registered later,
        by the layer that implements them (once each, as any other name).
    """

    def __init__(self, what: str, builtin: Iterable[str] = ()) -> None:
        self.what = what
        self._declared = set(builtin)
        self._objects: dict[str, T] = {}

    def register(self, name: str, obj: T) -> None:
        """Make ``obj`` known as ``name``.

        :raises ValueError: ``name`` already has an object.
        """
        if name in self._objects:
            raise ValueError(f"{self.what} {name!r} is already registered")
        self._objects[name] = obj

    def unregister(self, name: str) -> None:
        """Forget a registered object (tests that register one for a while); a built-in name
        stays declared."""
        del self._objects[name]

    def __contains__(self, name: object) -> bool:
        return name in self._declared or name in self._objects

    def names(self) -> tuple[str, ...]:
        """Every valid name, sorted."""
        return tuple(sorted(self._declared | set(self._objects)))

    def unknown(self, name: str) -> str:
        """The message that refuses ``name``: the registered names and where others come from."""
        return (
            f"unknown {self.what} {name!r}; registered: {', '.join(self.names())} "
            "(a plugin registers others)"
        )

    def lookup(self, name: str) -> T:
        """The object registered as ``name``.

        :raises KeyError: no object is registered under ``name`` (with :meth:`unknown`'s
            message for a name that is not valid at all).
        """
        try:
            return self._objects[name]
        except KeyError:
            if name in self._declared:
                raise KeyError(
                    f"{self.what} {name!r} is built in, but the module that implements it has "
                    "not registered it"
                ) from None
            raise KeyError(self.unknown(name)) from None
