"""Pickling of the Python front ends that hold a :class:`uuv_gym._core.BatchCore`.

The core serialises itself (parameters, every env's state and generator), so an env
pickled or deep-copied mid-episode continues bitwise identically; this is what lets
``AsyncVectorEnv`` and SB3's ``SubprocVecEnv`` ship envs to worker processes.
"""

from __future__ import annotations

import copy
from typing import Any, ClassVar, Optional, TypeVar

from uuv_gym import _core

__all__ = ["CorePickle"]

_T = TypeVar("_T", bound="CorePickle")


class CorePickle:
    """Mixin: ``__getstate__``/``__setstate__``/``__deepcopy__`` through the core's bytes.

    The class keeps its core in ``self._core`` (``None`` once closed). Attributes named
    in ``_transient`` (window handles and the like) are dropped and come back as None.
    """

    _transient: ClassVar[tuple[str, ...]] = ()

    def __getstate__(self) -> dict[str, Any]:
        drop = ("_core", *self._transient)
        state = {k: v for k, v in self.__dict__.items() if k not in drop}
        core: Optional[_core.BatchCore] = self.__dict__.get("_core")
        state["_core_bytes"] = None if core is None else core.to_bytes()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        state = dict(state)
        data = state.pop("_core_bytes")
        self.__dict__.update(state)
        for k in self._transient:
            setattr(self, k, None)
        self.__dict__["_core"] = None if data is None else _core.BatchCore.from_bytes(data)

    def __deepcopy__(self: _T, memo: dict[int, Any]) -> _T:
        new = type(self).__new__(type(self))
        new.__setstate__(copy.deepcopy(self.__getstate__(), memo))
        return new
