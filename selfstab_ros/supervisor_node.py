"""The supervisor node: nominal command while Z holds, stabilizing nudges while only L holds.

It passes the learned policy's command through while Z holds, nudges the robot back to safety
while Z fails and L holds, and publishes the stop command otherwise. A thin rclpy shell: every
decision comes from :class:`selfstab_ros.core.Stabilizer`; message conversion lives in
:mod:`selfstab_ros.adapters`, parameters in :mod:`selfstab_ros.supervisor_params`.
It is a lifecycle node (configure loads the model, activate starts supervising) that by default
configures and activates itself (``autostart``). The ``cmd`` publisher is a plain publisher, not
a lifecycle one, so the stop command goes out in every lifecycle state: a supervisor that is not
supervising (no model, a corrupt model, inactive) keeps the robot stopped and says why on
``/diagnostics``. See docs/supervisor.md.
"""
from __future__ import annotations

import json
import os
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.parameter import Parameter
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from selfstab_ros import supervisor_params
from selfstab_ros.adapters import (
    AdapterError,
    CommandEncoder,
    IndexNominalAdapter,
    Quantizer,
    TwistNominalAdapter,
    command_message_class,
    make_state_adapter,
    stamp_ns,
    state_message_class,
)
from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box
from selfstab_ros.core.stabilizer import (
    Decision,
    Mode,
    RecoveryEvent,
    Stabilizer,
    StabilizerConfig,
)
from selfstab_ros.node_main import run_node
from selfstab_ros.supervisor_params import SupervisorParams

_TIMER, _STATE, _PAIRED = 0, 1, 2
_TRIGGERS = {'timer': _TIMER, 'state': _STATE, 'paired': _PAIRED}
_STABILIZER_PARAMS = ('strategy', 'nudge_period', 'exit_hysteresis', 'max_nudges', 'block_after',
                      'target_tolerance')


def qos_profile(q: supervisor_params.QosParams) -> QoSProfile:
    """Return the QoS profile of one topic's parameters."""
    reliability = (ReliabilityPolicy.RELIABLE if q.reliability == 'reliable'
                   else ReliabilityPolicy.BEST_EFFORT)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=q.depth, reliability=reliability)


def resolve_model_path(path: str) -> str:
    """Return the model file to load for ``path``.

    A relative path missing from the working directory is looked up in the installed package
    share (``share/selfstab_ros/...``) when ament_index is available.
    """
    if os.path.isabs(path) or os.path.exists(path):
        return path
    try:
        from ament_index_python.packages import get_package_share_directory
        share = get_package_share_directory('selfstab_ros')
    except Exception:  # noqa: BLE001 -- not installed with ament: keep the path as given
        return path
    candidate = os.path.join(share, path)
    return candidate if os.path.exists(candidate) else path


class SupervisorNode(LifecycleNode):
    """Runtime safety supervision by self-stabilization (see the module docstring)."""

    def __init__(self, node_name: str = 'supervisor', **kwargs: Any) -> None:
        """Declare parameters, create topics, services and timers; block on nothing."""
        super().__init__(node_name, **kwargs)
        self.params: SupervisorParams = supervisor_params.declare(self)
        p = self.params
        self._trigger = _TRIGGERS[p.trigger]
        self._cache_params()
        self.model: SafetyModel | None = None
        self.stabilizer: Stabilizer | None = None
        self._state_adapter: Any = None
        self._nominal_adapter: Any = None
        self._lifecycle = 'unconfigured'
        self._status = 'unconfigured: not configured yet'
        self._reset_inputs()
        # Counters and the latest decision, for /diagnostics.
        self.rejected = 0
        self.last_rejection = ''
        self.nudges = 0
        self.recoveries = {'started': 0, 'ended': 0, 'aborted': 0}
        self.last_recovery_time: int | None = None
        self.learned = 0
        self._retargets_before = 0
        self.stop_reason = ''
        self._stop_kind = ''
        self.decision: Decision | None = None
        self._dirty_model = False
        self._rebuild_pending = False
        self._event_seq = 0
        self._stamped_out = p.cmd_type == 'twist_stamped'
        self._twist_passthrough = p.nominal_type != 'int32' and p.cmd_type != 'int32'
        self.output = 'stop'
        self.encoder = self._make_encoder(p.actions)
        self._nominal_msg = self.encoder.stop
        self._last_msg = self.encoder.stop
        self._last_mode = Mode.STOP
        self._cmd_pub = self.create_publisher(command_message_class(p.cmd_type), 'cmd',
                                              qos_profile(p.qos['cmd']))
        self._events_pub = self.create_publisher(String, 'supervisor_events',
                                                 qos_profile(p.qos['events']))
        self._diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics',
                                               qos_profile(p.qos['diagnostics']))
        self._state_stamped = p.state_type in ('odometry', 'pose_stamped')
        self._nominal_stamped = p.nominal_type == 'twist_stamped'
        # Nominal first: when both are ready in one wait, the executor takes them in creation
        # order, so a state is paired with the nominal that was sent with it.
        self.create_subscription(command_message_class(p.nominal_type), 'nominal_cmd',
                                 self._on_nominal, qos_profile(p.qos['nominal']))
        self.create_subscription(state_message_class(p.state_type), 'state', self._on_state,
                                 qos_profile(p.qos['state']))
        self.create_service(Trigger, '~/save_model', self._on_save_model)
        self.create_service(SetBool, '~/enable', self._on_enable)
        self.create_service(SetBool, '~/learn', self._on_learn)
        self._timer = self.create_timer(1.0 / p.rate_hz, self._on_timer)
        self._diag_timer = self.create_timer(p.diagnostics_period, self._on_diagnostics)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._autostart_timer = (self.create_timer(0.001, self._autostart) if p.autostart
                                 else None)

    # --- configuration ---------------------------------------------------------------------

    def _cache_params(self) -> None:
        """Copy what the hot path reads into attributes (no parameter lookups per message)."""
        p = self.params
        self._state_timeout_ns = int(p.state_timeout * 1e9)
        self._nominal_timeout_ns = int(p.nominal_timeout * 1e9)
        self._enabled = p.enabled
        self._learning = p.learning
        self._nominal_between = p.between_nudges == 'nominal'
        self._state_frame = p.state_frame_id
        self._nominal_frame = p.nominal_frame_id

    def _reset_inputs(self) -> None:
        self._state: Any = None
        self._state_ns: int | None = None
        self._state_new = False
        self._state_stamp = -1
        self._state_bad = ''
        self._nominal_action: int | None = None
        self._nominal_ns: int | None = None
        self._nominal_new = False
        self._nominal_stamp = -1
        self._nominal_bad = ''
        self._prev_state: Any = None
        self._last_action: int | None = None

    def _declare_commands(self, actions: tuple[str, ...]) -> dict[str, Any]:
        p = self.params
        values = supervisor_params.declare_commands(self, actions, p.cmd_type)
        if p.nominal_type != 'int32' and p.cmd_type == 'int32':
            twists = supervisor_params.declare_commands(self, actions, 'twist')
            self._action_twists = [twists[a] for a in actions]
        else:
            self._action_twists = [values[a] for a in actions] if p.cmd_type != 'int32' else []
        return values

    def _make_encoder(self, actions: tuple[str, ...]) -> CommandEncoder:
        values = self._declare_commands(actions)
        return CommandEncoder(self.params.cmd_type, actions, values, self.params.cmd_frame_id)

    def _make_stabilizer(self) -> Stabilizer:
        if self.model is None:  # callers check
            raise RuntimeError('self.model is unset: callers check')
        p = self.params
        return Stabilizer(self.model, StabilizerConfig(
            p.strategy, p.nudge_period, p.exit_hysteresis, p.max_nudges, p.block_after,
            target_tolerance=p.target_tolerance))

    def _configure(self) -> str:
        """Load the model and build adapters and the stabilizer; return '' or why not."""
        p = self.params
        if not p.model_path:
            return 'model_path is empty: nothing to supervise with'
        try:
            model = SafetyModel.load(resolve_model_path(p.model_path))
        except SelfStabError as exc:
            return f'cannot load the model: {exc}'
        try:
            actions = tuple(model.actions)
            if p.actions and tuple(p.actions) != actions:
                return (f"parameter actions {list(p.actions)} differ from the model's "
                        f'{list(actions)}')
            if p.safe_low or p.safe_high:
                if len(p.safe_low) != model.dim or len(p.safe_high) != model.dim:
                    return (f'safe_low and safe_high need {model.dim} values each, got '
                            f'{len(p.safe_low)} and {len(p.safe_high)}')
                model = model.with_regions(safe=Box.from_bounds(p.safe_low, p.safe_high))
            quantizer = Quantizer.build(p.state_cell_size, p.state_origin, model.dim)
            state_adapter = make_state_adapter(p.state_type, model.dim, p.state_fields,
                                               quantizer)
            encoder = self._make_encoder(actions)
            if p.nominal_type == 'int32':
                nominal: Any = IndexNominalAdapter(len(actions))
            else:
                import numpy as np
                nominal = TwistNominalAdapter(np.array(self._action_twists), p.twist_tolerance,
                                              stamped=p.nominal_type == 'twist_stamped')
            self.model = model
            stabilizer = self._make_stabilizer()
        except SelfStabError as exc:
            self.model = None
            return f'configuration does not fit the model {p.model_path}: {exc}'
        self.stabilizer = stabilizer
        self.encoder = encoder
        self._state_adapter = state_adapter
        self._nominal_adapter = nominal
        self._reset_inputs()
        self._nominal_msg = encoder.stop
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
            self._status = f'unconfigured: {reason}'
            self.get_logger().error(f'refusing to configure: {reason}; publishing the stop '
                                    'command until a model loads')
            self._stop_kind = ''  # the next stop command reports the new reason
            return TransitionCallbackReturn.FAILURE
        self._lifecycle = 'inactive'
        self._status = 'inactive: configured, not supervising'
        if self.model is None:  # configure loads it first
            raise RuntimeError('self.model is unset: configure loads it first')
        self.get_logger().info(
            f'loaded {self.params.model_path}: actions {list(self.model.actions)}, '
            f'|Psi| {len(self.model.visited)}, {int(self.model.omega.transitions.sum())} '
            f'transitions in Omega')
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Start supervising."""
        self._lifecycle = 'active'
        self._status = 'active'
        self._reset_inputs()
        if self.stabilizer is not None:
            self.stabilizer.reset()
        self.get_logger().info(f'supervising (trigger {self.params.trigger})')
        return super().on_activate(state)

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop supervising: publish the stop command until activated again."""
        self._lifecycle = 'inactive'
        self._status = 'inactive: deactivated'
        return super().on_deactivate(state)

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Drop the model."""
        self._lifecycle = 'unconfigured'
        self._status = 'unconfigured: cleaned up'
        self.model = self.stabilizer = None
        self._state_adapter = self._nominal_adapter = None
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Stop supervising for good."""
        self._lifecycle = 'finalized'
        self._status = 'shut down'
        return TransitionCallbackReturn.SUCCESS

    @property
    def active(self) -> bool:
        """Whether the node is supervising (lifecycle state active)."""
        return self._lifecycle == 'active'

    # --- inputs ----------------------------------------------------------------------------

    def _on_state(self, msg: Any) -> None:
        now = time.monotonic_ns()
        adapter = self._state_adapter
        if adapter is None:
            return
        try:
            if self._state_stamped:
                self._check_header(msg, self._state_frame, self._state_stamp, 'state')
                self._state_stamp = stamp_ns(msg)  # type: ignore[assignment]
            state = adapter.convert(msg)
        except (AdapterError, AttributeError, TypeError, ValueError) as exc:
            self._state_bad = f'state rejected: {exc}'
            self._reject(self._state_bad, now)
            return
        self._state = state
        self._state_ns = now
        self._state_new = True
        self._state_bad = ''
        if self._trigger == _STATE or (self._trigger == _PAIRED and self._nominal_new):
            self._control(now)

    def _on_nominal(self, msg: Any) -> None:
        now = time.monotonic_ns()
        adapter = self._nominal_adapter
        if adapter is None:
            return
        try:
            if self._nominal_stamped:
                self._check_header(msg, self._nominal_frame, self._nominal_stamp, 'nominal')
                self._nominal_stamp = stamp_ns(msg)  # type: ignore[assignment]
            action = adapter.convert(msg)
        except (AdapterError, AttributeError, TypeError, ValueError) as exc:
            self._nominal_bad = f'nominal rejected: {exc}'
            self._reject(self._nominal_bad, now)
            return
        self._nominal_action = action
        self._nominal_msg = (self.encoder.raw(adapter.last_vector) if self._twist_passthrough
                             else self.encoder.action(action))
        self._nominal_ns = now
        self._nominal_new = True
        self._nominal_bad = ''
        if self._trigger == _PAIRED and self._state_new:
            self._control(now)

    @staticmethod
    def _check_header(msg: Any, frame: str, last_stamp: int, what: str) -> None:
        if frame and msg.header.frame_id != frame:
            raise AdapterError(f'{what} frame_id {msg.header.frame_id!r}, expected {frame!r}')
        stamp = stamp_ns(msg)
        if stamp is not None and stamp < last_stamp:
            raise AdapterError(f'{what} out of order: stamp {stamp / 1e9:.9f} s is older than '
                               f'the last accepted {last_stamp / 1e9:.9f} s')

    def _reject(self, reason: str, now: int) -> None:
        self.rejected += 1
        self.last_rejection = reason
        self._publish_event('rejected', reason=reason)
        self.get_logger().warning(reason, throttle_duration_sec=1.0)
        if self._trigger != _TIMER:
            # The stop command answers the broken pair: neither half may pair with later input.
            self._state_new = False
            self._nominal_new = False
            self._control(now)

    # --- control ---------------------------------------------------------------------------

    def _on_timer(self) -> None:
        now = time.monotonic_ns()
        if self._trigger == _TIMER:
            self._control(now)
            return
        # Watchdog of the event-driven triggers: silence or bad input still yields stop. A
        # state still waiting for its first nominal gets nominal_timeout to be paired: a stop
        # at once would answer it in a lock-step simulation before the policy could.
        no_nominal = self._nominal_ns is None and (
            self._state_ns is None or now - self._state_ns > self._nominal_timeout_ns)
        if (not self.active or self._state_bad or self._nominal_bad or self._state_ns is None
                or now - self._state_ns > self._state_timeout_ns or no_nominal
                or (self._nominal_ns is not None
                    and now - self._nominal_ns > self._nominal_timeout_ns)):
            self._control(now)

    def _control(self, now: int) -> None:
        """Decide and publish one command; never raise, never leave the robot uncommanded."""
        try:
            msg = self._decide(now)
        except Exception as exc:  # noqa: BLE001 -- a bug must still end in the stop command
            self.get_logger().error(f'internal error, stopping: {exc!r}',
                                    throttle_duration_sec=1.0)
            msg = self._stop('error', f'internal error: {exc!r}')
        self._last_msg = msg
        if self._stamped_out:
            msg.header.stamp = self.get_clock().now().to_msg()
        self._cmd_pub.publish(msg)

    def _stop(self, kind: str, reason: str, *, input_problem: bool = True) -> Any:
        if kind != self._stop_kind:
            self._stop_kind = kind
            self._publish_event('stop', reason=reason)
            if self.active:
                self.get_logger().warning(f'stop: {reason}')
        self.stop_reason = reason
        self.output = 'stop'
        self._last_mode = Mode.STOP
        if input_problem:
            self._prev_state = None
            self._last_action = None
        else:
            self._last_action = self.encoder.stop_action
        return self.encoder.stop

    def _decide(self, now: int) -> Any:
        if not self.active:
            return self._stop('inactive', self._status)
        if self._state_bad:
            return self._stop('bad state', self._state_bad)
        if self._nominal_bad:
            return self._stop('bad nominal', self._nominal_bad)
        if self._state_ns is None:
            return self._stop('no state', 'no state received yet')
        if now - self._state_ns > self._state_timeout_ns:
            return self._stop('stale state', f'stale state: none for '
                              f'{(now - self._state_ns) / 1e9:.3f} s')
        if self._nominal_ns is None:
            return self._stop('no nominal', 'no nominal command received yet')
        if now - self._nominal_ns > self._nominal_timeout_ns:
            return self._stop('stale nominal', f'stale nominal command: none for '
                              f'{(now - self._nominal_ns) / 1e9:.3f} s')
        if not self._state_new:
            # Timer ticks between states repeat the current decision; the stabilizer advances
            # one control step per fresh state.
            if self._last_mode is Mode.SAFE or (self._last_mode is Mode.HOLD
                                                and self._nominal_between):
                return self._nominal_msg
            return self._last_msg
        # This step consumes the fresh state (and, for the paired trigger, its nominal); a
        # watchdog stop before this point leaves a pending pair intact.
        self._state_new = False
        self._nominal_new = False
        state = self._state
        if self._learning and self._prev_state is not None and self._last_action is not None:
            self._learn(self._prev_state, self._last_action, state)
        self._prev_state = state
        if not self._enabled:
            self._clear_stop()
            self.output = 'nominal'
            self._last_mode = Mode.SAFE
            self._last_action = self._nominal_action
            return self._nominal_msg
        if self.stabilizer is None:  # active implies configured
            raise RuntimeError('self.stabilizer is unset: active implies configured')
        decision = self.stabilizer.step(state)
        self.decision = decision
        for event in decision.events:
            self._on_recovery_event(decision, event)
        mode = decision.mode
        if mode is Mode.STOP:
            return self._stop('illegitimate' if not decision.legitimate else 'no recovery',
                              decision.reason, input_problem=False)
        self._clear_stop()
        self._last_mode = mode
        if mode is Mode.SAFE:
            self.output = 'nominal'
            self._last_action = self._nominal_action
            if self._rebuild_pending:
                self._rebuild()
            return self._nominal_msg
        if mode is Mode.NUDGE:
            self.output = 'nudge'
            self.nudges += 1
            self._last_action = decision.action
            return self.encoder.action(decision.action)  # type: ignore[arg-type]
        if self._nominal_between:
            self.output = 'nominal (between nudges)'
            self._last_action = self._nominal_action
            return self._nominal_msg
        self.output = 'hold'
        self._last_action = self.encoder.hold_action
        return self.encoder.hold

    def _clear_stop(self) -> None:
        if self._stop_kind:
            self._stop_kind = ''
            self.stop_reason = ''

    def _learn(self, state: Any, action: int, next_state: Any) -> None:
        if self.model is None:  # learning needs a configured model
            raise RuntimeError('self.model is unset: learning needs a configured model')
        try:
            self.model.observe(state, action, next_state)
        except SelfStabError as exc:
            self.get_logger().warning(f'not learned: {exc}', throttle_duration_sec=1.0)
            return
        self.learned += 1
        self._dirty_model = True

    def _rebuild(self) -> None:
        """Rebuild the stabilizer between recoveries (new parameters, or learned targets)."""
        if self.model is None or (self.stabilizer is not None and self.stabilizer.recovering):
            return
        try:
            old = self.stabilizer
            self.stabilizer = self._make_stabilizer()
            self._retargets_before += getattr(old, 'retargets', 0)
        except SelfStabError as exc:
            self.get_logger().error(f'cannot apply the stabilizer parameters: {exc}')
        self._rebuild_pending = False
        self._dirty_model = False

    def _on_recovery_event(self, decision: Decision, event: RecoveryEvent) -> None:
        self.recoveries[event.kind] = self.recoveries.get(event.kind, 0) + 1
        if event.kind == 'ended':
            self.last_recovery_time = event.steps
        self._publish_event(event.kind, extent=event.extent, steps=event.steps,
                            nudges=event.nudges, reason=event.reason,
                            target=list(decision.target) if decision.target else None)

    def _publish_event(self, kind: str, *, extent: float | None = None, steps: int | None = None,
                       nudges: int | None = None, reason: str = '',
                       target: list[float] | None = None) -> None:
        stamp = self.get_clock().now().nanoseconds / 1e9
        msg = String()
        msg.data = json.dumps({'seq': self._event_seq, 'stamp': stamp, 'kind': kind,
                               'extent': extent, 'steps': steps, 'nudges': nudges,
                               'reason': reason, 'target': target})
        self._event_seq += 1
        self._events_pub.publish(msg)

    # --- status ----------------------------------------------------------------------------

    def status(self) -> tuple[int, str]:
        """Return the diagnostic level and message describing the current situation."""
        if not self.active:
            return DiagnosticStatus.ERROR, self._status
        if self._stop_kind:
            return DiagnosticStatus.ERROR, f'stopping: {self.stop_reason}'
        if not self._enabled:
            return DiagnosticStatus.WARN, 'disabled: passing the nominal command through'
        if self.stabilizer is not None and self.stabilizer.recovering:
            return DiagnosticStatus.WARN, 'recovering: stabilizing nudges'
        return DiagnosticStatus.OK, 'safe: nominal command passed through'

    def _on_diagnostics(self) -> None:
        try:
            if self._dirty_model or self._rebuild_pending:
                self._rebuild()
            self._diag_pub.publish(self._diagnostics())
        except Exception as exc:  # noqa: BLE001 -- diagnostics must not take the node down
            self.get_logger().error(f'diagnostics failed: {exc!r}', throttle_duration_sec=5.0)

    def _diagnostics(self) -> DiagnosticArray:
        level, message = self.status()
        d = self.decision
        sigma = ''
        if d is not None and d.sigma is not None and self.model is not None:
            sigma = self.model.changes.labels[d.sigma]
        values = {
            'lifecycle': self._lifecycle, 'trigger': self.params.trigger,
            'enabled': self._enabled, 'learning': self._learning,
            'output': self.output,
            'mode': d.mode.value if d is not None else '',
            'd_Z': f'{d.distance_to_safety:.6g}' if d is not None else '',
            'target': json.dumps(list(d.target)) if d is not None and d.target else '',
            'sigma': sigma,
            'P(sigma|a)': f'{d.probability:.4f}' if d is not None and d.sigma is not None else '',
            'confidence': f'{d.confidence:.4f}' if d is not None and d.sigma is not None else '',
            'nudges': self.nudges,
            'recoveries started': self.recoveries['started'],
            'recoveries ended': self.recoveries['ended'],
            'recoveries aborted': self.recoveries['aborted'],
            'retargets': self._retargets_before + getattr(self.stabilizer, 'retargets', 0),
            'last recovery time': '' if self.last_recovery_time is None
            else self.last_recovery_time,
            'rejected inputs': self.rejected, 'last rejection': self.last_rejection,
            'stop reason': self.stop_reason, 'learned transitions': self.learned,
            'visited states': len(self.model.visited) if self.model is not None else 0,
            'model': self.params.model_path,
        }
        status = DiagnosticStatus(level=level, name=f'{self.get_fully_qualified_name()}: '
                                  'self-stabilization', message=message,
                                  hardware_id=self.get_fully_qualified_name())
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        return array

    # --- services and parameters -----------------------------------------------------------

    def _on_save_model(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        path = self.params.save_path or self.params.model_path
        if self.model is None or not path:
            response.success = False
            response.message = 'no model loaded' if self.model is None else 'no save_path'
            return response
        try:
            written = self.model.save(path)
        except OSError as exc:
            response.success, response.message = False, f'cannot write {path}: {exc}'
            return response
        response.success = True
        response.message = (f'saved {written}: |Psi| {len(self.model.visited)}, '
                            f'{int(self.model.omega.transitions.sum())} transitions')
        return response

    def _set_bool(self, name: str, value: bool, response: Any) -> Any:
        result = self.set_parameters([Parameter(name, value=bool(value))])[0]
        response.success = result.successful
        response.message = f'{name} = {bool(value)}' if result.successful else result.reason
        return response

    def _on_enable(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        return self._set_bool('enabled', request.data, response)

    def _on_learn(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        return self._set_bool('learning', request.data, response)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        reason = supervisor_params.check_all((p.name, p.value) for p in params)
        return SetParametersResult(successful=not reason, reason=reason)

    def _after_set_parameters(self, params: list[Parameter]) -> None:
        changes = {p.name: p.value for p in params if p.name in supervisor_params.SPECS}
        if not changes:
            return
        was_enabled = self._enabled
        self.params = self.params.replace(changes)
        self._cache_params()
        if 'rate_hz' in changes:
            self._timer.timer_period_ns = int(1e9 / self.params.rate_hz)
        if 'diagnostics_period' in changes:
            self._diag_timer.timer_period_ns = int(1e9 * self.params.diagnostics_period)
        if any(name in changes for name in _STABILIZER_PARAMS):
            self._rebuild_pending = True
            self._rebuild()
        if self._enabled and not was_enabled and self.stabilizer is not None:
            self.stabilizer.reset()
        if 'learning' in changes:
            self._prev_state = None
            self._last_action = None


def make_executor(kind: str, context: Any = None) -> Any:
    """Return the executor named by the ``executor`` parameter."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin(executor: Any, context: Any) -> None:
    """Spin until the context shuts down (SIGINT/SIGTERM, or rclpy.shutdown).

    ``spin_once`` in a loop: in this rclpy, ``EventsExecutor.spin()`` neither fires timers
    nor returns on SIGINT, while ``spin_once`` does both.
    """
    while context.ok():
        executor.spin_once(timeout_sec=0.1)


def main(args: list[str] | None = None) -> None:
    """Run the supervisor until shutdown (``ros2 run selfstab_ros supervisor``)."""

    def spin_on_its_executor(node: SupervisorNode) -> None:
        executor = make_executor(node.params.executor)
        executor.add_node(node)
        spin(executor, node.context)

    run_node('supervisor', SupervisorNode, args, spin_on_its_executor)


if __name__ == '__main__':
    main()
