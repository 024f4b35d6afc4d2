"""``selfstab learn``: learn Omega and Psi from recorded logs, as the supervisor learns online.

    selfstab learn LOG... --params-file supervisor.yaml -o model.npz
        [--model START.npz | --spec SPEC.yaml] [--state-topic odom] [--nominal-topic cmd_vel]
        [--workers N | --scheduler ADDRESS]

LOG: a ``.mcap`` (ours, or written by another tool), a split set, or a rosbag2 bag folder.
The params file is the node's: its adapters, timeouts and trigger decide what is learned (see
selfstab_ros/offline/from_logs.py). The model learned into is ``--model`` (e.g. from ``selfstab
model init``), an empty one from ``--spec``, or the params file's ``model_path``. With
``--workers N`` (local processes) or ``--scheduler`` (an existing Dask cluster) the logs fan
out, one per task, and the partial models merge, in log order, into the same model the serial
run gives. Exit 0 when something was learned, 1 when nothing was, 2 for bad input.
"""
from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from selfstab_ros.core.coverage import Coverage, coverage
from selfstab_ros.core.errors import ConfigError, SelfStabError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.offline.from_logs import LearnConfig, LearnReport, learn_logs


@dataclass(frozen=True)
class LearnResult:
    """What :func:`learn` wrote: the learned model, the learning report and the file.

    ``pushes``: transitions the model's learning step left out as pushes (a change no action
    explains); ``coverage``: where the learned dynamics know each action around Z (None for a
    model without transitions or a box L).
    """

    model: SafetyModel
    report: LearnReport
    path: Path
    pushes: int = 0
    coverage: Coverage | None = None

    def to_text(self) -> str:
        """The pushes left out and the coverage, for the command's output."""
        lines = [f'  left out {self.pushes} pushes (changes no action explains: shoves, '
                 'carries, resets) from Omega and the transitions']
        if self.coverage is not None:
            lines.append(self.coverage.to_text())
        return '\n'.join(lines)


def start_model(params_file: str, model: str | None = None,
                spec: str | None = None) -> SafetyModel:
    """Return the model to learn into: ``model``, an empty one of ``spec``, or ``model_path``."""
    if model and spec:
        raise ConfigError('give --model or --spec, not both')
    if model:
        return SafetyModel.load(model)
    if spec:
        from selfstab_ros.core.spec import load_spec
        return load_spec(spec).build_model()
    from selfstab_ros.paramsfile import read_params
    from selfstab_ros.supervisor.prepare import resolve_model_path
    path = read_params(params_file, 'supervisor').get('model_path', '')
    if not path:
        raise ConfigError(f'{params_file}: model_path is empty; give --model or --spec')
    return SafetyModel.load(resolve_model_path(str(path)))


def _progress(total: int | None) -> Any:
    from tqdm import tqdm
    return tqdm(total=total, unit='msg', desc='learning', disable=None, leave=False,
                file=sys.stderr)


def _count_messages(logs: Sequence[str]) -> int | None:
    try:
        from selfstab_ros.offline.from_logs import open_log
        return sum(int(open_log(p).report.messages) for p in logs)
    except (SelfStabError, AttributeError, OSError):
        return None


def learn(logs: Sequence[str], params_file: str, output: str | os.PathLike[str], *,
          model: str | None = None, spec: str | None = None,
          config: LearnConfig | None = None, workers: int = 1, scheduler: str | None = None,
          progress: bool = False) -> LearnResult:
    """Learn from ``logs`` into the start model (:func:`start_model`) and save it to ``output``.

    ``workers > 1`` or a ``scheduler`` address fans the logs out over Dask; ``progress`` shows
    a bar on stderr (serial runs). Raises ``SelfStabError`` or ``OSError`` for bad input.
    """
    config = config or LearnConfig()
    learned = start_model(params_file, model, spec)
    pushes_before = learned.pushes
    if workers > 1 or scheduler:
        from selfstab_ros.offline.fanout import learn_distributed
        learned, report = learn_distributed(logs, params_file, learned, config,
                                            workers=workers, scheduler=scheduler)
    else:
        bar = _progress(_count_messages(logs)) if progress else None
        try:
            learned, report = learn_logs(logs, params_file, learned, config,
                                         bar.update if bar is not None else None)
        finally:
            if bar is not None:
                bar.close()
    learned.metadata['learned_from'] = [str(p) for p in logs]
    path = learned.save(output)
    return LearnResult(learned, report, path, learned.pushes - pushes_before,
                       coverage(learned) if learned.changes.multi_label else None)


__all__ = ['LearnResult', 'learn', 'start_model']
