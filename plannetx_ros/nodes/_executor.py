"""``DirectExecutor``: a single-threaded rclpy executor with a cheap wait, for the planner's hot path.

rclpy's ``SingleThreadedExecutor`` (Jazzy, rclpy 7.1) rebuilds its wait set in Python on every
iteration: it filters every entity through its callback group, enters each handle in an
``ExitStack``, sums ``NumberOfEntities`` over the QoS event handlers and allocates a new rcl wait
set; then it wraps each ready callback in a ``Task``. For the planner node (3 subscriptions, 7
parameter services, a timer, 14 QoS event handlers) that is ~0.3 ms per iteration on this machine,
and a plan cycle takes three iterations (lead prediction, speed limit, ego state).

This executor keeps one rcl wait set (rebuilt only when the number of entities changes), refills it
with the same entities each iteration and runs every ready callback synchronously, in rclpy's own
order (QoS events, timers, subscriptions, guard conditions, clients, services) and through rclpy's
own ``_take_*`` functions, so what a callback sees is the same. It takes the plain path only while
nothing else needs the scheduler: when a coroutine is pending (a ``Task`` from ``create_task``, a
future's done callback, an ``async`` callback that awaits) or a node holds a waitable that is not a
QoS event handler (an action server, say), it hands that iteration to ``SingleThreadedExecutor``.
A node's entities are created and destroyed only in the spinning thread (the planner node does so;
rclpy's ``Node`` wakes the executor when it does).
"""
from __future__ import annotations

from typing import Any, Callable, Optional, Union

from rclpy.event_handler import EventHandler
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor, TimeoutObject
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.task import Task
from rclpy.utilities import timeout_sec_to_nsec


class DirectExecutor(SingleThreadedExecutor):
    """Drop-in ``SingleThreadedExecutor`` (``spin``, ``spin_once``, ``spin_until_future_complete``)
    with a reused wait set and synchronous dispatch; see the module docstring for when it defers."""

    def __init__(self, *, context: Any = None) -> None:
        super().__init__(context=context)
        self._ws: Any = None
        self._ws_key: tuple[int, ...] = ()

    def _spin_once_impl(self, timeout_sec: Optional[Union[float, TimeoutObject]] = None,
                        wait_condition: Callable[[], bool] = lambda: False) -> None:
        if self._is_shutdown or wait_condition():
            return
        nodes = self.get_nodes()
        subs, timers, clients, services, guards, events = [], [], [], [], [], []
        for node in nodes:
            subs.extend(node.subscriptions)
            timers.extend(node.timers)
            clients.extend(node.clients)
            services.extend(node.services)
            guards.extend(node.guards)
            events.extend(node.waitables)
        if self._tasks or self._cb_iter is not None or not all(type(w) is EventHandler for w in events):
            # something needs rclpy's scheduler (pending coroutines, other waitables): its iteration
            return super()._spin_once_impl(timeout_sec, wait_condition)
        own = (self._guard, self._sigint_gc)
        key = (len(subs), len(guards) + len(own), len(timers), len(clients), len(services), len(events))
        if self._ws is None or key != self._ws_key:
            self._drop_wait_set()
            self._ws = _rclpy.WaitSet(*key, self._context.handle)
            self._ws_key = key
        ws = self._ws
        timeout = timeout_sec.timeout if isinstance(timeout_sec, TimeoutObject) else timeout_sec
        try:
            ws.clear_entities()
            for s in subs:
                ws.add_subscription(s.handle)
            for c in clients:
                ws.add_client(c.handle)
            for v in services:
                ws.add_service(v.handle)
            for t in timers:
                ws.add_timer(t.handle)
            for g in guards:
                ws.add_guard_condition(g.handle)
            for g in own:
                ws.add_guard_condition(g.handle)
            for e in events:
                e.add_to_wait_set(ws)
            ws.wait(timeout_sec_to_nsec(timeout))
        except InvalidHandle:  # an entity was destroyed meanwhile: the next iteration sees the new set
            self._drop_wait_set()
            return
        if self._is_shutdown:
            return
        if not self._context.ok():
            raise ExternalShutdownException()
        ready_subs = set(ws.get_ready_entities("subscription"))
        ready_guards = set(ws.get_ready_entities("guard_condition"))
        ready_timers = set(ws.get_ready_entities("timer"))
        ready_clients = set(ws.get_ready_entities("client"))
        ready_services = set(ws.get_ready_entities("service"))
        work: list[tuple[Any, Callable[[Any], Any]]] = [(e, self._take_waitable) for e in events if e.is_ready(ws)]
        work += [(t, self._take_timer) for t in timers
                 if t.handle.pointer in ready_timers and t.handle.is_timer_ready()]
        work += [(s, self._take_subscription) for s in subs if s.handle.pointer in ready_subs]
        work += [(g, self._take_guard_condition) for g in guards if g.handle.pointer in ready_guards]
        work += [(c, self._take_client) for c in clients if c.handle.pointer in ready_clients]
        work += [(v, self._take_service) for v in services if v.handle.pointer in ready_services]
        for entity, take in work:
            self._run(entity, take)

    def _run(self, entity: Any, take: Callable[[Any], Any]) -> None:
        """Take the entity's data and run its callback now; a coroutine that awaits stays a Task."""
        with self._work_tracker:
            call = take(entity)
            if call is None:
                return
            task = Task(call, executor=self)
            task()
        if not task.done():
            with self._tasks_lock:
                self._tasks.append((task, entity, None))
            return
        if task.exception() is not None:
            raise task.exception()  # type: ignore[misc]

    def _drop_wait_set(self) -> None:
        if self._ws is not None:
            try:
                self._ws.destroy_when_not_in_use()
            except (AttributeError, InvalidHandle):
                pass
        self._ws = None
        self._ws_key = ()

    def shutdown(self, timeout_sec: Optional[float] = None) -> bool:
        ok = super().shutdown(timeout_sec)
        self._drop_wait_set()
        return bool(ok)
