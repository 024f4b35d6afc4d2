"""A corrupt-input campaign (``selfstab fuzz [--count N] [--seed S]``) against ``selfstab replay``.

Writes a small recording per compression (zstd, lz4, none), makes N mutated copies of each
(bit flips, zero-filled runs, truncations, changed record opcodes, in turn) and runs
``selfstab replay FILE --info`` on every copy in this process. It prints how each kind ended,
with the exit code (``DAMAGED``: refused, exit 1; ``INCOMPLETE``: read, exit 0; a clean ``error``:
not MCAP, exit 2) and fails (exit 1) on a traceback or on a copy reported ``complete``. The suite
runs a bounded version (``test/selfstab_ros/recording/test_damage.py``). Pure: no rclpy (the
CDR is packed by hand).
"""
from __future__ import annotations

import contextlib
import io
import random
import struct
import tempfile
import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from selfstab_ros.recording.qos import QosProfile, dump_offered_qos
from selfstab_ros.recording.writer import McapWriter, WriterConfig

T0 = 1_700_000_000_000_000_000
KINDS = ('flip', 'zero', 'truncate', 'opcode')
_CDR_LE = b'\x00\x01\x00\x00'


def _int32(value: int) -> bytes:
    return _CDR_LE + struct.pack('<i', value)


def _string(text: str) -> bytes:
    data = text.encode('utf-8') + b'\x00'
    return _CDR_LE + struct.pack('<I', len(data)) + data


def base_recording(path: Path, compression: str, n: int = 206) -> bytes:
    """Write the recording the copies are made from (2 topics, several chunks); its bytes."""
    qos = dump_offered_qos([QosProfile('keep_last', 10)])
    w = McapWriter(path, WriterConfig(flush_interval=0.05, compression=compression))
    a = w.add_topic('/cmd', 'std_msgs/msg/Int32', offered_qos_profiles=qos)
    e = w.add_topic('/events', 'std_msgs/msg/String', offered_qos_profiles=qos)
    for i in range(n):
        t = T0 + i * 2_000_000
        w.write(a, _int32(i), t, t)
        w.write(e, _string(f'{{"seq": {i}, "kind": "x"}}'), t + 1, t)
    w.close()
    return path.read_bytes()


def record_starts(data: bytes) -> list[int]:
    """Byte offsets of the top-level records (from the magic to before the closing one)."""
    starts, pos = [], 8
    while pos + 9 <= len(data) - 8:
        starts.append(pos)
        pos += 9 + int.from_bytes(data[pos + 1:pos + 9], 'little')
    return starts


def mutations(data: bytes, n: int, seed: int) -> list[tuple[str, bytes]]:
    """``n`` seeded copies of ``data``, each different from it, the kinds in turn."""
    rng = random.Random(seed)
    starts = record_starts(data)
    out: list[tuple[str, bytes]] = []
    while len(out) < n:
        kind = KINDS[len(out) % len(KINDS)]
        b = bytearray(data)
        if kind == 'flip':
            at = rng.randrange(len(b))
            b[at] ^= 1 << rng.randrange(8)
        elif kind == 'zero':
            at = rng.randrange(len(b))
            size = len(b[at:at + rng.randint(1, 64)])
            b[at:at + size] = bytes(size)
        elif kind == 'truncate':
            b = b[:rng.randrange(len(b))]
        else:
            b[rng.choice(starts)] = rng.choice([0x00, 0x06 ^ 0x80, rng.randrange(256)])
        if bytes(b) != data:
            out.append((kind, bytes(b)))
    return out


#: ``replay_info(argv) -> exit code``: the ``selfstab replay`` entry, run with ``FILE --info``
ReplayInfo = Callable[[Sequence[str]], int]


def classify(path: Path, replay_info: ReplayInfo) -> tuple[str, int]:
    """Run ``replay --info`` on ``path``; return (status, exit code); raise on a traceback."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = replay_info([str(path), '--info'])
    if 'selfstab replay: error:' in err.getvalue() and not out.getvalue():
        return 'error', code
    return info_status(out.getvalue()), code


def info_status(text: str) -> str:
    """The status word of ``replay --info``'s output: ``complete``, ``INCOMPLETE``, ``DAMAGED``."""
    line = next((x for x in text.splitlines() if x.startswith('Status:')), 'Status: ?')
    return line.split(':', 1)[1].split()[0]


@dataclass(frozen=True)
class CampaignResult:
    """How the mutated copies ended: ``(kind, status, exit code) -> copies``, and the failures."""

    count: int
    seed: int
    tally: dict[tuple[str, str, int], int]
    failures: tuple[str, ...]
    seconds: float

    def to_text(self) -> str:
        """Return the campaign's report: totals, one line per outcome, each failure."""
        total = sum(self.tally.values()) + len(self.failures)
        lines = [f'{total} mutated copies ({self.count} per compression, seed {self.seed}) in '
                 f'{self.seconds:.1f} s']
        for (kind, status, code), n in sorted(self.tally.items()):
            lines.append(f'  {kind:9s} {status:10s} exit {code}: {n}')
        lines += [f'  FAILED {line}' for line in self.failures]
        lines.append('no traceback, no copy passed as complete' if not self.failures
                     else f'{len(self.failures)} FAILURES')
        return '\n'.join(lines)


def campaign(count: int, seed: int, replay_info: ReplayInfo) -> CampaignResult:
    """Run ``count`` mutated copies per compression through ``replay_info`` (see module)."""
    tally: Counter[tuple[str, str, int]] = Counter()
    bad: list[str] = []
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='selfstab_fuzz_') as tmp:
        d = Path(tmp)
        for compression in ('zstd', 'lz4', 'none'):
            data = base_recording(d / f'base_{compression}.mcap', compression)
            for k, (kind, copy) in enumerate(mutations(data, count, seed)):
                path = d / 'copy.mcap'
                path.write_bytes(copy)
                try:
                    status, code = classify(path, replay_info)
                except Exception as exc:  # noqa: BLE001 - what the campaign looks for
                    bad.append(f'{compression} {kind} #{k}: {type(exc).__name__}: {exc}')
                    continue
                tally[(kind, status, code)] += 1
                if status == 'complete' or (status == 'INCOMPLETE' and kind != 'truncate'):
                    bad.append(f'{compression} {kind} #{k}: reported {status}')
    return CampaignResult(count, seed, dict(tally), tuple(bad), time.perf_counter() - start)
