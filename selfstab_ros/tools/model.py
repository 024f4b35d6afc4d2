"""``selfstab model``: create a model from a spec file, describe a model, merge learned models.

    selfstab model init SPEC.yaml -o model.npz     an empty model (Omega and Psi empty)
    selfstab model info MODEL.npz                  regions, Omega (paper Table 1), |Psi|, coverage
    selfstab model merge A.npz B.npz ... -o C.npz  the models' Omega and Psi together

Exit 0 on success, 2 with one line on stderr for a bad spec, model or argument.
"""
from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from selfstab_ros.core.model import SafetyModel
from selfstab_ros.core.regions import Box, CellSet, Region
from selfstab_ros.core.spec import ModelSpec, load_spec
from selfstab_ros.offline.from_logs import merge_models

#: bins per bounded dimension when measuring how much of a continuous Z Psi covers
COVERAGE_BINS = 10


def describe_region(region: Region, names: Sequence[str]) -> str:
    """Return a one-line description of a region in the state's names."""
    if isinstance(region, Box):
        parts = [f'{_num(lo)} <= {n} <= {_num(hi)}' for n, lo, hi in
                 zip(names, region.low, region.high) if not (lo == -math.inf and hi == math.inf)]
        return 'box ' + (', '.join(parts) if parts else '(everything)')
    if isinstance(region, CellSet):
        arr = region.array
        return (f'{len(arr)} cells, ' + ', '.join(
            f'{n} {int(arr[:, i].min())}..{int(arr[:, i].max())}' for i, n in enumerate(names)))
    return repr(region)


def _num(x: float) -> str:
    return 'inf' if x == math.inf else '-inf' if x == -math.inf else f'{x:g}'


def coverage(model: SafetyModel) -> tuple[float | None, str]:
    """Return the share of Z that Psi covers, and how it was measured.

    Cells (a grid model: a cell set, or a bounded box with grid Sigma): the share of safe cells
    visited. A continuous box Z: the share of a ``COVERAGE_BINS``-per-dimension grid over Z
    (unbounded sides: Psi's own range) whose bins hold a safe visited state, jointly up to 3
    dimensions and per attribute beyond. None when Psi holds no safe state.
    """
    safe_states = model.safe_visited().states
    if len(safe_states) == 0:
        return None, 'no safe visited state'
    visited_cells = {tuple(int(v) for v in row) for row in np.round(safe_states)}
    if isinstance(model.safe, CellSet):
        return len(visited_cells & set(model.safe.cells)) / len(model.safe.cells), \
            'safe cells visited'
    if not isinstance(model.safe, Box):
        return None, 'not measured for this region type'
    if model.changes.to_dict().get('type') == 'grid' and model.safe.bounded:
        sizes = [math.floor(hi) - math.ceil(lo) + 1 for lo, hi in
                 zip(model.safe.low, model.safe.high)]
        return len(visited_cells) / float(np.prod(sizes)), 'safe cells visited'
    low = np.where(np.isfinite(model.safe.low), model.safe.low, safe_states.min(axis=0))
    high = np.where(np.isfinite(model.safe.high), model.safe.high, safe_states.max(axis=0))
    width = np.where(high > low, high - low, 1.0)
    bins = np.clip(((safe_states - low) / width * COVERAGE_BINS).astype(np.int64), 0,
                   COVERAGE_BINS - 1)
    if model.dim <= 3:
        occupied = len({tuple(row) for row in bins.tolist()})
        return occupied / COVERAGE_BINS ** model.dim, \
            f'bins of a {COVERAGE_BINS}^{model.dim} grid over Z'
    per = [len(set(bins[:, i].tolist())) / COVERAGE_BINS for i in range(model.dim)]
    detail = ', '.join(f'{n} {100 * v:.0f}%' for n, v in zip(model.state_names, per))
    return float(np.mean(per)), f'mean over attributes of {COVERAGE_BINS} bins each: {detail}'


def info_text(model: SafetyModel, path: str = '') -> str:
    """Return the ``selfstab model info`` report."""
    names = model.state_names
    omega = model.omega
    lines = [f'model {path}' if path else 'model',
             f'  state ({model.dim}): {", ".join(names)}',
             f'  actions ({len(model.actions)}): {", ".join(model.actions)}',
             f'  L (legitimate): {describe_region(model.legitimate, names)}',
             f'  Z (safe): {describe_region(model.safe, names)}',
             f'  metric: {model.metric.name}'
             + (f', weights {list(model.metric.weights)}' if model.metric.weights else ''),
             f'  Sigma: {model.changes.to_dict().get("type")} ({len(model.changes.labels)} '
             f'classes)' + _sigma_detail(model)]
    total = int(omega.transitions.sum())
    lines.append(f'  Omega: {total} transitions ('
                 + ', '.join(f'{a} {int(n)}' for a, n in zip(model.actions, omega.transitions))
                 + f'); unclassified {omega.unclassified}')
    lines.append('')
    lines.append(omega.table())
    lines.append('')
    if total:
        lines.append('most likely change per action, P(sigma | a):')
        probs = omega.probabilities()
        for a, name in enumerate(model.actions):
            if omega.transitions[a] == 0:
                lines.append(f'  {name}: never seen')
                continue
            j = int(np.argmax(probs[a]))
            lines.append(f'  {name}: {model.changes.labels[j]} ({probs[a, j]:.3f})')
    safe_n = len(model.safe_visited())
    lines.append(f'|Psi|: {len(model.visited)} visited states, {safe_n} of them safe '
                 '(stabilization targets)')
    share, how = coverage(model)
    lines.append('coverage of Z by Psi: ' + ('-' if share is None else f'{100 * share:.1f}%')
                 + f' ({how})')
    achievable = omega.achievable()
    missing = [lab for lab, ok in zip(model.changes.labels, achievable) if not ok]
    lines.append(f'state changes Omega can induce: {int(achievable.sum())} of '
                 f'{len(achievable)}' + (f' (never seen: {", ".join(missing)})' if missing
                                         else ''))
    store = model.transitions
    lines.append(f'recorded transitions: {len(store)} kept of {store.seen} seen (capacity '
                 f'{store.capacity})')
    bounds = model.visited.params()
    lines.append(f'Psi bounds: capacity {bounds["capacity"] or "none"}, cell size '
                 f'{bounds["cell_size"] or "none"}, deduplicate {bounds["deduplicate"]}')
    spec = model.spec
    if isinstance(spec, dict) and spec.get('quantization'):
        q = spec['quantization']
        lines.append(f'quantization (set state_cell_size/state_origin to match): {q}')
    return '\n'.join(lines)


def _sigma_detail(model: SafetyModel) -> str:
    d = model.changes.to_dict()
    if d.get('type') == 'sign':
        return f', dead band {d["dead_band"]}'
    return ''


def init_text(spec: ModelSpec, written: Path) -> str:
    """Return what ``selfstab model init`` prints about the empty model it wrote."""
    lines = [f'wrote {written}: empty model of {spec.dim} states ({", ".join(spec.state_names)}),'
             f' actions {", ".join(spec.actions)}; learn into it with selfstab learn']
    if spec.quantization is not None:
        lines.append(f'  the supervisor quantizes: state_cell_size '
                     f'{list(spec.quantization.cell_size)},'
                     f' state_origin {list(spec.quantization.origin)}')
    return '\n'.join(lines)


def init_model(spec_path: str, output: str | os.PathLike[str]) -> tuple[ModelSpec, Path]:
    """Write the empty model of the spec file ``spec_path`` to ``output``; return both."""
    spec = load_spec(spec_path)
    return spec, spec.build_model().save(output)


def merge_files(paths: Sequence[str], output: str | os.PathLike[str]) -> tuple[SafetyModel, Path]:
    """Merge the models in ``paths`` (in this order) and save the result to ``output``."""
    merged = merge_models([SafetyModel.load(p) for p in paths])
    return merged, merged.save(output)
