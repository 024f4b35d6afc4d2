import numpy as np

from selfstab_ros.cli.model import main
from selfstab_ros.core.model import SafetyModel


def test_init_info_merge(tmp_path, capsys):
    empty = tmp_path / 'empty.npz'
    assert main(['init', 'config/holonomic_spec.yaml', '-o', str(empty)]) == 0
    base = SafetyModel.load(empty)
    rng = np.random.default_rng(3)
    parts = []
    for k in range(2):
        m = SafetyModel.load(empty)
        for _ in range(50):
            s = rng.uniform(-1, 1, 2)
            a = int(rng.integers(4))
            step = [(0.05, 0), (-0.05, 0), (0, 0.05), (0, -0.05)][a]
            m.observe(s, a, s + np.asarray(step))
        parts.append(m.save(tmp_path / f'part{k}.npz'))
    out = tmp_path / 'merged.npz'
    assert main(['merge', *map(str, parts), '-o', str(out)]) == 0
    merged = SafetyModel.load(out)
    first, second = SafetyModel.load(parts[0]), SafetyModel.load(parts[1])
    assert merged.omega == first.omega.merge(second.omega)
    assert merged.omega.transitions.sum() == 100
    assert np.array_equal(merged.visited.states,
                          np.concatenate([first.visited.states, second.visited.states]))
    capsys.readouterr()
    assert main(['info', str(out)]) == 0
    text = capsys.readouterr().out
    assert '| action | +x | -x | +y | -y | 0 |' in text
    assert f'|Psi|: {len(merged.visited)} visited states' in text
    assert 'coverage of Z by Psi:' in text
    assert base.omega.transitions.sum() == 0


def test_errors_are_one_line_exit_2(tmp_path, capsys):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('state: [x]\nactions: [a]\nlegitimate: {box: {low: [0], high: [1]}}\n'
                   'safe: {box: {low: [0], high: [2]}}\nchanges: {sign: {}}\n')
    assert main(['init', str(bad), '-o', str(tmp_path / 'x.npz')]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and 'bad.yaml: safe: Z must lie inside L' in err
    assert main(['info', str(tmp_path / 'none.npz')]) == 2
    a = tmp_path / 'a.npz'
    main(['init', 'config/holonomic_spec.yaml', '-o', str(a)])
    grid = tmp_path / 'g.npz'
    from selfstab_ros.testing import maze_like_model
    maze_like_model(grid)
    capsys.readouterr()
    assert main(['merge', str(a), str(grid), '-o', str(tmp_path / 'c.npz')]) == 2
    assert 'cannot merge model 2 into model 1' in capsys.readouterr().err


def test_coverage_of_grid_and_continuous_models(tmp_path):
    from selfstab_ros.testing import maze_like_model
    from selfstab_ros.tools.model import coverage
    grid = SafetyModel.load(maze_like_model(tmp_path / 'g.npz'))
    assert coverage(grid) == (1.0, 'safe cells visited')
    half = SafetyModel.load(maze_like_model(tmp_path / 'e.npz', learned=False))
    for r in range(6, 11):
        for c in range(6, 16):
            half.observe((r, c), 'E', (r, c))
    assert coverage(half)[0] == 0.5
    m = SafetyModel.load(main_init(tmp_path))
    assert coverage(m) == (None, 'no safe visited state')
    m.observe((-0.95, -0.95), 'E', (0.95, 0.95))  # two opposite corners: 2 of 100 bins
    assert coverage(m)[0] == 0.02


def main_init(tmp_path):
    out = tmp_path / 'h.npz'
    assert main(['init', 'config/holonomic_spec.yaml', '-o', str(out)]) == 0
    return out
