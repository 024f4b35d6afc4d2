"""The supervisor node: the rclpy wiring around the pure :class:`Arbiter`.

It passes the learned policy's command through while Z holds, nudges the robot back to safety
while Z fails and L holds, and publishes the stop command otherwise. Every decision is the
arbiter's (:mod:`selfstab_ros.supervisor.arbiter`); setup from parameters and the model is
:mod:`selfstab_ros.supervisor.prepare`, shared with the offline tools; reading the inputs is
:mod:`selfstab_ros.supervisor.inputs` (shared with the offline tools), the output messages
:mod:`selfstab_ros.ros.commands`, parameters :mod:`selfstab_ros.supervisor.params`,
the services and the /diagnostics message :mod:`selfstab_ros.ros.supervisor_services`, the status
it reports :mod:`selfstab_ros.supervisor.status` (pure).
It is a lifecycle node (configure loads the model, activate starts supervising) that by default
configures and activates itself (``autostart``). It says what it runs on ``~/config``
(:mod:`selfstab_ros.supervisor.config`, latched): on configure, activation, every accepted
parameter change, learning switched and the model saved. The ``cmd`` publisher is a plain
publisher, so the stop command goes out in every lifecycle state. No request from the graph (a
service call, a parameter request of any type, a lifecycle transition that is not valid now)
gets an exception out of spin: each gets an answer, failure with a reason where it must. With
``fast_path: auto`` (the default) the fixed-layout inputs are subscribed raw and decoded from
their CDR bytes, and the cmd goes out pre-serialized (``adapters.fast_path_support``); what the
node decides and publishes is the same as on the message path. See docs/supervisor.md,
docs/arbiter.md and docs/fleet.md.
"""
from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.ros import params as ros_params
from selfstab_ros.ros import supervisor_services as services
from selfstab_ros.ros.commands import (
    CommandEncoder,
    command_lookup,
    command_message_class,
    state_message_class,
)
from selfstab_ros.ros.executors import Executable, make_executor, run_node, spin
from selfstab_ros.ros.params import qos_profile
from selfstab_ros.supervisor import config as supervisor_config
from selfstab_ros.supervisor import params as supervisor_params
from selfstab_ros.supervisor import prepare, status
from selfstab_ros.supervisor.adapters import fast_path_support
from selfstab_ros.supervisor.arbiter import Arbiter, Command, Kind
from selfstab_ros.supervisor.inputs import InputReader
from selfstab_ros.supervisor.params import SupervisorParams
from selfstab_ros.supervisor.prepare import Supervision, resolve_model_path

#: the ``~/config`` publisher's QoS: reliable, transient local (latched), the last document
CONFIG_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)

__all__ = ['ModelLoader', 'SupervisorNode', 'load_model', 'main', 'resolve_model_path']

#: ``loader(path, private=...)`` returns the model at ``path``; ``private``: the node will
#: learn into it, so it must be the node's own (a fleet shares one read-only model otherwise).
ModelLoader = Callable[..., SafetyModel]


def load_model(path: str, *, private: bool = True) -> SafetyModel:
    """Load the model file (each call its own copy): a single supervisor's loader."""
    return SafetyModel.load(path)


class SupervisorReadings:
    """What a supervisor reports, read from its arbiter: status and counters (read-only)."""

    arbiter: Arbiter
    active: bool

    def status(self) -> tuple[Any, str]:
        """Return the diagnostic level and message describing the current situation."""
        level, message = status.status(self.arbiter, self.active)
        return services.LEVELS[level], message

    # Old attribute names the tests and tools read: the arbiter's counters.
    rejected = property(lambda self: self.arbiter.rejected, doc='Inputs rejected so far.')
    nudges = property(lambda self: self.arbiter.nudges, doc='Stabilizing nudges so far.')
    recoveries = property(lambda self: self.arbiter.recoveries, doc='Recovery events by kind.')
    learned = property(lambda self: self.arbiter.learned, doc='Transitions learned so far.')
    decision = property(lambda self: self.arbiter.decision,
                        doc="The stabilizer's decision behind the output (None: bad input).")
    output = property(lambda self: status.output_name(self.arbiter),
                      doc='What the last command published (nominal, nudge, hold, stop).')


class SupervisorNode(SupervisorReadings, LifecycleNode):
    """Runtime safety supervision by self-stabilization (see the module docstring)."""

    def __init__(self, node_name: str = 'supervisor', *, models: ModelLoader | None = None,
                 timers: Any = None, **kwargs: Any) -> None:
        """Declare parameters, create topics, services and timers; block on nothing.

        ``models`` loads the model on configure (default: :func:`load_model`); a fleet passes
        one that shares a read-only model among its robots, and ``timers`` (its
        ``SharedTimers``) that runs the watchdog and diagnostics on one timer per period.
        """
        super().__init__(node_name, **kwargs)
        self._load_model, self._model_private = models or load_model, True
        self.params: SupervisorParams = supervisor_params.from_declared(
            ros_params.declare_all(self, supervisor_params.PARAMETERS))
        self._lookup = command_lookup(self)
        p = self.params
        self.supervision: Supervision | None = None
        self.inputs: InputReader | None = None  # how inputs are read (None: unconfigured)
        self._model_identity: dict[str, Any] | None = None
        self._config_seq = 0
        self.arbiter = Arbiter(prepare.arbiter_config(p))
        self.arbiter.set_enabled(p.enabled)
        self.arbiter.set_learning(p.learning)
        self._lifecycle = 'unconfigured'
        self._event_seq = self.errors = 0
        self.encoder = self._make_encoder(tuple(p.actions))
        #: whether the state, the nominal and the cmd take the fast path (raw CDR bytes)
        self.fast_path: tuple[bool, bool, bool] = (
            fast_path_support(p.state_type, p.nominal_type, p.cmd_type)
            if p.fast_path == 'auto' else (False, False, False))
        raw_state, raw_nominal, self._raw_cmd = self.fast_path
        self._sent: tuple[Any, Any, Any] = (None, None, None)  # command, encoder, its bytes
        self._cmd_pub = self.create_publisher(command_message_class(p.cmd_type), 'cmd',
                                              qos_profile(p.qos['cmd']))
        self._publish_bytes = self._cmd_pub.publish  # takes a message or its CDR bytes
        self._events_pub = self.create_publisher(String, 'supervisor_events',
                                                 qos_profile(p.qos['events']))
        self._config_pub = self.create_publisher(String, supervisor_config.TOPIC, CONFIG_QOS)
        # Nominal first: when both are ready in one wait, the executor takes them in creation
        # order, so a state is paired with the nominal that was sent with it.
        self.create_subscription(
            command_message_class(p.nominal_type), 'nominal_cmd',
            self._on_nominal_raw if raw_nominal else self._on_nominal,
            qos_profile(p.qos['nominal']), raw=raw_nominal)
        self.create_subscription(
            state_message_class(p.state_type), 'state',
            self._on_state_raw if raw_state else self._on_state,
            qos_profile(p.qos['state']), raw=raw_state)
        services.create(self)  # ~/save_model, ~/enable, ~/learn
        make_timer = self.create_timer if timers is None else timers.for_robot(self)
        self._timer = make_timer(1.0 / p.rate_hz, self._on_timer)
        # its own /diagnostics publisher and timer, or a status in its fleet's batched array
        self._diag_pub, self._diag_timer = services.diagnostics_output(self, timers, make_timer)
        self.add_on_set_parameters_callback(ros_params.validator(
            supervisor_params.SPECS, extra=supervisor_params.extra_checks))
        self.add_post_set_parameters_callback(self._after_set_parameters)
        services.guard_services(self)
        self._autostart_timer = (self.create_timer(0.001, self._autostart) if p.autostart
                                 else None)

    # --- configuration ---------------------------------------------------------------------

    @property
    def model(self) -> SafetyModel | None:
        """The prepared model (None until configured)."""
        return self.supervision.model if self.supervision is not None else None

    @property
    def stabilizer(self) -> Any:
        """The arbiter's stabilizer (None until configured)."""
        return self.arbiter.stabilizer

    def _make_encoder(self, actions: tuple[str, ...]) -> CommandEncoder:
        values = supervisor_params.resolve_commands(self._lookup, actions, self.params.cmd_type)
        return CommandEncoder(self.params.cmd_type, actions, values, self.params.cmd_frame_id)

    def _configure(self, *, keep_inputs: bool = False) -> str:
        """Load the model and build the supervision; return '' or why not."""
        p = self.params
        if not p.model_path:
            return 'model_path is empty: nothing to supervise with'
        path = resolve_model_path(p.model_path)
        try:
            model = self._load_model(path, private=p.learning)
        except SelfStabError as exc:
            return f'cannot load the model: {exc}'
        try:
            supervision = prepare.build(p, model, self._lookup)
            encoder = CommandEncoder(p.cmd_type, supervision.actions, supervision.commands,
                                     p.cmd_frame_id)
            stabilizer = supervision.new_stabilizer()
        except SelfStabError as exc:
            return f'configuration does not fit the model {p.model_path}: {exc}'
        self.supervision = supervision
        self.inputs = supervision.input_reader()
        self._model_identity = supervisor_config.model_identity(path, model)
        self._model_private = p.learning or self._load_model is load_model
        self.encoder = encoder
        self.arbiter.set_config(supervision.arbiter_config())
        self.arbiter.set_stabilizer(stabilizer)
        if not keep_inputs:
            self.arbiter.reset_inputs()
        return ''

    # --- lifecycle -------------------------------------------------------------------------

    def _autostart(self) -> None:
        if self._autostart_timer is not None:
            self._autostart_timer.cancel()
            self.destroy_timer(self._autostart_timer)
            self._autostart_timer = None
        self.trigger_configure()
        if self._lifecycle == 'inactive':
            self.trigger_activate()

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Load the model; refuse (stay unconfigured, keep publishing stop) when it fails."""
        try:
            reason = self._configure()
        except Exception as exc:  # noqa: BLE001 -- refuse with a reason rather than error out
            reason = f'unexpected error: {exc!r}'
        if reason:
            self.arbiter.set_active(False, f'unconfigured: {reason}')
            self.get_logger().error(f'refusing to configure: {reason}; publishing the stop '
                                    'command until a model loads')
            return TransitionCallbackReturn.FAILURE
        self._lifecycle = 'inactive'
        self.arbiter.set_active(False, 'inactive: configured, not supervising')
        model = self.model
        if model is not None:
            self.get_logger().info(
                f'loaded {self.params.model_path}: actions {list(model.actions)}, '
                f'|Psi| {len(model.visited)}, {int(model.omega.transitions.sum())} '
                f'transitions in Omega')
        self.publish_config('configured')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start supervising."""
        self._lifecycle = 'active'
        self.arbiter.set_active(True, 'active')
        self.get_logger().info(f'supervising (trigger {self.params.trigger})')
        self.publish_config('activated')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop supervising: publish the stop command until activated again."""
        self._lifecycle = 'inactive'
        self.arbiter.set_active(False, 'inactive: deactivated')
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the model."""
        self._lifecycle = 'unconfigured'
        self.arbiter.set_active(False, 'unconfigured: cleaned up')
        self.arbiter.set_stabilizer(None)
        self.supervision = None
        self.inputs = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop supervising for good."""
        self._lifecycle = 'finalized'
        self.arbiter.set_active(False, 'shut down')
        return TransitionCallbackReturn.SUCCESS

    @property
    def active(self) -> bool:
        """Whether the node is supervising (lifecycle state active)."""
        return self._lifecycle == 'active'

    @property
    def lifecycle(self) -> str:
        """The lifecycle state: unconfigured, inactive, active or finalized."""
        return self._lifecycle

    # --- inputs and output -----------------------------------------------------------------

    def _clock_ns(self) -> int:
        return int(self.get_clock().now().nanoseconds)

    def _on_state(self, msg: Any) -> None:
        now = time.monotonic_ns()
        inputs = self.inputs
        if inputs is None:
            return
        state, error, stamp = inputs.state(msg)
        # the node clock matters only to validate stamps: read it for a stamp only
        self._publish(self.arbiter.on_state(now, state, error=error, stamp_ns=stamp,
                                            clock_ns=self._clock_ns() if stamp else None))

    def _on_state_raw(self, buf: bytes) -> None:
        # The fast path of _on_state: the serialized bytes of an unstamped state.
        now = time.monotonic_ns()
        inputs = self.inputs
        if inputs is None:
            return
        state, error, _ = inputs.state_raw(buf)
        self._publish(self.arbiter.on_state(now, state, error=error))

    def _on_nominal_raw(self, buf: bytes) -> None:
        # The fast path of _on_nominal: the serialized bytes of an unstamped command.
        now = time.monotonic_ns()
        inputs = self.inputs
        if inputs is None:
            return
        action, payload, error, _ = inputs.nominal_raw(buf)
        self._publish(self.arbiter.on_nominal(now, action, error=error, payload=payload))

    def _on_nominal(self, msg: Any) -> None:
        now = time.monotonic_ns()
        inputs = self.inputs
        if inputs is None:
            return
        action, payload, error, stamp = inputs.nominal(msg)
        self._publish(self.arbiter.on_nominal(now, action, error=error, payload=payload,
                                              stamp_ns=stamp,
                                              clock_ns=self._clock_ns() if stamp else None))

    def _on_timer(self) -> None:
        self._publish(self.arbiter.tick(time.monotonic_ns()))

    def _publish(self, command: Command | None) -> None:
        """Publish a command and its events; never raise, never leave the robot uncommanded."""
        if command is None:
            return
        encoder = self.encoder
        if command is self._sent[0] and encoder is self._sent[1]:
            # the arbiter's safe-state shortcut repeats its command: the same bytes again
            self._publish_bytes(self._sent[2])
            return
        try:
            msg = (_serialized if self._raw_cmd else _message)(encoder, command)
        except Exception as exc:  # noqa: BLE001 -- a bug must still end in the stop command
            self.report_error('cmd', exc)
            msg = encoder.stop_bytes if self._raw_cmd else encoder.stop
        else:
            if self._raw_cmd and not command.events and not encoder.stamped:
                self._sent = (command, encoder, msg)
        self.publish_cmd(msg)
        for event in command.events:
            if event.kind == 'stop' and self.active:
                self.get_logger().warning(f'stop: {event.reason}')
            elif event.kind == 'clock_jump':
                self.get_logger().warning(event.reason)
            elif event.kind == 'rejected':
                self.get_logger().warning(event.reason, throttle_duration_sec=1.0)
            self._publish_event(event.to_dict())

    def publish_cmd(self, msg: Any) -> None:
        """Publish one command message or its CDR bytes (stamped output gets the node clock)."""
        if type(msg) is bytes:
            self._publish_bytes(msg)
            return
        if self.encoder.stamped:
            msg.header.stamp = self.get_clock().now().to_msg()
        self._cmd_pub.publish(msg)

    def publish_stop(self) -> None:
        """Publish the stop command (the spin loop's answer to an escaped exception)."""
        self.publish_cmd(self.encoder.stop_bytes if self._raw_cmd else self.encoder.stop)

    def report_error(self, where: str, exc: BaseException) -> None:
        """Log an unexpected exception (throttled) and count it."""
        self.errors += 1
        self.get_logger().error(f'internal error in {where}, answered: {exc!r}',
                                throttle_duration_sec=1.0)

    def _publish_event(self, body: dict[str, Any]) -> None:
        stamp = self.get_clock().now().nanoseconds / 1e9
        msg = String()
        msg.data = json.dumps({'seq': self._event_seq, 'stamp': stamp, **body})
        self._event_seq += 1
        self._events_pub.publish(msg)

    def publish_config(self, why: str, **learning: Any) -> None:
        """Publish what the node runs on ``~/config`` (latched; docs/interfaces.md).

        ``why``: what changed (``configured``, ``activated``, ``parameters``, ``saved``);
        ``learning``: extra fields of the document's ``learning`` part (e.g. ``saved``).
        """
        try:
            self._config_pub.publish(services.config_message(self, why, self._config_seq,
                                                             learning))
            self._config_seq += 1
        except Exception as exc:  # noqa: BLE001 -- saying what runs must not stop it running
            self.report_error('config', exc)

    def _on_diagnostics(self) -> None:
        try:
            self._diag_pub.publish(services.diagnostics(self))
        except Exception as exc:  # noqa: BLE001 -- diagnostics must not take the node down
            self.report_error('diagnostics', exc)

    # --- services and parameters -----------------------------------------------------------

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        services.apply_parameters(self, params)

def _message(encoder: CommandEncoder, command: Command) -> Any:
    """Return the message of a command (the nominal passed through, an action, hold, stop)."""
    kind = command.kind
    if kind is Kind.NOMINAL and command.payload is not None:
        payload = command.payload
        return encoder.action(payload) if isinstance(payload, int) else encoder.raw(payload)
    if kind is Kind.ACTION and command.action is not None:
        return encoder.action(command.action)
    if kind is Kind.HOLD:
        return encoder.hold
    return encoder.stop


def _serialized(encoder: CommandEncoder, command: Command) -> bytes:
    """Return the CDR bytes of a command: what :func:`_message` gives, serialized."""
    kind = command.kind
    if kind is Kind.NOMINAL and command.payload is not None:
        payload = command.payload
        return (encoder.action_bytes(payload) if isinstance(payload, int)
                else encoder.raw_bytes(payload))
    if kind is Kind.ACTION and command.action is not None:
        return encoder.action_bytes(command.action)
    if kind is Kind.HOLD:
        return encoder.hold_bytes
    return encoder.stop_bytes


def main(args: list[str] | None = None) -> None:
    """Run the supervisor until shutdown (``ros2 run selfstab_ros supervisor``).

    ``--help`` prints the parameters and exits 0 before rclpy starts; exits 0 on Ctrl-C or an
    external shutdown, 2 with one line on stderr on a bad ``-p`` rule, params file or
    configuration (:func:`selfstab_ros.ros.executors.run_node`); spun on the executor its
    ``executor`` parameter names.
    """
    executable = Executable(
        'supervisor',
        "The safety supervisor of a learned policy: it passes the policy's command "
        '(nominal_cmd) through to cmd while the state is safe (Z), nudges the robot back '
        'while it is unsafe but legitimate (L), and publishes the stop command otherwise. '
        'A lifecycle node that configures and activates itself (autostart). '
        'See docs/supervisor.md.',
        supervisor_params.PARAMETERS,
        patterns=(('commands.*.linear.*', 'double'), ('commands.*.angular.*', 'double'),
                  ('commands.*', 'integer')))

    def spin_on_its_executor(node: SupervisorNode) -> None:
        executor = make_executor(node.params.executor)
        executor.add_node(node)
        spin(executor, node.context, node)

    run_node('supervisor', SupervisorNode, args, spin_on_its_executor, executable)


if __name__ == '__main__':
    main()
