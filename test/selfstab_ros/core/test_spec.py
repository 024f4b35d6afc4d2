import math

import numpy as np
import pytest

from selfstab_ros.core.regions import Box, CellSet
from selfstab_ros.core.spec import SpecError, load_spec, parse_layout, spec_from_dict
from selfstab_ros.core.state_changes import GridStateChanges, SignStateChanges

BASE = {
    'state': ['x', 'y'], 'actions': ['E', 'W', 'N', 'S'],
    'legitimate': {'box': {'low': ['-inf', -3], 'high': ['.inf', 3]}},
    'safe': {'box': {'low': [-1, -1], 'high': [1, 1]}},
    'metric': {'name': 'euclidean', 'weights': [1, 2]},
    'changes': {'sign': {'dead_band': 0.01, 'step': [0.05, 0.1]}},
}


def spec(**changes):
    data = {**BASE, **changes}
    return spec_from_dict({k: v for k, v in data.items() if v is not None}, 'robot.yaml')


def test_box_spec_builds_an_empty_model():
    s = spec()
    assert s.legitimate == Box((-math.inf, -3.0), (math.inf, 3.0))
    assert isinstance(s.changes, SignStateChanges) and s.changes.step == (0.05, 0.1)
    model = s.build_model()
    assert model.actions == ('E', 'W', 'N', 'S') and model.state_names == ('x', 'y')
    assert model.metric.weights == (1.0, 2.0)
    assert len(model.visited) == 0 and model.omega.transitions.sum() == 0
    # the spec travels in the model's JSON header, infinities as strings
    assert model.spec['legitimate']['box']['low'][0] == '-inf'


def test_psi_and_transition_bounds():
    s = spec(visited={'capacity': 50, 'cell_size': 0.1, 'seed': 3},
             transitions={'capacity': 20, 'seed': 1})
    model = s.build_model()
    assert model.visited.params() == {'deduplicate': False, 'cell_size': [0.1, 0.1],
                                      'capacity': 50, 'seed': 3}
    assert model.transitions.capacity == 20 and model.transitions.seed == 1
    rng = np.random.default_rng(0)
    for _ in range(500):
        x = rng.uniform(-1, 1, 2)
        model.observe(x, 'E', x)
    assert len(model.visited) == 50 and len(model.transitions) == 20


def test_model_from_spec_round_trips(tmp_path):
    from selfstab_ros.core.model import SafetyModel
    model = spec().build_model()
    model.observe((0.0, 0.0), 'E', (0.05, 0.0))
    loaded = SafetyModel.load(model.save(tmp_path / 'm.npz'))
    assert loaded.omega == model.omega and loaded.metadata == model.metadata
    assert loaded.spec == model.spec


def test_grid_spec_with_cells_and_unit_moves():
    s = spec(legitimate={'cells': [[r, c] for r in range(1, 4) for c in range(1, 4)]},
             safe={'cells': [[2, 2]]}, metric='manhattan', changes={'grid': 'unit_moves'})
    assert isinstance(s.safe, CellSet) and s.safe.cells == ((2, 2),)
    assert isinstance(s.changes, GridStateChanges) and len(s.changes.labels) == 5
    assert s.visited_deduplicate  # grids deduplicate Psi by default


def test_layout_file(tmp_path):
    (tmp_path / 'yard.txt').write_text('; a 3 x 4 yard\n####\n#.o.\n#oo.\n')
    data = {**BASE, 'legitimate': {'layout': 'yard.txt'}, 'safe': {'layout': 'yard.txt'},
            'changes': {'grid': [[1, 0], [-1, 0], [0, 1], [0, -1], [0, 0]]}}
    path = tmp_path / 'spec.yaml'
    import yaml
    path.write_text(yaml.safe_dump(data))
    s = load_spec(path)
    assert s.safe.cells == ((2, 3), (3, 2), (3, 3))
    assert len(s.legitimate.cells) == 6
    assert s.legitimate.contains(np.array([2.0, 2.0])) and not s.safe.contains(np.array([2., 2.]))


@pytest.mark.parametrize('changes, key', [
    ({'actions': ['E', True, 'N']}, 'actions[1]: True is a boolean'),
    ({'actions': ['E', 'E']}, 'actions: names repeat'),
    ({'state': []}, 'state: must be a non-empty list'),
    ({'safe': {'box': {'low': [-1], 'high': [1, 1]}}}, 'safe.box.low: has 1 values'),
    ({'safe': {'box': {'low': [-1, 'x'], 'high': [1, 1]}}}, 'safe.box.low[1]: must be a num'),
    ({'safe': {'box': {'low': [2, 2], 'high': [1, 1]}}}, 'safe.box: low[0] = 2 is above'),
    ({'safe': {'box': {'low': [-5, -5], 'high': [1, 1]}}}, 'safe: Z must lie inside L'),
    ({'safe': {'ball': 1}}, 'safe.ball: unknown key'),
    ({'safe': {'box': {'low': [0, 0], 'high': [1, 1]}, 'cells': [[0, 0]]}}, 'exactly one'),
    ({'metric': 'taxicab'}, "metric.name: unknown metric 'taxicab'"),
    ({'changes': {'sign': {'dead_band': -1}}}, 'changes.sign.dead_band: must be >= 0'),
    ({'changes': {'grid': [[1, 0.5]]}}, 'changes.grid[0]: grid changes are integers'),
    ({'changes': None}, 'changes: missing'),
    ({'speed': 3}, 'speed: unknown key'),
    ({'visited': {'capacity': -1}}, 'visited.capacity: must be an integer >= 0'),
    ({'visited': {'cell_size': [0.1, 0]}}, 'visited.cell_size: must be > 0'),
    ({'transitions': {'capacity': 1.5}}, 'transitions.capacity: must be an integer >= 0'),
    ({'quantization': {'cell_size': [0, 1]}}, 'quantization.cell_size: must be > 0'),
    ({'version': 7}, 'version: 7'),
    ({'dynamics': {'depends_on': ['x', 'z']}}, "dynamics.depends_on[1]: 'z' is not a state"),
    ({'dynamics': {'angles': 'x'}}, 'dynamics.angles: must be a list of state names'),
    ({'dynamics': {'body_frame': {'position': ['x'], 'heading': 'y'}}},
     'dynamics.body_frame: must be {position: [x, y], heading: yaw}'),
    ({'dynamics': {'body_frame': {'position': ['x', 'y'], 'heading': 'y'}}},
     'dynamics: dynamics.body_frame needs two position attributes and a heading'),
    ({'dynamics': {'scale': {'x': 0}}}, 'dynamics.scale.x: must be > 0'),
    ({'dynamics': {'neighbors': 0}}, 'dynamics.neighbors: must be an integer >= 1'),
    ({'dynamics': {'radius': -1}}, 'dynamics.radius: must be > 0'),
    ({'dynamics': {'speed': 1}}, 'dynamics.speed: unknown key'),
])
def test_invalid_specs_name_file_and_key(changes, key):
    with pytest.raises(SpecError) as err:
        spec(**changes)
    text = str(err.value)
    assert text.startswith('robot.yaml: ') and key in text and '\n' not in text


def test_bad_yaml_and_non_mapping(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('state: [x, y\nactions: [a]\n')
    with pytest.raises(SpecError, match=r'bad.yaml: line \d+, column \d+: not valid YAML'):
        load_spec(bad)
    listy = tmp_path / 'list.yaml'
    listy.write_text('- x\n- y\n')
    with pytest.raises(SpecError, match='list.yaml: the spec must be a YAML mapping'):
        load_spec(listy)
    with pytest.raises(SpecError, match='missing.yaml: cannot read'):
        load_spec(tmp_path / 'missing.yaml')


def test_unquoted_yaml_boolean_action_is_named(tmp_path):
    p = tmp_path / 's.yaml'
    p.write_text(open('config/holonomic_spec.yaml').read().replace(
        "actions: ['E', 'W', 'N', 'S']", 'actions: [E, W, on, off]'))
    with pytest.raises(SpecError, match=r's.yaml: actions\[2\]: True is a boolean'):
        load_spec(p)


def test_layout_rejects_unknown_characters():
    with pytest.raises(SpecError, match="yard: line 2, column 3: character 'x'"):
        parse_layout('#o.\n#.x\n', 'yard')


def test_shipped_example_spec_is_valid():
    s = load_spec('config/holonomic_spec.yaml')
    assert s.state_names == ('x', 'y') and s.actions == ('E', 'W', 'N', 'S')


def test_the_diffdrive_spec_declares_its_dynamics_into_the_model():
    model = load_spec('config/diffdrive_spec.yaml').build_model()
    dyn = model.dynamics
    assert dyn.declared and dyn.depends_on == ('v', 'w') and dyn.angles == ('yaw',)
    assert dyn.body_frame == ('x', 'y', 'yaw') and dyn.state_dependent
    assert model.angle_mask.tolist() == [False, False, True, False, False]
    assert model.change([0, 0, 3.1, 0, 0], [0, 0, -3.1, 0, 0])[2] == pytest.approx(
        2 * math.pi - 6.2)
