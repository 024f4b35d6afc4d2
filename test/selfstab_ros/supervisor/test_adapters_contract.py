"""The adapters' documented contract: every convert() turns any malformed message into an
AdapterError, and the encoder offers exactly the messages its docstring names."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from geometry_msgs.msg import Twist, TwistStamped
from std_msgs.msg import Float64MultiArray, Int32

from selfstab_ros.ros.commands import CommandEncoder
from selfstab_ros.supervisor.adapters import (
    AdapterError,
    ArrayStateAdapter,
    IndexNominalAdapter,
    TwistNominalAdapter,
    make_state_adapter,
)

# Objects that are not what the subscription's type promises (a hostile or duck-typed sender,
# an in-process caller): no attribute, wrong types, values that are no numbers.
HOSTILE = [object(), None, SimpleNamespace(data=None), SimpleNamespace(data=['a', 'b']),
           SimpleNamespace(data='xy'), SimpleNamespace(data=[1.0, object()]),
           SimpleNamespace(data=10**400), SimpleNamespace(data=float('nan')),
           SimpleNamespace(linear=None, angular=None, twist=None)]


def _adapters():
    twists = np.eye(6)[:4]
    return {
        'array': ArrayStateAdapter(2),
        'odometry fields': make_state_adapter('odometry', 3),
        'pose2d fields': make_state_adapter('pose2d', 3),
        'index': IndexNominalAdapter(4),
        'twist': TwistNominalAdapter(twists),
        'twist_stamped': TwistNominalAdapter(twists, stamped=True),
    }


@pytest.mark.parametrize('name', sorted(_adapters()))
def test_every_convert_turns_any_malformed_message_into_an_adapter_error(name):
    adapter = _adapters()[name]
    for msg in HOSTILE:
        with pytest.raises(AdapterError) as info:
            adapter.convert(msg)
        assert '\n' not in str(info.value), (name, msg)


def test_the_good_messages_still_convert():
    adapters = _adapters()
    assert adapters['array'].convert(Float64MultiArray(data=[1.0, 2.0])).tolist() == [1.0, 2.0]
    assert adapters['index'].convert(Int32(data=3)) == 3
    t = Twist()
    t.angular.x = 1.0
    assert adapters['twist'].convert(t) == 3
    stamped = TwistStamped()
    stamped.twist.linear.y = 1.0
    assert adapters['twist_stamped'].convert(stamped) == 1


def test_the_encoder_offers_the_messages_its_docstring_names():
    enc = CommandEncoder('twist_stamped', ['a', 'b'],
                         {'a': np.eye(6)[0], 'b': np.eye(6)[1], 'stop': np.zeros(6),
                          'hold': np.zeros(6)}, frame_id='base')
    assert enc.action(1).twist.linear.y == 1.0 and enc.action(1).header.frame_id == 'base'
    assert enc.stop.header.frame_id == 'base' and enc.hold.twist.linear.x == 0.0
    assert enc.raw(np.full(6, 0.5)).twist.angular.z == 0.5
    assert enc.stop_action is None and enc.hold_action is None
    for missing in ('message', 'stamp_into'):
        assert not hasattr(enc, missing)
