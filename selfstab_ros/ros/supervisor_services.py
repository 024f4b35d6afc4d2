"""The supervisor's services, its /diagnostics message, and the guard that answers every request.

``~/save_model``, ``~/enable`` and ``~/learn`` are small functions of the node; the guard wraps
every service callback (ours, the parameter services, the lifecycle ones) so a request that
raises gets a failure answer with the reason instead of an exception out of spin, and
``set_parameters`` converts each parameter on its own, so one bad ``ParameterValue.type``
fails only that one.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import SetParametersResult
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger

from selfstab_ros.core.errors import SelfStabError
from selfstab_ros.ros.params import qos_profile
from selfstab_ros.supervisor import cdr, prepare, status
from selfstab_ros.supervisor import config as supervisor_config
from selfstab_ros.supervisor import params as supervisor_params

#: status levels -> diagnostic_msgs levels
LEVELS = {status.OK: DiagnosticStatus.OK, status.WARN: DiagnosticStatus.WARN,
          status.ERROR: DiagnosticStatus.ERROR}


def create(node: Any) -> None:
    """Create ``~/save_model`` (Trigger), ``~/enable`` and ``~/learn`` (SetBool) on ``node``."""
    node.create_service(Trigger, '~/save_model', lambda _, response: save_model(node, response))
    node.create_service(SetBool, '~/enable', lambda request, response: set_bool(
        node, 'enabled', request.data, response))
    node.create_service(SetBool, '~/learn', lambda request, response: set_bool(
        node, 'learning', request.data, response))


def diagnostics(node: Any) -> bytes:
    """Return the node's /diagnostics message, serialized (:func:`cdr.write_diagnostic_array`)."""
    sec, nanosec = node.get_clock().now().seconds_nanoseconds()
    return cdr.write_diagnostic_array(sec, nanosec, '', [diagnostic_fields(node)])


def diagnostics_output(node: Any, timers: Any, make_timer: Callable[..., Any]
                       ) -> tuple[Any, Any]:
    """Return the node's /diagnostics publisher and timer (``make_timer(period, callback)``).

    In a fleet whose ``timers`` batch diagnostics (``fleet_diagnostics: batched``) the node
    has no publisher of its own (None): its status goes into the fleet's one array per period.
    """
    p = node.params
    if getattr(timers, 'batch_diagnostics', False):
        return None, timers.create_diagnostics(
            p.diagnostics_period, lambda: diagnostic_fields(node), node, p.qos['diagnostics'])
    pub = node.create_publisher(DiagnosticArray, '/diagnostics',
                                qos_profile(p.qos['diagnostics']))
    return pub, make_timer(p.diagnostics_period, node._on_diagnostics)


def diagnostic_fields(node: Any) -> cdr.DiagnosticFields:
    """Return the node's one status of /diagnostics (a fleet puts many in one array).

    As plain values, ``(level, name, message, hardware_id, ((key, value), ...))``: written
    to CDR without building a ``DiagnosticStatus`` and its ``KeyValue`` messages (which cost
    a hundred robots' fleet about 19 ms a period, stalling their states behind it).
    """
    level, message = status.status(node.arbiter, node.active)
    values = status.diagnostic_values(
        node.arbiter, node.model, lifecycle=node.lifecycle, trigger=node.params.trigger,
        errors=node.errors, model_path=node.params.model_path)
    name = node.get_fully_qualified_name()
    return (level, f'{name}: self-stabilization', message, name,
            tuple([(k, str(v)) for k, v in values.items()]))


def config_message(node: Any, why: str, seq: int, learning: dict[str, Any]) -> String:
    """Return the node's ``~/config`` message (:func:`supervisor_config.config_document`)."""
    specs = supervisor_params.SPECS
    # an empty list the node could not type is NOT_SET (None): its default applies
    params = {name: specs[name].default if param.value is None and name in specs
              else param.value for name, param in node.get_parameters_by_prefix('').items()}
    msg = String()
    msg.data = supervisor_config.config_document(
        seq=seq, stamp=node.get_clock().now().nanoseconds / 1e9, why=why,
        node=node.get_fully_qualified_name(), parameters=params,
        topics={t: node.resolve_topic_name(t) for t in supervisor_config.TOPICS},
        model=node._model_identity if node.supervision is not None else None,
        learning={'learning': node.arbiter.learning, 'learned': node.arbiter.learned,
                  **learning})
    return msg


def failure(response: Any, reason: str) -> Any:
    """Fill a service response with a failure (the fields its type has)."""
    if hasattr(response, 'success'):
        response.success = False
    if hasattr(response, 'message'):
        response.message = reason
    if hasattr(response, 'result') and isinstance(response.result, SetParametersResult):
        response.result = SetParametersResult(successful=False, reason=reason)
    return response


def guard_services(node: Any) -> None:
    """Wrap every service callback of ``node`` so each request is answered.

    ``node.report_error(where, exc)`` counts and logs an unexpected exception; a refused
    lifecycle transition (an expected exception) is a throttled warning.
    """
    for service in list(node.services):
        kind = service.srv_type.__name__
        if kind == 'SetParameters':
            service.callback = _set_parameters_one_by_one(node)
        else:
            service.callback = _guarded(node, service.callback, service.srv_name,
                                        refusal=kind == 'ChangeState')


def _guarded(node: Any, callback: Callable[[Any, Any], Any], name: str, *,
             refusal: bool = False) -> Callable[[Any, Any], Any]:
    def answer(request: Any, response: Any) -> Any:
        try:
            return callback(request, response)
        except Exception as exc:  # noqa: BLE001 -- every request gets an answer
            if refusal:
                node.get_logger().warning(f'{name}: request refused: {exc}',
                                          throttle_duration_sec=1.0)
            else:
                node.report_error(name, exc)
            return failure(response, f'{type(exc).__name__}: {exc}')
    return answer


def _set_parameters_one_by_one(node: Any) -> Callable[[Any, Any], Any]:
    def answer(request: Any, response: Any) -> Any:
        for msg in request.parameters:
            try:
                param = Parameter.from_parameter_msg(msg)
                result = node.set_parameters_atomically([param])
            except Exception as exc:  # noqa: BLE001 -- every request gets an answer
                result = SetParametersResult(successful=False, reason=(
                    f'parameter {msg.name!r} refused: {type(exc).__name__}: {exc}'))
            response.results.append(result)
        return response
    return answer


def save_model(node: Any, response: Any) -> Any:
    """``~/save_model``: write the (possibly learned) model to save_path, else model_path."""
    path = node.params.save_path or node.params.model_path
    model = node.model
    if model is None or not path:
        response.success = False
        response.message = 'no model loaded' if model is None else 'no save_path'
        return response
    try:
        node.arbiter.flush_refresh()
        written = model.save(path)
    except (OSError, ValueError) as exc:
        response.success, response.message = False, f'cannot write {path!r}: {exc}'
        return response
    response.success = True
    response.message = (f'saved {written}: |Psi| {len(model.visited)}, '
                        f'{int(model.omega.transitions.sum())} transitions')
    node.publish_config('saved', saved=str(written))
    return response


def set_bool(node: Any, name: str, value: bool, response: Any) -> Any:
    """``~/enable`` and ``~/learn``: set a bool parameter, answer as the parameter did."""
    result = node.set_parameters([Parameter(name, value=bool(value))])[0]
    response.success = result.successful
    response.message = f'{name} = {bool(value)}' if result.successful else result.reason
    return response


def apply_parameters(node: Any, params: list[Parameter]) -> None:
    """Apply accepted parameter changes to a running supervisor (its post-set callback)."""
    changes = {p.name: p.value for p in params if p.name in supervisor_params.SPECS}
    if not changes:
        return
    node.params = node.params.replace(changes)
    p = node.params
    if 'rate_hz' in changes:
        node._timer.timer_period_ns = int(1e9 / p.rate_hz)
    if 'diagnostics_period' in changes:
        node._diag_timer.timer_period_ns = int(1e9 * p.diagnostics_period)
    if 'learning' in changes:
        if p.learning and not node._model_private and node.supervision is not None:
            # Learning writes into the model: leave the shared one, learn into a copy.
            reason = node._configure(keep_inputs=True)
            if reason:
                node.get_logger().error(f'not learning: no copy of the model: {reason}')
            elif node.arbiter.recovering and node.supervision is not None:
                # The running recovery's stabilizer reads the shared model, and learning
                # would write into it: restart the recovery on the copy now.
                node.arbiter.set_stabilizer(None)
                node.arbiter.set_stabilizer(node.supervision.new_stabilizer())
    sup = node.supervision
    try:
        prepare.apply_changes(sup, node.arbiter, p, changes, learn=node._model_private)
    except SelfStabError as exc:
        node.get_logger().error(f'cannot apply the stabilizer parameters: {exc}')
    if sup is not None:
        node.inputs = sup.input_reader()  # the frame ids may have changed
    node.publish_config('parameters')
