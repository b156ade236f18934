"""A small owner for long-lived named tasks (STYLE item 3).

`TaskScope` is an async context manager around an `asyncio.TaskGroup`: `start()`
creates a named task in the group; leaving the scope cancels every task it
started *and awaits them*. Task bodies in `link` contain their own errors (log
and carry on), so one failing peer never tears down its siblings.
"""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from types import TracebackType
from typing import Any, Self


class TaskScope:
    """Starts named tasks in a TaskGroup; cancels and awaits them on exit."""

    def __init__(self) -> None:
        self._tg: asyncio.TaskGroup | None = None
        self._tasks: set[asyncio.Task[Any]] = set()

    async def __aenter__(self) -> Self:
        self._tg = asyncio.TaskGroup()
        await self._tg.__aenter__()
        return self

    def start(self, coro: Coroutine[Any, Any, Any], name: str) -> asyncio.Task[Any]:
        """Run `coro` as a task named `name` until it ends or the scope closes."""
        if self._tg is None:
            coro.close()
            raise RuntimeError("TaskScope.start() outside `async with`")
        task = self._tg.create_task(coro, name=name)
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    async def __aexit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for task in list(self._tasks):
            task.cancel()
        tg, self._tg = self._tg, None
        if tg is not None:
            # The body's own exception propagates unchanged (not wrapped in an
            # ExceptionGroup); our tasks contain their errors, so the group only
            # has cancellations to collect.
            await tg.__aexit__(None, None, None)
