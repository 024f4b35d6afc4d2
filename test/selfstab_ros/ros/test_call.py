"""``selfstab call`` against a real supervisor process over DDS (loopback, the test's domain)."""
import time

import pytest

from selfstab_ros.cli.call import main
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.ros.call import await_answer, service_name
from selfstab_ros.testing import RosHarness, maze_like_model

SUPERVISOR = 'selfstab_ros.ros.supervisor_node'


def test_service_names():
    assert service_name('supervisor', 'enable') == '/supervisor/enable'
    assert service_name('/robot1/supervisor/', 'get_state') == '/robot1/supervisor/get_state'


@pytest.fixture
def supervisor(tmp_path, node_processes):
    model = maze_like_model(tmp_path / 'model.npz')
    proc = node_processes.start(SUPERVISOR, [
        '-r', '__ns:=/robot1', '-p', f'model_path:={model}',
        '-p', f'save_path:={tmp_path / "saved.npz"}'], 'supervisor')
    yield tmp_path
    assert node_processes.stop(proc) in (0, -2), node_processes.logs()


def test_calls_against_a_running_supervisor(supervisor, capsys, wait_until):
    node = ['--node', '/robot1/supervisor', '--timeout', '20']

    def state() -> str:
        assert main([*node, 'lifecycle', 'get']) == 0
        out = capsys.readouterr().out
        assert any(f'state: {s}' in out for s in ('unconfigured', 'inactive', 'active')), out
        return out

    # The node's services answer from its first spin, and its autostart (configure, activate)
    # is a callback like theirs: on a slow host a first get can come before it (seen once:
    # 'unconfigured'). So ask until it is active.
    wait_until(lambda: 'state: active' in state(), 20, 'the supervisor active', poll=0.2)
    assert main(['enable', 'false', *node]) == 0  # the options after the command, too
    assert capsys.readouterr().out.strip() == 'enabled = False'
    assert main([*node, 'learn', 'true']) == 0
    assert capsys.readouterr().out.strip() == 'learning = True'
    assert main([*node, 'save-model']) == 0
    assert 'saved' in capsys.readouterr().out
    assert len(SafetyModel.load(supervisor / 'saved.npz').visited) == 100
    assert main([*node, 'lifecycle', 'set', 'deactivate']) == 0
    assert capsys.readouterr().out.strip() == 'deactivate: done; state: inactive'
    assert main([*node, 'lifecycle', 'set', 'deactivate']) == 1  # not allowed when inactive
    assert 'refused (not allowed from inactive' in capsys.readouterr().out
    assert main([*node, 'lifecycle', 'set', 'activate']) == 0
    assert 'state: active' in capsys.readouterr().out


def test_no_such_node_exits_2(capsys):
    assert main(['--node', '/nobody', '--timeout', '0.5', 'enable', 'true']) == 2
    assert 'no service /nobody/enable after 0.5 s' in capsys.readouterr().err


def test_options_after_the_command(capsys):
    # As users type them: `selfstab call lifecycle get --node /r1/supervisor`. A value after
    # the command wins over one before it; one given only before it is kept.
    assert main(['--node', '/before', '--timeout', '0.5', 'lifecycle', 'get',
                 '--node', '/after']) == 2
    assert 'no service /after/get_state after 0.5 s' in capsys.readouterr().err
    assert main(['enable', '--timeout', '0.3', 'true', '--node', '/nobody']) == 2
    assert 'no service /nobody/enable after 0.3 s' in capsys.readouterr().err
    assert main(['--node', '/kept', 'save-model', '--timeout', '0.3']) == 2
    assert 'no service /kept/save_model after 0.3 s' in capsys.readouterr().err


@pytest.mark.parametrize('retry', [True, False])
def test_an_answer_lost_after_discovery_is_asked_for_again(retry):
    # A real loss: the first request reaches a server that never takes it and then goes away;
    # the server that replaces it (same name) never saw that request. Only a resend is answered.
    import rclpy
    from std_srvs.srv import Trigger
    h = RosHarness()
    mute = rclpy.create_node('mute', context=h.context)  # never spun: it takes no request
    gone = []
    try:
        asker = h.add(rclpy.create_node('asker', context=h.context))
        mute.create_service(Trigger, '/lost_once', lambda req, res: res)
        client = asker.create_client(Trigger, '/lost_once')
        h.spin_until(client.service_is_ready, what='the mute server')
        taken = []

        def answer(req, res):
            taken.append(req)
            res.success = True
            return res

        def spin_once():
            if not gone:  # after the first request: the server is replaced
                gone.append(mute.destroy_node())
                h.add(rclpy.create_node('speaker', context=h.context)).create_service(
                    Trigger, '/lost_once', answer)
            h.executor.spin_once(timeout_sec=0.05)

        deadline = time.monotonic() + (15.0 if retry else 3.0)
        got = await_answer(client, Trigger.Request(), spin_once, deadline, retry=retry)
        if retry:
            assert got is not None and got.success and len(taken) >= 1
        else:
            assert got is None and taken == []  # the request was lost: nothing answers it
    finally:
        if not gone:
            mute.destroy_node()
        h.close()
