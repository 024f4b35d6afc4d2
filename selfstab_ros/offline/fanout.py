"""Learning and what-if over many logs on Dask: map one log to a result, reduce by merging.

Learning: each log is learned into an empty copy of the start model (its own arbiter, the
pairing restarting at the log's start, as in the serial run), and the partial models merge in
log order onto the start model. Serial learning (``selfstab_ros.offline.from_logs.learn_logs``,
and ``learn_logs_serial`` here, through the same map function in-process) does the same
arithmetic one log after the other, so they give identical models, bit for bit (Omega's counts
and mean-change sums, Psi in the same order). What-if: one summary per log.

The scheduler is a ``distributed.LocalCluster`` of worker processes bound to 127.0.0.1 (no
dashboard) unless ``scheduler`` names an existing cluster (``tcp://host:8786``), whose workers
must reach the log and params files by the same paths. Models travel as ``.npz`` bytes (the
package's own format, read with ``allow_pickle=False``) and reports as plain mappings.
"""
from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.model import SafetyModel
from selfstab_ros.offline.from_logs import (
    LearnConfig,
    LearnReport,
    empty_like,
    learn_log,
    merge_models,
)


def model_to_bytes(model: SafetyModel) -> bytes:
    """Return the model file's bytes."""
    with tempfile.TemporaryDirectory() as tmp:
        return model.save(Path(tmp) / 'model.npz').read_bytes()


def model_from_bytes(data: bytes) -> SafetyModel:
    """Load a model from its file's bytes."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / 'model.npz'
        path.write_bytes(data)
        return SafetyModel.load(path)


def learn_partial(log: str, params_file: str | None, start: bytes,
                  config: dict[str, Any]) -> tuple[bytes, dict[str, Any]]:
    """Map: learn one log into an empty copy of the start model; return (model bytes, report).

    ``params_file`` None: the log's recorded supervisor config.
    """
    model = empty_like(model_from_bytes(start))
    cfg = LearnConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in config.items()})
    report = learn_log(log, model, cfg, params_file)
    return model_to_bytes(model), asdict(report)


def reduce_partials(start: SafetyModel, partials: Sequence[SafetyModel],
                    reports: Sequence[LearnReport]) -> tuple[SafetyModel, LearnReport]:
    """Reduce: merge the partial models onto the start model, in log order; add the reports."""
    merged = merge_models([start, *partials])
    total = LearnReport()
    for r in reports:
        total = total.merge(r)
    return merged, total


def learn_logs_serial(logs: Sequence[str | os.PathLike[str]], params_file: str | None,
                      model: SafetyModel, config: LearnConfig) -> tuple[SafetyModel, LearnReport]:
    """The serial baseline: every log through :func:`learn_partial` in-process, then reduce."""
    start = model_to_bytes(model)
    results = [learn_partial(str(log), str(params_file) if params_file else None, start,
                             asdict(config))
               for log in logs]
    return reduce_partials(model, [model_from_bytes(b) for b, _ in results],
                           [LearnReport(**r) for _, r in results])


@contextmanager
def dask_client(workers: int = 2, scheduler: str | None = None) -> Iterator[Any]:
    """Yield a Dask client: of an existing cluster, or of local worker processes on 127.0.0.1.

    Raises:
        MissingExtra: Dask is not installed (the ``dask`` extra).
        ConfigError: the scheduler cannot be reached.

    """
    from selfstab_ros.extras import require
    distributed = require('distributed', 'the Dask fan-out (--workers, --scheduler)')
    Client, LocalCluster = distributed.Client, distributed.LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout='10s')
        except (OSError, TimeoutError) as exc:
            raise ConfigError(f'cannot reach the Dask scheduler {scheduler}: {exc}') from None
        try:
            yield client
        finally:
            client.close()
        return
    if workers < 1:
        raise ConfigError(f'workers must be >= 1, got {workers}')
    cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                           host='127.0.0.1', dashboard_address=None, silence_logs=40)
    client = Client(cluster)
    try:
        yield client
    finally:
        client.close()
        cluster.close()


def learn_on(client: Any, logs: Sequence[str | os.PathLike[str]], params_file: str | None,
             model: SafetyModel, config: LearnConfig) -> tuple[SafetyModel, LearnReport]:
    """Fan the logs out on ``client`` (one task per log); reduce in log order."""
    if config.as_deployed:
        raise ConfigError('--as-deployed learning decides with what was learned so far, so it '
                          'runs serially; drop --workers/--scheduler')
    start = model_to_bytes(model)
    futures = client.map(learn_partial, [str(p) for p in logs],
                         params_file=str(params_file) if params_file else None, start=start,
                         config=asdict(config),
                         pure=False)
    results = client.gather(futures)
    return reduce_partials(model, [model_from_bytes(b) for b, _ in results],
                           [LearnReport(**r) for _, r in results])


def learn_distributed(logs: Sequence[str | os.PathLike[str]], params_file: str | None,
                      model: SafetyModel, config: LearnConfig, *, workers: int = 2,
                      scheduler: str | None = None) -> tuple[SafetyModel, LearnReport]:
    """Learn the logs on Dask (local processes, or ``scheduler``); see the module docstring."""
    with dask_client(workers, scheduler) as client:
        return learn_on(client, logs, params_file, model, config)


def whatif_one(log: str, model: bytes | None, config: dict[str, Any]) -> dict[str, Any]:
    """Map: the what-if report of one log (``WhatIfResult.to_dict``).

    ``model`` None: the parameters' ``model_path``.
    """
    from selfstab_ros.offline.whatif import WhatIfConfig, run_what_if

    options = {k: tuple(v) if isinstance(v, list) else v for k, v in config.items()}
    loaded = model_from_bytes(model) if model is not None else None
    return dict(run_what_if(log, loaded, WhatIfConfig(**options)).to_dict())


def whatif_on(client: Any, logs: Sequence[str | os.PathLike[str]], model: SafetyModel | None,
              config: dict[str, Any]) -> list[dict[str, Any]]:
    """Fan what-if runs out on ``client``; return each log's report, in order."""
    futures = client.map(whatif_one, [str(p) for p in logs],
                         model=model_to_bytes(model) if model is not None else None,
                         config=config, pure=False)
    return list(client.gather(futures))


__all__ = ['dask_client', 'empty_like', 'learn_distributed', 'learn_logs_serial', 'learn_on',
           'learn_partial', 'reduce_partials', 'whatif_on', 'whatif_one']
