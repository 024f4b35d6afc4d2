"""``selfstab call``: the supervisor's services from a wheel install (no ``ros2`` CLI there).

    selfstab call save-model                 Trigger   <node>/save_model
    selfstab call enable true|false          SetBool   <node>/enable
    selfstab call learn true|false           SetBool   <node>/learn
    selfstab call lifecycle get              GetState  <node>/get_state
    selfstab call lifecycle set TRANSITION   ChangeState <node>/change_state
                                             (configure, activate, deactivate, cleanup, shutdown)

``--node`` is the supervisor's fully qualified node name: ``/supervisor`` unless it was renamed
(``__node:=``) or namespaced (``__ns:=/robot1`` gives ``/robot1/supervisor``; a fleet's robot
``r1`` is ``/r1/supervisor``). ``--node`` and ``--timeout`` go before or after the command
(``selfstab call lifecycle get --node /r1/supervisor``). The call uses the
environment's ROS_DOMAIN_ID and discovery range, like any node of the robot's stack. Exit 0 when
the service answered success, 1 when it answered failure, 2 when it did not answer (no such node,
timeout) or for a bad argument.
"""
from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

TRANSITIONS = ('configure', 'activate', 'deactivate', 'cleanup', 'shutdown')
_SETTLE = 0.3  # s after discovery before the first request
_RESEND = 1.0  # s between requests to an idempotent service that has not answered
_CHANGE_WAIT = 2.0  # s to wait for a transition's answer before reading the state instead
_BOOLS = {'true': True, 'on': True, '1': True, 'false': False, 'off': False, '0': False}


class CallError(Exception):
    """The service did not answer (missing, or too slow)."""


def service_name(node: str, service: str) -> str:
    """Return ``<node>/<service>`` with the node name made absolute."""
    base = node if node.startswith('/') else '/' + node
    return base.rstrip('/') + '/' + service


def await_answer(client: Any, request: Any, spin_once: Callable[[], None], deadline: float, *,
                 retry: bool = True) -> Any | None:
    """Send ``request`` on a ready ``client``; return the first answer, None at ``deadline``.

    Right after discovery an answer can be lost (the server's response writer has not yet
    matched the client's reader), so an idempotent request (``retry``) is sent again every
    second until one comes. ``spin_once`` spins the client's executor briefly.
    """
    futures = [client.call_async(request)]
    sent = time.monotonic()
    while not any(f.done() for f in futures):
        now = time.monotonic()
        if now > deadline:
            return None
        if retry and now - sent > _RESEND:
            futures.append(client.call_async(request))
            sent = now
        spin_once()
    return next(f for f in futures if f.done()).result()


class ServiceCaller:
    """One private rclpy context and node for all the calls of one command.

    Right after discovery a response can be lost (the server's response writer has not yet
    matched this client's reader), so each client waits a moment once its service is ready
    and, for idempotent services (``retry``), sends the request again every second until an
    answer comes. Clients are kept, so a second call to a service needs no discovery.
    """

    def __init__(self) -> None:
        """Initialise rclpy in a fresh context with one node."""
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        self._rclpy = rclpy
        self.context = Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('selfstab_call', context=self.context,
                                      start_parameter_services=False, enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._clients: dict[str, Any] = {}

    def _client(self, srv_type: Any, name: str, deadline: float, timeout: float) -> Any:
        client = self._clients.get(name)
        if client is not None:
            return client
        client = self.node.create_client(srv_type, name)
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise CallError(f'no service {name} after {timeout:g} s: is the node running, '
                                'under that name, in this ROS_DOMAIN_ID?')
            self.executor.spin_once(timeout_sec=0.05)
        settle = time.monotonic() + _SETTLE
        while time.monotonic() < settle:
            self.executor.spin_once(timeout_sec=0.05)
        self._clients[name] = client
        return client

    def prepare(self, srv_type: Any, name: str, timeout: float = 5.0) -> None:
        """Discover a service now, so later calls to it spend their time on the answer.

        Raises:
            CallError: when no server appears within ``timeout`` seconds.

        """
        self._client(srv_type, name, time.monotonic() + timeout, timeout)

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = 5.0, *,
             retry: bool = True) -> Any:
        """Return the service's response.

        Raises:
            CallError: when no server appears or no answer comes within ``timeout`` seconds.

        """
        deadline = time.monotonic() + timeout
        client = self._client(srv_type, name, deadline, timeout)
        answer = await_answer(client, request, lambda: self.executor.spin_once(timeout_sec=0.05),
                              deadline, retry=retry)
        if answer is None:
            raise CallError(f'{name} did not answer within {timeout:g} s')
        return answer

    def close(self) -> None:
        """Destroy the node and the context."""
        self.executor.remove_node(self.node)
        self.node.destroy_node()
        self.executor.shutdown()
        self._rclpy.try_shutdown(context=self.context)


def call_service(srv_type: Any, name: str, request: Any, timeout: float = 5.0, *,
                 retry: bool = True) -> Any:
    """Call one service in a private rclpy context (see :class:`ServiceCaller`)."""
    caller = ServiceCaller()
    try:
        return caller.call(srv_type, name, request, timeout, retry=retry)
    finally:
        caller.close()


def parse_bool(text: str) -> bool:
    """Return the truth value of ``true/on/1`` or ``false/off/0``; ValueError otherwise."""
    try:
        return _BOOLS[text.lower()]
    except KeyError:
        raise ValueError(f'expected true or false, got {text!r}') from None


def save_model(caller: ServiceCaller, node: str, timeout: float) -> tuple[bool, str]:
    """Call ``<node>/save_model``; return its success and message."""
    from std_srvs.srv import Trigger
    res = caller.call(Trigger, service_name(node, 'save_model'), Trigger.Request(), timeout)
    return bool(res.success), str(res.message)


def set_bool(caller: ServiceCaller, node: str, service: str, value: bool,
             timeout: float) -> tuple[bool, str]:
    """Call the SetBool service ``<node>/<service>`` (enable, learn) with ``value``."""
    from std_srvs.srv import SetBool
    res = caller.call(SetBool, service_name(node, service), SetBool.Request(data=value), timeout)
    return bool(res.success), str(res.message)


def get_state(caller: ServiceCaller, node: str, timeout: float) -> tuple[bool, str]:
    """Read the lifecycle state of ``node``: ``(True, 'state: LABEL (id N)')``."""
    from lifecycle_msgs.srv import GetState
    res = caller.call(GetState, service_name(node, 'get_state'), GetState.Request(), timeout)
    return True, f'state: {res.current_state.label} (id {res.current_state.id})'


#: the state each transition leads to (lifecycle_msgs' primary states)
TARGETS = {'configure': 'inactive', 'activate': 'active', 'deactivate': 'inactive',
           'cleanup': 'unconfigured', 'shutdown': 'finalized'}


def _state(caller: ServiceCaller, node: str, timeout: float) -> str:
    from lifecycle_msgs.srv import GetState
    res = caller.call(GetState, service_name(node, 'get_state'), GetState.Request(), timeout)
    return str(res.current_state.label)


def change_state(caller: ServiceCaller, node: str, transition: str,
                 timeout: float) -> tuple[bool, str]:
    """Trigger a transition; a lost answer is recovered by reading the state, never resent blindly.

    A second ``activate`` after a first that worked would be refused, so the request is sent
    again only while the node is still in the state it was in before.
    """
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState
    if transition not in TARGETS:
        raise ValueError(f'unknown transition {transition!r}; one of {", ".join(TRANSITIONS)}')
    deadline = time.monotonic() + timeout
    before = _state(caller, node, timeout)
    caller.prepare(ChangeState, service_name(node, 'change_state'),
                   max(0.5, deadline - time.monotonic()))
    request = ChangeState.Request(transition=Transition(label=transition))
    while True:
        left = deadline - time.monotonic()
        if left <= 0:
            raise CallError(f'{service_name(node, "change_state")} did not answer within '
                            f'{timeout:g} s')
        try:
            res = caller.call(ChangeState, service_name(node, 'change_state'), request,
                              min(left, _CHANGE_WAIT), retry=False)
            ok = bool(res.success)
            break
        except CallError:
            now = _state(caller, node, max(0.5, deadline - time.monotonic()))
            if now != before:  # the transition ran; its answer was lost
                ok = now == TARGETS[transition]
                break
    now = _state(caller, node, max(0.5, deadline - time.monotonic()))
    if ok:
        return True, f'{transition}: done; state: {now}'
    return False, (f'{transition}: refused (not allowed from {before}, or the node failed '
                   f'it); state: {now}')
