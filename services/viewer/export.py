"""``activevital export --foxglove IN.mcap OUT.mcap``: a recording rewritten in Foxglove's own schemas.

Every message of the recording goes through the live view's mapper
(:class:`~activevital.services.viewer.mapping.FoxgloveMapper`) and the SDK's MCAP writer, so the file
opens in Foxglove with images, plots and 3-D; log times are the recording's. The output is written
beside its final name and renamed only when complete: an error leaves nothing half-written.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

from activevital.common.errors import ActiveVitalError, ConfigError, RecordingError
from activevital.common.keys import ROOT
from activevital.common.recording import check_schemas, read_recording, summary
from activevital.services.viewer.channels import FoxgloveChannels
from activevital.services.viewer.mapping import FoxgloveMapper


def export_foxglove(
    source: Path, output: Path, overwrite: bool = False, progress: bool = True
) -> dict[str, Any]:
    """Write ``output`` from the recording ``source``; returns per-topic message counts.

    Raises
    ------
    RecordingError
        ``source`` is not a readable ActiveVital recording, or ``output`` cannot be written.
    ConfigError
        ``output`` exists (without ``overwrite``) or is the source itself.
    """
    import foxglove

    source, output = Path(source), Path(output)
    info = summary(source)
    check_schemas(source, info["channels"])
    if output.resolve() == source.resolve():
        raise ConfigError(f"{output}: the export would overwrite its own source")
    if output.exists() and not overwrite:
        raise ConfigError(f"{output} exists; remove it or pass --force")
    partial = output.with_name(output.name + ".partial")
    partial.unlink(missing_ok=True)
    context = foxglove.Context()
    mapper = FoxgloveMapper()
    channels = FoxgloveChannels(context)
    skipped = 0
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=info["messages"], unit="msg", desc=f"export {source.name}", file=sys.stderr, disable=None
        )
    try:
        try:
            writer = foxglove.open_mcap(partial, allow_overwrite=True, context=context)
        except Exception as exc:  # the SDK raises its own error type for an unwritable path
            raise RecordingError(f"{output}: cannot create the export ({exc})") from None
        try:
            for recorded in read_recording(source):
                if bar is not None:
                    bar.update(1)
                parts = recorded.key.split("/", 2)
                if len(parts) != 3 or parts[0] != ROOT:
                    continue
                try:
                    message = recorded.decode()
                    converted = mapper.convert(parts[2], message)
                except (ActiveVitalError, ValueError, IndexError):
                    skipped += 1  # a corrupt or undrawable sample in the recording: the rest still exports
                    continue
                for topic, out in converted:
                    channels.log(topic, out, recorded.log_time_ns)
        finally:
            writer.close()
        os.replace(partial, output)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    finally:
        if bar is not None:
            bar.close()
    return {
        "input": str(source),
        "output": str(output),
        "bytes": output.stat().st_size,
        "topics": dict(sorted(channels.logged.items())),
        "skipped": skipped,
    }
