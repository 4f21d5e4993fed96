"""Slow-time I/Q recordings (CSV, NumPy, MATLAB) -> :class:`SlowTimeIQ` blocks, for ``activevital import iq``.

A slow-time recording is the complex chest signal itself, one I/Q sample per sample period, as
continuous-wave, six-port and Doppler radars deliver it and as most public vital-sign datasets store it.
The sample rate is never guessed: it comes from ``--fs`` or from a JSON sidecar next to the file
(``FILE.json`` or ``FILE.EXT.json``, keys ``sample_rate_hz``, ``columns``, ``time_column``,
``carrier_frequency_hz``, ``format``). Nothing here touches the bus or MCAP.
"""

from __future__ import annotations

import csv
import json
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, Literal

import numpy as np

from activevital.common.errors import ConfigError, DriverError
from activevital.common.messages import Header, SlowTimeIQ

SlowTimeFormat = Literal["csv", "npy", "mat"]
FORMATS: tuple[str, ...] = ("csv", "npy", "mat")
LIVE_FORMAT = "cf32"  # interleaved little-endian float32 I, Q: what live sources stream
DEFAULT_CARRIER_HZ = 60e9
MAX_SAMPLE_RATE_HZ = 1e6  # SlowTimeIQ.sample_rate_hz's bound
# the sample rate a slow-time file's own time column may disagree with --fs before it is refused
_RATE_TOLERANCE = 0.05


@dataclass
class SlowTimeRecording:
    """A whole slow-time recording in memory.

    Attributes
    ----------
    iq : numpy.ndarray
        complex128, shape (samples,): I + jQ [ADC units].
    sample_rate_hz : float
        [Hz] slow-time sample rate (after any resampling).
    carrier_frequency_hz : float
        [Hz] radar carrier (sets the wavelength; rates do not depend on it).
    model : str
        Source description written into every block.
    range_m, range_bin : float or None, int or None
        [m], [-] chest range and bin when the source knows them.
    """

    iq: np.ndarray
    sample_rate_hz: float
    carrier_frequency_hz: float = DEFAULT_CARRIER_HZ
    model: str = "slow-time file"
    range_m: float | None = None
    range_bin: int | None = None

    @property
    def duration_s(self) -> float:
        """[s] samples / sample rate."""
        return self.iq.size / self.sample_rate_hz


def read_sidecar(path: Path) -> dict[str, Any]:
    """The JSON sidecar of ``path`` (``NAME.json`` or ``NAME.EXT.json``), or ``{}`` when there is none."""
    for candidate in (path.with_suffix(".json"), path.with_name(path.name + ".json")):
        if candidate != path and candidate.is_file():
            try:
                value = json.loads(candidate.read_text())
            except (OSError, ValueError) as exc:
                raise ConfigError(f"{candidate}: not a readable JSON sidecar ({exc})") from None
            if not isinstance(value, dict):
                raise ConfigError(f"{candidate}: a sidecar must be a JSON object")
            return value
    return {}


def read_slowtime(
    path: str | Path,
    *,
    fmt: str | None = None,
    sample_rate_hz: float | None = None,
    columns: Sequence[str] | None = None,
    time_column: str | None = None,
    carrier_frequency_hz: float | None = None,
    resample_hz: float | None = None,
    range_m: float | None = None,
    range_bin: int | None = None,
) -> SlowTimeRecording:
    """Read a slow-time I/Q file.

    Parameters
    ----------
    path
        The CSV, ``.npy`` or ``.mat`` file.
    fmt
        ``"csv"``, ``"npy"`` or ``"mat"``; default from the sidecar, else the file's suffix.
    sample_rate_hz
        [Hz] slow-time sample rate; default the sidecar's ``sample_rate_hz``. Required.
    columns
        CSV: the I and Q columns (header names or 0-based indices); ``.mat``: the I and Q variable
        names, or one complex variable; ``.npy``: the I and Q column indices of a real (N, K) array.
        Default: the sidecar's, else the layout of the radarmimo course GUI export (columns 1 and 3,
        ``... [I]_y`` and ``... [Q]_y``), columns named ``I`` and ``Q``, or the only two columns.
    time_column
        CSV: a column of time stamps [s]; when given (or found in the radarmimo layout) the sample rate
        it implies, ``(N - 1) / (t_last - t_first)``, must agree with ``sample_rate_hz`` within 5 %.
    carrier_frequency_hz
        [Hz] default the sidecar's, else 60 GHz.
    resample_hz
        [Hz] resample (polyphase, anti-aliased) to this rate, e.g. a 2 kHz CW radar to 20 Hz.
    range_m, range_bin
        The chest range [m] and bin, when known.

    Raises
    ------
    ConfigError
        No sample rate, an unknown format or column, a bad option.
    DriverError
        A missing or unreadable file, a non-numeric cell, a file whose time column disagrees with the
        sample rate, fewer than 2 samples.
    """
    p = Path(path)
    if not p.is_file():
        raise DriverError(f"{p}: slow-time file not found")
    sidecar = read_sidecar(p)
    fmt = fmt or sidecar.get("format") or p.suffix.lstrip(".").lower()
    if fmt not in FORMATS:
        raise ConfigError(f"{p}: format {fmt!r}: expected one of {', '.join(FORMATS)} (--format)")
    fs = sample_rate_hz if sample_rate_hz is not None else sidecar.get("sample_rate_hz")
    if fs is None:
        raise ConfigError(
            f"{p}: the sample rate is missing: give --fs HZ or a sidecar {p.with_suffix('.json').name} "
            'with {"sample_rate_hz": ...}'
        )
    fs = _positive(p, "sample rate", fs)
    if fs > MAX_SAMPLE_RATE_HZ or (resample_hz is not None and float(resample_hz) > MAX_SAMPLE_RATE_HZ):
        raise ConfigError(f"{p}: a slow-time sample rate above {MAX_SAMPLE_RATE_HZ:g} Hz is not slow time")
    columns = list(columns) if columns else sidecar.get("columns")
    time_column = time_column if time_column is not None else sidecar.get("time_column")
    carrier = (
        carrier_frequency_hz if carrier_frequency_hz is not None else sidecar.get("carrier_frequency_hz")
    )
    carrier = DEFAULT_CARRIER_HZ if carrier is None else _positive(p, "carrier frequency", carrier)
    if carrier <= 1e9:
        raise ConfigError(f"{p}: carrier frequency {carrier} Hz: expected a radar carrier above 1 GHz")
    if fmt == "csv":
        iq, times = _read_csv(p, columns, time_column)
        if times is not None and times.size >= 2:
            span = float(times[-1] - times[0])
            implied = (times.size - 1) / span if span > 0 else math.inf
            if abs(implied - fs) > _RATE_TOLERANCE * fs:
                raise DriverError(
                    f"{p}: the time column implies {implied:.3g} Hz but the sample rate is {fs:g} Hz "
                    "(check --fs)"
                )
    elif fmt == "npy":
        iq = _read_npy(p, columns)
    else:
        iq = _read_mat(p, columns)
    if iq.size < 2:
        raise DriverError(f"{p}: fewer than 2 slow-time samples")
    if not np.isfinite(iq).all():
        bad = int(np.flatnonzero(~np.isfinite(iq))[0])
        raise DriverError(f"{p}: sample {bad} is NaN or infinite")
    if resample_hz is not None:
        iq, fs = resample(iq, fs, _positive(p, "resample rate", resample_hz)), float(resample_hz)
    return SlowTimeRecording(
        iq=iq.astype(np.complex128),
        sample_rate_hz=float(fs),
        carrier_frequency_hz=float(carrier),
        model=str(sidecar.get("model", f"{fmt} slow-time file")),
        range_m=range_m if range_m is not None else sidecar.get("range_m"),
        range_bin=range_bin if range_bin is not None else sidecar.get("range_bin"),
    )


def resample(iq: np.ndarray, fs_hz: float, target_hz: float) -> np.ndarray:
    """``iq`` resampled from ``fs_hz`` to ``target_hz`` by a polyphase anti-aliasing filter.

    The ratio is approximated by a fraction with a denominator up to 1000 (exact for integer rates).
    """
    from scipy.signal import resample_poly

    if target_hz == fs_hz:
        return iq
    ratio = Fraction(target_hz / fs_hz).limit_denominator(1000)
    if ratio.numerator < 1:
        raise ConfigError(f"cannot resample {fs_hz} Hz to {target_hz} Hz")
    return resample_poly(iq, ratio.numerator, ratio.denominator)


def slowtime_blocks(
    recording: SlowTimeRecording, *, radar_id: str = "radar0", block_s: float = 0.1, start_ns: int = 0
) -> Iterator[SlowTimeIQ]:
    """The recording as :class:`SlowTimeIQ` blocks of ``block_s`` [s]; sample k is at
    ``start_ns + round(k * 1e9 / fs)``."""
    fs = recording.sample_rate_hz
    size = max(1, round(block_s * fs))
    iq = recording.iq.astype(np.complex64)
    for seq, first in enumerate(range(0, iq.size, size)):
        yield SlowTimeIQ(
            header=Header(stamp_ns=start_ns + round(first * 1e9 / fs), frame_id="radar", seq=seq),
            radar_id=radar_id,
            model=recording.model,
            carrier_frequency_hz=recording.carrier_frequency_hz,
            sample_rate_hz=fs,
            first_index=first,
            iq=iq[first : first + size],
            range_m=recording.range_m,
            range_bin=recording.range_bin,
        )


# ----------------------------------------------------------------------------------------------- readers


def _positive(path: Path, what: str, value: Any) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: {what} {value!r} is not a number") from None
    if not (math.isfinite(number) and number > 0):
        raise ConfigError(f"{path}: {what} must be a positive number, got {value!r}")
    return number


def column_index(path: Path, header: list[str] | None, width: int, name: str | int) -> int:
    """The 0-based index of column ``name`` (a header name, or an index), or ConfigError naming the file."""
    text = str(name).strip()
    if header is not None and text in header:
        return header.index(text)
    if header is not None:
        lowered = [h.strip().lower() for h in header]
        if text.lower() in lowered:
            return lowered.index(text.lower())
    if text.lstrip("-").isdigit():
        index = int(text)
        if 0 <= index < width:
            return index
    known = ", ".join(repr(h) for h in header) if header else f"0..{width - 1}"
    raise ConfigError(f"{path}: unknown column {text!r}; the file has {known}")


def read_csv_table(path: Path) -> tuple[list[str] | None, list[list[str]], int]:
    """Rows of a CSV file: (header or None, data rows, line number of the first data row).

    Leading lines that start with ``#`` are comments; the first row after them is a header when any
    of its cells is not a number.
    """
    try:
        with open(path, newline="") as f:
            rows = [row for row in csv.reader(f)]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DriverError(f"{path}: not a readable CSV file ({exc})") from None
    header: list[str] | None = None
    first_line = 1
    while rows and rows[0] and rows[0][0].lstrip().startswith("#"):  # leading comment lines
        rows = rows[1:]
        first_line += 1
    if rows and any(not _is_number(cell) for cell in rows[0] if cell.strip()):
        header = [cell.strip() for cell in rows[0]]
        rows = rows[1:]
        first_line += 1
    return header, rows, first_line


def numeric_column(path: Path, rows: list[list[str]], index: int, first_line: int, name: str) -> np.ndarray:
    """Column ``index`` of ``rows`` as float64; DriverError naming the line of a non-numeric cell."""
    values = np.empty(len(rows), dtype=np.float64)
    for k, row in enumerate(rows):
        cell = row[index].strip() if index < len(row) else ""
        try:
            values[k] = float(cell)
        except ValueError:
            shown = repr(cell) if cell else "an empty cell"
            raise DriverError(f"{path}:{first_line + k}: column {name!r}: {shown} is not a number") from None
    return values


@dataclass
class CsvTable:
    """A numeric CSV file: its header (or None), the line of its first data row and its columns.

    Numeric files are parsed by numpy in one pass; a file numpy refuses (a ragged row, a cell that is
    not a number) is read row by row, so that the error names the line and the column.
    """

    path: Path
    header: list[str] | None
    first_line: int
    width: int
    rows: int
    _array: np.ndarray | None = None
    _cells: list[list[str]] | None = None

    def label(self, index: int) -> str:
        """The header name of column ``index`` (its index when there is no header)."""
        return self.header[index] if self.header is not None and index < len(self.header) else str(index)

    def column_index(self, name: str | int) -> int:
        """The index of column ``name`` (header name, case-insensitive, or 0-based index)."""
        return column_index(self.path, self.header, self.width, name)

    def column(self, index: int) -> np.ndarray:
        """Column ``index`` as float64 (DriverError naming the line of a non-numeric cell)."""
        if self._array is not None:
            return self._array[:, index].copy()
        assert self._cells is not None
        return numeric_column(self.path, self._cells, index, self.first_line, self.label(index))


def read_csv(path: Path) -> CsvTable:
    """A CSV file as a :class:`CsvTable` (blank lines and leading ``#`` lines skipped)."""
    import warnings

    try:
        with open(path, newline="") as f:
            line_no = 0
            first: list[str] | None = None
            for line in f:
                line_no += 1
                if line.strip() and not line.lstrip().startswith("#"):
                    first = next(csv.reader([line]))
                    break
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise DriverError(f"{path}: not a readable CSV file ({exc})") from None
    header = None
    data_line = line_no
    if first is not None and any(not _is_number(cell) for cell in first if cell.strip()):
        header = [cell.strip() for cell in first]
        data_line = line_no + 1
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an empty table is reported below, not warned about
            array = np.loadtxt(path, delimiter=",", skiprows=data_line - 1, comments="#", ndmin=2)
        return CsvTable(path, header, data_line, array.shape[1], array.shape[0], _array=array)
    except (ValueError, UnicodeDecodeError):
        pass  # a cell numpy cannot parse, or ragged rows: read it row by row below
    header, rows, first_line = read_csv_table(path)
    rows = [row for row in rows if any(cell.strip() for cell in row)]
    width = max((len(row) for row in rows), default=0)
    return CsvTable(path, header, first_line, width, len(rows), _cells=rows)


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _read_csv(
    path: Path, columns: Sequence[str] | None, time_column: str | None
) -> tuple[np.ndarray, np.ndarray | None]:
    table = read_csv(path)
    header = table.header
    if table.rows == 0:
        raise DriverError(f"{path}: no data rows")
    if isinstance(columns, str):
        columns = columns.split(",")
    if columns:
        if len(columns) != 2:
            raise ConfigError(f"{path}: --columns needs the I and Q columns, e.g. --columns I,Q")
        i_col, q_col = table.column_index(columns[0]), table.column_index(columns[1])
    elif (
        header is not None
        and len(header) >= 4
        and header[1].endswith("[I]_y")
        and header[3].endswith("[Q]_y")
    ):
        # the radarmimo course GUI export: (x, y) pairs, x the wall-clock stamp of each sample
        i_col, q_col = 1, 3
        time_column = header[0] if time_column is None else time_column
    elif header is not None and {"i", "q"} <= {h.lower() for h in header}:
        lowered = [h.lower() for h in header]
        i_col, q_col = lowered.index("i"), lowered.index("q")
    elif table.width == 2:
        i_col, q_col = 0, 1
    else:
        known = ", ".join(repr(h) for h in header) if header else f"{table.width} unnamed columns"
        raise ConfigError(f"{path}: name the I and Q columns with --columns I,Q (the file has {known})")
    iq = table.column(i_col) + 1j * table.column(q_col)
    times = table.column(table.column_index(time_column)) if time_column is not None else None
    return iq, times


NPY_MAGIC = b"\x93NUMPY"


def _read_npy(path: Path, columns: Sequence[str] | None) -> np.ndarray:
    try:
        with open(path, "rb") as f:
            magic = f.read(len(NPY_MAGIC))
    except OSError as exc:
        raise DriverError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if magic != NPY_MAGIC:
        # np.load would take it for a pickle, or raise EOFError on an empty file
        what = "an empty file" if not magic else "it does not start with NumPy's .npy magic"
        raise DriverError(f"{path}: not a NumPy .npy file (format npy): {what}")
    try:
        array = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as exc:
        raise DriverError(f"{path}: not a readable NumPy .npy file (format npy): {exc}") from None
    if np.iscomplexobj(array) and array.ndim == 1:
        return array.astype(np.complex128)
    if array.ndim == 2 and array.dtype.kind in "iuf":
        width = array.shape[1]
        i_col, q_col = (0, 1) if not columns else (column_index(path, None, width, c) for c in columns[:2])
        if width < 2 and not columns:
            raise DriverError(f"{path}: a real array needs I and Q columns, got shape {array.shape}")
        return array[:, i_col].astype(np.float64) + 1j * array[:, q_col].astype(np.float64)
    raise DriverError(
        f"{path}: expected a 1-D complex array or a real (samples, 2) I/Q array, got {array.dtype} {array.shape}"
    )


def load_mat(path: Path) -> dict[str, Any]:
    """The variables of a MATLAB v4-v7 file (scipy), or DriverError (v7.3 HDF5 files name the fix)."""
    import struct
    import zlib

    import scipy.io
    from scipy.io.matlab import MatReadError

    # scipy's reader fails on a short or foreign file with whichever error its parse hits first
    unreadable = (
        OSError,
        ValueError,
        TypeError,
        IndexError,
        EOFError,
        MatReadError,
        struct.error,
        zlib.error,
    )
    try:
        return scipy.io.loadmat(path)
    except NotImplementedError:
        raise DriverError(
            f"{path}: a MATLAB v7.3 (HDF5) file; save it as v7 (save(..., '-v7')) to import it"
        ) from None
    except unreadable as exc:
        reason = str(exc) or type(exc).__name__
        raise DriverError(f"{path}: not a readable MATLAB .mat file (format mat): {reason}") from None


def mat_vector(path: Path, variables: dict[str, Any], name: str) -> np.ndarray:
    """Variable ``name`` of a .mat file as a 1-D array (MATLAB keeps vectors as N x 1 matrices)."""
    if name not in variables:
        known = ", ".join(sorted(k for k in variables if not k.startswith("__")))
        raise ConfigError(f"{path}: unknown variable {name!r}; the file has {known}")
    value = np.asarray(variables[name])
    if value.dtype.kind not in "iufc" or value.size == 0 or max(value.shape) != value.size:
        raise DriverError(f"{path}: variable {name!r} is not a numeric vector (shape {value.shape})")
    return value.reshape(-1)


def mat_scalar(path: Path, variables: dict[str, Any], name: str) -> float:
    """A numeric scalar variable of a .mat file (e.g. a sample rate)."""
    value = mat_vector(path, variables, name)
    if value.size != 1:
        raise DriverError(f"{path}: variable {name!r} should be a scalar, has {value.size} values")
    return float(np.real(value[0]))


def _read_mat(path: Path, columns: Sequence[str] | None) -> np.ndarray:
    variables = load_mat(path)
    names = list(columns) if columns else [n for n in ("radar_i", "radar_q") if n in variables]
    if len(names) == 1:
        value = mat_vector(path, variables, names[0])
        if not np.iscomplexobj(value):
            raise DriverError(f"{path}: variable {names[0]!r} is real; name the I and Q variables")
        return value.astype(np.complex128)
    if len(names) != 2:
        known = ", ".join(sorted(k for k in variables if not k.startswith("__")))
        raise ConfigError(f"{path}: name the I and Q variables with --columns I,Q (the file has {known})")
    i_values = mat_vector(path, variables, names[0]).astype(np.float64)
    q_values = mat_vector(path, variables, names[1]).astype(np.float64)
    if i_values.size != q_values.size:
        raise DriverError(f"{path}: {names[0]} has {i_values.size} samples, {names[1]} {q_values.size}")
    return i_values + 1j * q_values


# ---------------------------------------------------------------------------------------- live streams


def is_live_source(path: str | Path) -> bool:
    """True for standard input (``-``), a FIFO or a character device: a source that paces itself."""
    import stat

    if str(path) == "-":
        return True
    try:
        mode = Path(path).stat().st_mode
    except OSError:
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)


def read_cf32(path: Path) -> np.ndarray:
    """A whole file of interleaved little-endian float32 I, Q pairs (GNU Radio's complex file sink)."""
    try:
        raw = np.fromfile(path, dtype="<f4")
    except OSError as exc:
        raise DriverError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if raw.size % 2:
        raise DriverError(f"{path}: {raw.size} float32 values is not a whole number of I, Q pairs")
    return raw[0::2].astype(np.float64) + 1j * raw[1::2].astype(np.float64)


def stream_cf32(
    path: str | Path, block_samples: int, stop: Any, poll_s: float = 0.05
) -> Iterator[tuple[int, np.ndarray]]:
    """``(first sample index, complex64 samples)`` blocks from a live cf32 source as bytes arrive.

    ``path`` is ``-`` (standard input), a FIFO or a character device, read without blocking so that
    ``stop`` (a ``threading.Event``) ends the loop within ``poll_s``. A FIFO without a writer yet is
    waited for; once data has come, end of file ends the stream (after a last partial block).
    """
    import os
    import select
    import sys

    if block_samples < 1:
        raise ConfigError(f"block_samples must be >= 1, got {block_samples}")
    own = str(path) != "-"
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK) if own else sys.stdin.fileno()
    except OSError as exc:
        raise DriverError(f"{path}: cannot open the I/Q stream ({exc.strerror or exc})") from None
    block_bytes = 8 * block_samples
    buffer = bytearray()
    index = 0
    started = False
    try:
        while not stop.is_set():
            ready, _, _ = select.select([fd], [], [], poll_s)
            if not ready:
                continue
            try:
                chunk = os.read(fd, 1 << 16)
            except BlockingIOError:
                continue
            if not chunk:
                if started:
                    break  # the writer closed: the stream is over
                stop.wait(poll_s)  # no writer has opened the FIFO yet
                continue
            started = True
            buffer += chunk
            while len(buffer) >= block_bytes:
                samples = np.frombuffer(bytes(buffer[:block_bytes]), dtype="<f4")
                del buffer[:block_bytes]
                yield index, (samples[0::2] + 1j * samples[1::2]).astype(np.complex64)
                index += block_samples
        whole = len(buffer) - len(buffer) % 8
        if whole and not stop.is_set():
            samples = np.frombuffer(bytes(buffer[:whole]), dtype="<f4")
            yield index, (samples[0::2] + 1j * samples[1::2]).astype(np.complex64)
    finally:
        if own:
            os.close(fd)
