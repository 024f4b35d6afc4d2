"""A trained MLP policy for numpy inference, saved as a small ``.npz`` without pickle.

File layout (``core/npzfile.py``): a JSON header (format name, version, layer count, state
dimension, actions, metadata) stored as a uint8 array ``header``, and float arrays
``w0, b0, w1, b1, ...``; read back without pickle, sizes checked before allocating, and checked
(shapes chain, values finite) before use.
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from selfstab_ros.core.errors import ConfigError
from selfstab_ros.core.npzfile import NpzReader, read_npz, write_npz
from selfstab_ros.core.validation import as_state, as_states

FloatArray = NDArray[np.float64]

FORMAT_NAME = 'selfstab-mlp-policy'
FORMAT_VERSION = 1
#: the most layers a policy file may declare.
MAX_LAYERS = 64


class MlpPolicy:
    """Greedy policy ``argmax_a Q(s, a)`` of a ReLU MLP."""

    def __init__(self, layers: Sequence[tuple[Any, Any]], *, actions: Sequence[str] = (),
                 metadata: dict[str, Any] | None = None) -> None:
        """Wrap ``(W, b)`` layers; they are copied, validated and made read-only."""
        if len(layers) == 0:
            raise ConfigError('an MLP policy needs at least one layer')
        checked: list[tuple[FloatArray, FloatArray]] = []
        width: int | None = None
        for i, (w, b) in enumerate(layers):
            w = np.array(w, dtype=np.float64)
            b = np.array(b, dtype=np.float64)
            if w.ndim != 2 or b.ndim != 1 or b.shape[0] != w.shape[1]:
                raise ConfigError(f'layer {i}: weight {w.shape} and bias {b.shape} do not fit')
            if width is not None and w.shape[0] != width:
                raise ConfigError(f'layer {i} takes {w.shape[0]} inputs but gets {width}')
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
                raise ConfigError(f'layer {i} holds non-finite values')
            w.flags.writeable = False
            b.flags.writeable = False
            checked.append((w, b))
            width = w.shape[1]
        self.layers = tuple(checked)
        self.state_dim = int(checked[0][0].shape[0])
        self.n_actions = int(checked[-1][0].shape[1])
        names = tuple(str(a) for a in actions) or tuple(str(i) for i in range(self.n_actions))
        if len(names) != self.n_actions:
            raise ConfigError(f'{len(names)} action names for {self.n_actions} outputs')
        self.actions = names
        self.metadata = dict(metadata or {})

    def q_values(self, state: Any) -> FloatArray:
        """Return Q(state, .) for one state."""
        return self.q_values_many(as_state(state, self.state_dim)[None, :])[0]

    def q_values_many(self, states: Any) -> FloatArray:
        """Return Q for an (n, state_dim) batch."""
        h = as_states(states, self.state_dim)
        last = len(self.layers) - 1
        for i, (w, b) in enumerate(self.layers):
            h = h @ w + b
            if i < last:
                h = np.maximum(h, 0.0)
        return h

    def action(self, state: Any) -> int:
        """Return the greedy action index for one state (ties to the lower index)."""
        return int(np.argmax(self.q_values(state)))

    def __call__(self, state: Any) -> int:
        """Same as :meth:`action`, so a policy is a plain ``state -> action`` callable."""
        return self.action(state)

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the policy to ``path`` atomically; return the path."""
        header = {'format': FORMAT_NAME, 'version': FORMAT_VERSION,
                  'layers': len(self.layers), 'state_dim': self.state_dim,
                  'actions': list(self.actions), 'activation': 'relu',
                  'metadata': self.metadata}
        arrays: dict[str, Any] = {}
        for i, (w, b) in enumerate(self.layers):
            # float32 halves the file; Q-values differ by ~1e-6, the argmax practically never.
            arrays[f'w{i}'] = w.astype(np.float32)
            arrays[f'b{i}'] = b.astype(np.float32)
        return write_npz(path, header, arrays, what='policy')

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> MlpPolicy:
        """Read a policy written by :meth:`save`.

        Raises:
            ModelFormatError: the file is missing, not a policy file, corrupt, truncated, of
                another version, or its arrays do not form a valid network.

        """
        def build(reader: NpzReader) -> MlpPolicy:
            header = reader.header(FORMAT_NAME, (FORMAT_VERSION,))
            n = header.get('layers')
            if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_LAYERS:
                raise reader.fail(f'bad layer count {n!r}')
            reader.require(k for i in range(n) for k in (f'w{i}', f'b{i}'))
            layers = [(reader.read(f'w{i}', 'f'), reader.read(f'b{i}', 'f')) for i in range(n)]
            try:
                policy = cls(layers, actions=[str(a) for a in header.get('actions', [])],
                             metadata=dict(header.get('metadata') or {}))
            except (ConfigError, TypeError, ValueError) as exc:
                raise reader.fail(f'invalid network: {exc}') from None
            if policy.state_dim != header.get('state_dim'):
                raise reader.fail(f'header says state_dim {header.get("state_dim")!r}, '
                                  f'the network takes {policy.state_dim}')
            return policy

        return read_npz(path, 'policy', build)
