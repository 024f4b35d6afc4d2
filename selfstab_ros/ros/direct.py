"""Per-message shortcuts through rclpy's Python wrappers, for the control loop's two hot calls.

At control rate a fleet process publishes thousands of cmds and takes as many states a second,
and part of each costs Python wrappers around a C++ call that decide nothing for us:

* ``Publisher.publish(bytes)`` enters the publisher handle's context manager, tests the
  argument against the message class and then bytes, and calls the C++ ``publish_raw``: about
  2.4 us of a 4.7 us publish here (``timeit``, one node; docs/fleet.md, session 8).
  :func:`raw_publisher` returns the C++ call itself.
* The EventsExecutor reads, for every message it hands over, the subscription's ``handle`` and
  ``callback`` (Python properties), ``_callback_type.value`` and
  ``CallbackType.MessageOnly.value`` (enum lookups, Python code in 3.11): about 1.0-1.3 us a
  message. :func:`direct_dispatch` turns them into plain attributes.

Both fall back to the plain rclpy objects when this rclpy does not look as expected (another
version with other internals), so they can cost a shortcut, never a message: tests check that
the shortcuts are taken with the pinned rclpy and that messages still flow.

Why skipping the handle's context manager is safe here: it holds a publisher against being
destroyed by another thread while it publishes. The supervisor's executors are single-threaded
(``make_executor``), so a node's publisher is destroyed in the thread that would publish, never
during a publish; and a publish on a destroyed publisher raises (rcl checks the pointer, tested),
which the spin loop answers as any escaped exception. Whoever spins a supervisor in an executor
of their own with several threads (rclpy's ``MultiThreadedExecutor``) must remove it from the
executor before destroying it: a destroy racing a publish in another thread is what the
guard would have deferred.
"""
from __future__ import annotations

import inspect
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

__all__ = ['direct_dispatch', 'raw_publisher']


def raw_publisher(publisher: Any) -> Callable[[bytes], None]:
    """Return a function publishing CDR bytes on ``publisher``: its C++ ``publish_raw`` if found.

    Falls back to ``publisher.publish`` (which takes bytes too) on an rclpy whose publisher
    keeps its handle elsewhere.
    """
    handle = getattr(publisher, '_Publisher__publisher', None)
    publish_raw = getattr(handle, 'publish_raw', None)
    if handle is None or handle is not getattr(publisher, 'handle', None) or not callable(
            publish_raw):
        return publisher.publish  # type: ignore[no-any-return]
    return publish_raw  # type: ignore[no-any-return]


def _subscription_class() -> type:
    """The plain-attribute subclass of rclpy's Subscription, made once."""
    global _DIRECT
    if _DIRECT is None:
        from rclpy.subscription import Subscription

        kinds = Subscription.CallbackType

        class DirectSubscription(Subscription):
            """A Subscription whose per-message attributes are plain values, not properties.

            ``handle`` and ``callback`` shadow the base class's properties with class
            attributes, so the instance's own values are read from its ``__dict__``;
            ``CallbackType`` gives the executor the same enum values as plain attributes
            (``.value`` without the enum's property). The callback is never reassigned.
            """

            handle: Any = None
            callback: Any = None
            CallbackType: Any = SimpleNamespace(**{  # noqa: N815 -- the name rclpy reads
                kind.name: SimpleNamespace(value=kind.value) for kind in kinds})

        _DIRECT = DirectSubscription
    return _DIRECT


_DIRECT: type | None = None


def _takes_info_too(callback: Any) -> bool:
    """Whether ``callback`` can be called with the message and its info as well as without."""
    try:
        signature = inspect.signature(callback)
        signature.bind(object())
        signature.bind(object(), object())
    except (TypeError, ValueError):
        return False
    return True


def direct_dispatch(subscription: Any) -> bool:
    """Make ``subscription``'s per-message attributes plain; return whether it was done.

    Done only to an rclpy ``Subscription`` with the internals this was written against (its
    handle in ``_Subscription__subscription``, its callback in ``_callback``, a
    ``MessageOnly`` callback type); anything else is left as it is.

    ``_callback_type`` stays the real enum member unless the callback also takes a second,
    optional argument: rclpy's Python executors compare it by identity and, when it is not
    ``MessageOnly``, call the callback with the message and its info. The supervisor's state
    and nominal callbacks take that optional argument, so both executors call them right and
    the EventsExecutor reads a plain ``value``.
    """
    from rclpy.subscription import Subscription
    cls = _subscription_class()
    if type(subscription) is not Subscription:
        return type(subscription) is cls
    state = vars(subscription)
    handle = state.get('_Subscription__subscription')
    callback = state.get('_callback')
    if (handle is None or callback is None or subscription.handle is not handle
            or state.get('_callback_type') is not Subscription.CallbackType.MessageOnly):
        return False
    subscription.__class__ = cls
    state['handle'] = handle
    state['callback'] = callback
    if _takes_info_too(callback):
        state['_callback_type'] = cls.CallbackType.MessageOnly
    return True
