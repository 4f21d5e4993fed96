"""``activevital info FILE.mcap ...``: what a recording holds, per key, like ``ros2 bag info``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from activevital.common.recording import key_statistics


def _size(n: float) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    return f"{n:.1f} GiB"


def format_info(stats: dict) -> str:
    """The human-readable table of :func:`~activevital.common.recording.key_statistics`."""
    lines = [
        f"file:      {stats['path']}",
        f"profile:   {stats['profile'] or '-'}",
        f"size:      {_size(stats['file_bytes'])}"
        + (f"  ({_size(stats['file_bytes_per_s'])}/s)" if stats["file_bytes_per_s"] else ""),
        f"duration:  {stats['duration_s']:.3f} s recorded; sensor time {stats['sensor_start_ns'] / 1e9:.3f} .. "
        f"{stats['sensor_end_ns'] / 1e9:.3f} s ({stats['sensor_duration_s']:.3f} s)",
        f"messages:  {stats['messages']}",
    ]
    if stats.get("damaged"):
        lines.append(
            f"damaged:   {stats['damaged']} (counted up to there; try `activevital recover {stats['path']}`)"
        )
    width = max((len(k) for k in stats["keys"]), default=3)
    lines.append(
        f"{'key':<{width}}  {'type':<32} {'encoding':<16} {'count':>8} {'rate':>9} {'sensor':>9} {'size':>10} "
        f"{'size/s':>11}"
    )
    for topic, k in stats["keys"].items():
        rate = f"{k['rate_hz']:.2f} Hz" if k["rate_hz"] is not None else "-"
        sensor = f"{k['sensor_rate_hz']:.2f} Hz" if k.get("sensor_rate_hz") is not None else "-"
        per_s = f"{_size(k['payload_bytes_per_s'])}/s" if k["payload_bytes_per_s"] is not None else "-"
        lines.append(
            f"{topic:<{width}}  {k['schema'] or '-':<32} {k['message_encoding']:<16} {k['messages']:>8} "
            f"{rate:>9} {sensor:>9} {_size(k['payload_bytes']):>10} {per_s:>11}"
        )
    lines.append(
        "rate: as recorded (log time); sensor: by the messages' own stamps, which a lock-step or faster "
        "than real time run advances at its own pace; size per key: payload bytes before the file's chunk "
        "compression"
    )
    return "\n".join(lines)


def recording_info(paths: list[Path], as_json: bool = False) -> int:
    """Print the statistics of every file (a table, or one JSON object per line with ``as_json``).

    A damaged file (cut short, torn) is counted up to the damage and said so (in the table, or on
    stderr beside the JSON); the exit code stays 0, since what it holds was printed.
    """
    for i, path in enumerate(paths):
        stats = key_statistics(path, progress=not as_json)
        if as_json:
            print(json.dumps(stats))
            if stats.get("damaged"):
                print(
                    f"activevital: warning: info: {path}: damaged: {stats['damaged']}; "
                    f"try `activevital recover {path}`",
                    file=sys.stderr,
                )
        else:
            if i:
                print()
            print(format_info(stats))
    return 0
