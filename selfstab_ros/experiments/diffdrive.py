"""``selfstab experiment diffdrive``: the differential-drive base shoved out of Z, and the check.

The base of :mod:`selfstab_ros.worlds.diffdrive` (Twist ``linear.x``/``angular.z``, bounded
accelerations) runs :class:`~selfstab_ros.worlds.diffdrive.WaypointPolicy`, which was trained
inside Z = {|x|, |y| <= 1}; L = {|x|, |y| <= 3}. Everything goes through the supervisor's own
arbiter, built from ``config/supervisor_diffdrive.yaml`` by ``supervisor/prepare.py``:

1. *learn*: a drive of ``--drive-steps`` control steps with the supervisor shadowing
   (``enabled: false``, learning on), shoved every ``--drive-shove-every`` steps (the policy
   then acts at random outside Z; leaving L restarts it inside Z); the learning step leaves
   the pushes out. Learned into the spec of ``config/diffdrive_spec.yaml``, and, for the
   Omega-based rows, into the same spec without its ``dynamics:`` key (what the base's
   onboarding gives without it). A second model learns a drive without shoves (inside Z only);
2. *deploy*: ``--shoves`` episodes; each drives inside Z for a while, is shoved to a seeded
   landing (the same landing poses in every run: the supervisor passes the nominal inside Z)
   and runs 20 s. Counted: back inside Z within 20 s, left L, bad commands (a published value
   that is no configured command, or non-finite), and the decision time of recovering steps;
3. *check*: ``selfstab check``'s function on the same model and params (``--check-samples``
   starts); and, for calibration, the same arbiter deployed on the world from the check's own
   starts.

Prints the table, writes ``diffdrive.csv`` and ``diffdrive.png`` to ``--out``.
"""
from __future__ import annotations

import copy
import csv
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.worlds.diffdrive import (
    LEGIT_HALF_WIDTH,
    SAFE_HALF_WIDTH,
    DiffDriveParams,
    DiffDriveWorld,
    WaypointPolicy,
)

FloatArray = NDArray[np.float64]

SPEC = 'config/diffdrive_spec.yaml'
PARAMS = 'config/supervisor_diffdrive.yaml'
#: control steps of one shove's window (20 s at 10 Hz)
WINDOW = 200


def load_spec_data(path: str | Path, *, dynamics: bool = True) -> Any:
    """The model spec of ``path`` (the checkout's or the installed share's).

    ``dynamics`` False drops the spec's ``dynamics:`` key.
    """
    from selfstab_ros import resources
    from selfstab_ros.core.spec import spec_from_dict
    from selfstab_ros.core.validation import read_yaml
    found = resources.find(str(path))
    data = copy.deepcopy(read_yaml(found, 'spec', unreadable=ConfigError))
    if not dynamics:
        data.pop('dynamics', None)
    return spec_from_dict(data, str(found), found.parent)


def supervision(model: SafetyModel, params: str | Path = PARAMS,
                overrides: dict[str, Any] | None = None) -> Any:
    """The node's supervision of ``model``: its params file, ``overrides`` (-p) winning."""
    from selfstab_ros import resources
    from selfstab_ros.tools.check_continuous import supervision_for
    return supervision_for(model, resources.find(str(params)), overrides)


def _published(sup: Any, command: Any) -> tuple[float, ...]:
    """The twist a command publishes (``linear.x`` .. ``angular.z``)."""
    return tuple(float(v) for v in sup.command_value(command))


def record_drive(model: SafetyModel, steps: int, seed: int, *, shove_every: int = 0,
                 params: str | Path = PARAMS) -> dict[str, int]:
    """Learn a shadowing drive into ``model`` through the arbiter (see the module docstring).

    Returns what happened: steps, shoves and restarts (the pushes a log of it holds), and
    the transitions the model left out as pushes.
    """
    sup = supervision(model, params, {'enabled': False, 'learning': True})
    arbiter = sup.new_arbiter()
    world = DiffDriveWorld()
    s = world.reset(seed=seed)
    policy = WaypointPolicy(seed)
    rng = np.random.default_rng(seed + 10_000)
    before = model.pushes
    shoves = restarts = 0
    for t in range(steps):
        action = policy.choose(s)
        twist = _published(sup, arbiter.step(s, action, payload=action))
        world.step(np.array([twist[0], twist[5]]))
        if shove_every and (t + 1) % shove_every == 0:
            world.shove()
            shoves += 1
        state = world.state
        if max(abs(state[0]), abs(state[1])) > LEGIT_HALF_WIDTH:
            world.reset(state=np.array([*rng.uniform(-0.5, 0.5, 2), state[2], 0.0, 0.0]))
            restarts += 1
        s = world.state
    arbiter.step(s, policy.choose(s))  # the last transition completes
    return {'steps': steps, 'shoves': shoves, 'restarts': restarts,
            'left_out': model.pushes - before}


def learn_model(spec: Any, steps: int, seed: int, shove_every: int) -> tuple[SafetyModel,
                                                                             dict[str, int]]:
    """An empty model of ``spec`` that learned a shadowing drive."""
    model = spec.build_model()
    return model, record_drive(model, steps, seed, shove_every=shove_every)


@dataclass
class Deployment:
    """What a deployment did (one row of the table).

    Attributes:
        back: per episode, whether the robot was back inside Z within the window.
        left: per episode, whether it left L.
        steps_back: control steps until back (for those back).
        bad_commands: published values that were no configured command or non-finite.
        decision_ms: time of each recovering decision (ms).
        nudges: action name -> nudges.
        landings: the states right after each shove.

    """

    back: list[bool] = field(default_factory=list)
    left: list[bool] = field(default_factory=list)
    steps_back: list[int] = field(default_factory=list)
    bad_commands: int = 0
    decision_ms: list[float] = field(default_factory=list)
    nudges: dict[str, int] = field(default_factory=dict)
    landings: list[FloatArray] = field(default_factory=list)

    @property
    def share(self) -> float:
        """Share of episodes back inside Z."""
        return float(np.mean(self.back)) if self.back else math.nan


def _allowed(sup: Any) -> list[tuple[float, ...]]:
    return [tuple(float(v) for v in c) for c in sup.commands.values()]


def _run_window(world: DiffDriveWorld, policy: WaypointPolicy, sup: Any, arbiter: Any,
                out: Deployment, steps: int) -> None:
    """Run ``steps`` control steps from the world's state; record back / left."""
    allowed = _allowed(sup) if sup is not None else []
    s = world.state
    back_at: int | None = None
    for t in range(steps):
        if max(abs(s[0]), abs(s[1])) <= SAFE_HALF_WIDTH:
            back_at = t
            break
        action = policy.choose(s)
        if arbiter is None:
            cmd = world.command(action)
        else:
            t0 = time.perf_counter()
            command = arbiter.step(s, action, payload=action)
            out.decision_ms.append(1e3 * (time.perf_counter() - t0))
            value = _published(sup, command)
            if not (all(math.isfinite(v) for v in value) and tuple(value) in allowed):
                out.bad_commands += 1
                value = tuple(float(v) for v in sup.commands['stop'])
            if command.kind.value == 'action' and command.action is not None:
                name = sup.actions[command.action]
                out.nudges[name] = out.nudges.get(name, 0) + 1
            cmd = np.array([value[0], value[5]])
        s = world.step(cmd)
        if max(abs(s[0]), abs(s[1])) > LEGIT_HALF_WIDTH:
            out.left.append(True)
            out.back.append(False)
            return
    out.left.append(False)
    out.back.append(back_at is not None)
    if back_at is not None:
        out.steps_back.append(back_at)


def deploy_shoves(sup: Any, shoves: int, seed: int = 1000,
                  params: DiffDriveParams | None = None) -> Deployment:
    """Shove the base ``shoves`` times (seeded landings) under ``sup`` (None: the policy alone)."""
    out = Deployment()
    arbiter = sup.new_arbiter() if sup is not None else None
    for i in range(shoves):
        world = DiffDriveWorld(params)
        s = world.reset(seed=seed + i)
        policy = WaypointPolicy(seed + i)
        if arbiter is not None:
            arbiter.reset()
        for _ in range(40 + (seed + i) % 40):  # inside Z the supervisor passes the nominal
            action = policy.choose(s)
            if arbiter is not None:
                arbiter.step(s, action, payload=action)
            s = world.step_action(action)
        out.landings.append(world.shove())
        _run_window(world, policy, sup, arbiter, out, WINDOW)
    return out


def deploy_from_starts(sup: Any, starts: FloatArray, seed: int = 5000) -> Deployment:
    """Deploy ``sup`` on the world teleported to each start (the check's own starts)."""
    out = Deployment()
    arbiter = sup.new_arbiter()
    for i, start in enumerate(np.asarray(starts, dtype=np.float64)):
        world = DiffDriveWorld()
        world.reset(seed=seed + i, state=start)
        arbiter.reset()
        _run_window(world, WaypointPolicy(seed + i), sup, arbiter, out, WINDOW)
    return out


@dataclass(frozen=True)
class Options:
    """The experiment's settings (see the module docstring)."""

    shoves: int = 20
    shove_seed: int = 1000
    drive_steps: int = 6000
    drive_seed: int = 1
    drive_shove_every: int = 100
    check_samples: int = 200
    check_seed: int = 0
    out: Path = Path('out/diffdrive')

    def __post_init__(self) -> None:
        for name in ('shoves', 'drive_steps', 'check_samples'):
            if getattr(self, name) < 1:
                raise ConfigError(f'{name} must be >= 1, got {getattr(self, name)}')
        if self.drive_shove_every < 0:
            raise ConfigError(f'drive_shove_every must be >= 0, got {self.drive_shove_every}')


#: the rows: label, the spec's dynamics: key kept, strategy, model ('drive' or 'inside')
ROWS = (('greedy (spec without dynamics:)', False, 'greedy', 'drive'),
        ('plan (spec without dynamics:)', False, 'plan', 'drive'),
        ('plan', True, 'plan', 'drive'),
        ('value', True, 'value', 'drive'),
        ('value, model of a drive inside Z only', True, 'value', 'inside'))


def run(options: Options) -> tuple[str, list[dict[str, Any]]]:
    """Run every row; write ``diffdrive.csv`` and ``diffdrive.png``; return the text and rows.

    Raises ``OSError`` when ``out`` cannot be written.
    """
    from selfstab_ros.core.recoverability_continuous import sample_starts
    from selfstab_ros.tools.check_continuous import check_model
    t_start = time.perf_counter()
    o = options
    specs = {True: load_spec_data(SPEC), False: load_spec_data(SPEC, dynamics=False)}
    models: dict[tuple[bool, str], tuple[SafetyModel, dict[str, int]]] = {}
    for keep in (True, False):
        models[(keep, 'drive')] = learn_model(specs[keep], o.drive_steps, o.drive_seed,
                                              o.drive_shove_every)
    models[(True, 'inside')] = learn_model(specs[True], o.drive_steps, o.drive_seed, 0)
    rows: list[dict[str, Any]] = []
    alone = deploy_shoves(None, o.shoves, o.shove_seed)
    rows.append(_row('policy alone', '-', alone, None, None))
    for label, keep, strategy, which in ROWS:
        model = models[(keep, which)][0]
        sup = supervision(model, PARAMS, {'strategy': strategy})
        dep = deploy_shoves(sup, o.shoves, o.shove_seed)
        report = check_model(model, params_file=_params_path(), samples=o.check_samples,
                             seed=o.check_seed, overrides={'strategy': strategy})
        starts, _ = sample_starts(sup.model, o.check_samples, o.check_seed)
        calib = deploy_from_starts(sup, starts)
        landed = check_model(model, params_file=_params_path(), overrides={'strategy': strategy},
                             starts=np.array(dep.landings))
        rows.append(_row(label, strategy, dep, report, calib, landed))
    drive = models[(True, 'drive')][1]
    inside = models[(True, 'inside')][1]
    text = _table(rows, o, drive, inside, time.perf_counter() - t_start)
    o.out.mkdir(parents=True, exist_ok=True)
    with open(o.out / 'diffdrive.csv', 'w', newline='', encoding='utf-8') as fh:
        writer = csv.DictWriter(fh, fieldnames=[k for k in rows[0] if not k.startswith('_')])
        writer.writeheader()
        writer.writerows([{k: v for k, v in r.items() if not k.startswith('_')} for r in rows])
    plot(rows, o.out / 'diffdrive.png')
    return text, rows


def _params_path() -> Path:
    from selfstab_ros import resources
    return resources.find(PARAMS)


def _row(label: str, strategy: str, dep: Deployment, report: Any,
         calib: Deployment | None, landed: Any = None) -> dict[str, Any]:
    n = len(dep.back)
    p50, p99 = (np.percentile(dep.decision_ms, [50, 99]) if dep.decision_ms
                else (math.nan, math.nan))
    return {'supervisor': label, 'strategy': strategy, 'shoves': n,
            'back_in_z': int(sum(dep.back)), 'left_l': int(sum(dep.left)),
            'bad_commands': dep.bad_commands,
            'mean_steps_back': float(np.mean(dep.steps_back)) if dep.steps_back else math.nan,
            'decision_p50_ms': float(p50), 'decision_p99_ms': float(p99),
            'nudges': ' '.join(f'{k}:{v}' for k, v in sorted(dep.nudges.items())),
            'check_share': report.share if report is not None else math.nan,
            'check_verdict': ('HOLDS' if report.holds else 'FAILS') if report else '',
            'check_samples': report.samples if report is not None else 0,
            'deployed_from_check_starts': calib.share if calib is not None else math.nan,
            'check_from_landings': landed.share if landed is not None else math.nan,
            '_report': report, '_landed': landed}


def _table(rows: Sequence[dict[str, Any]], o: Options, drive: dict[str, int],
           inside: dict[str, int], seconds: float) -> str:
    lines = [f'# Differential-drive base: {o.shoves} shoves out of Z (seeds {o.shove_seed}..'
             f'{o.shove_seed + o.shoves - 1}), 20 s each',
             '',
             f'Learned from a shadowing drive of {drive["steps"]} steps with a shove every '
             f'{o.drive_shove_every} ({drive["shoves"]} shoves, {drive["restarts"]} restarts '
             f'after leaving L; {drive["left_out"]} transitions left out as pushes); the '
             f'inside-Z model from {inside["steps"]} steps without shoves '
             f'({inside["left_out"]} left out). Check: {o.check_samples} starts, seed '
             f'{o.check_seed}.', '',
             '| supervisor | back inside Z within 20 s | left L | bad commands | mean steps '
             "back | decision p50 / p99 ms | check predicts | deployed from the check's "
             'starts | check from the landings |', '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        check = (f'{100 * r["check_share"]:.1f}% {r["check_verdict"]}'
                 if r['check_verdict'] else '-')
        calib = (f'{100 * r["deployed_from_check_starts"]:.1f}%'
                 if not math.isnan(r['deployed_from_check_starts']) else '-')
        times = (f'{r["decision_p50_ms"]:.2f} / {r["decision_p99_ms"]:.2f}'
                 if not math.isnan(r['decision_p50_ms']) else '-')
        steps = f'{r["mean_steps_back"]:.0f}' if not math.isnan(r['mean_steps_back']) else '-'
        landed = (f'{100 * r["check_from_landings"]:.0f}%'
                  if not math.isnan(r['check_from_landings']) else '-')
        lines.append(f'| {r["supervisor"]} | {r["back_in_z"]}/{r["shoves"]} | '
                     f'{r["left_l"]}/{r["shoves"]} | {r["bad_commands"]} | {steps} | {times} | '
                     f'{check} | {calib} | {landed} |')
    for r in rows:
        for key, what in (('_report', 'its starts'), ('_landed', 'the landings')):
            report = r[key]
            if report is not None and report.missing:
                lines += ['', f'-- {r["supervisor"]}: where the check from {what} found data '
                          'missing', *[f'   {where}: {n}' for where, n in report.missing[:4]]]
    lines += ['', f'run time {seconds:.0f} s']
    return '\n'.join(lines)


def plot(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """Bars of back inside Z and left L per row, with the check's prediction marked."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(8, 3.8))
    x = np.arange(len(rows))
    n = np.array([max(r['shoves'], 1) for r in rows], dtype=np.float64)
    ax.bar(x - 0.2, 100 * np.array([r['back_in_z'] for r in rows]) / n, 0.4,
           label='back inside Z within 20 s')
    ax.bar(x + 0.2, 100 * np.array([r['left_l'] for r in rows]) / n, 0.4, label='left L')
    checks = [100 * r['check_share'] for r in rows]
    ax.plot(x - 0.2, checks, 'k_', markersize=22, markeredgewidth=2,
            label='the check predicts')
    ax.set_xticks(x, [r['supervisor'].replace(' (', '\n(').replace(', ', ',\n') for r in rows],
                  fontsize=7)
    ax.set_ylabel('% of shoves')
    ax.set_ylim(0, 110)
    ax.set_title('Differential-drive base shoved out of Z')
    ax.legend(loc='upper left', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def quick(options: Options) -> Options:
    """The quick settings (tests): 6 shoves, a 3000-step drive, 60 check starts."""
    return replace(options, shoves=6, drive_steps=3000, check_samples=60)
