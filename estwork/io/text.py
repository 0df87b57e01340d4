"""Tolerant parsing of numeric text tables (EuRoC ASL CSV, TUM, canonical CSV).

Spreadsheet software re-saves such files with stamps in scientific notation and
junk rows at the end.  :func:`read_numeric_table` parses stamps exactly (no
float64 round trip), drops rows that are not all numbers with a warning that
gives their line numbers, and reports the stamp resolution that was lost.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from decimal import ROUND_HALF_EVEN, Decimal, InvalidOperation
from pathlib import Path

import numpy as np
import pandas as pd

from estwork.errors import DataError, DataWarning

__all__ = ["NumericTable", "format_line_numbers", "parse_stamps", "read_numeric_table"]

_NONFINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity", "-infinity"}


@dataclass(frozen=True, slots=True)
class NumericTable:
    """A parsed table.

    Attributes:
        header: Column names from a leading ``#`` line (or the first line when it is
            not numeric), stripped; empty when the file has none.
        t_ns: First column as integer nanoseconds, shape (N,).
        values: Remaining columns, float64, shape (N, C - 1).
        lines: 1-based file line of each row, shape (N,).
        text: The kept rows as strings (for columns that need exact integers).
    """

    header: tuple[str, ...]
    t_ns: np.ndarray
    values: np.ndarray
    lines: np.ndarray
    text: pd.DataFrame


def format_line_numbers(lines: np.ndarray, limit: int = 8) -> str:
    """Compact list of line numbers, runs shown as ranges (``3-9, 12``)."""
    lines = np.asarray(lines, dtype=np.int64)
    runs: list[str] = []
    start: int | None = None
    prev = 0
    for v in lines.tolist():
        if start is None:
            start = prev = v
        elif v == prev + 1:
            prev = v
        else:
            runs.append(f"{start}" if start == prev else f"{start}-{prev}")
            start = prev = v
    if start is not None:
        runs.append(f"{start}" if start == prev else f"{start}-{prev}")
    shown = ", ".join(runs[:limit])
    return shown + (f" and {len(runs) - limit} more runs" if len(runs) > limit else "")


def parse_stamps(text: pd.Series, scale_ns: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Parse stamp strings exactly into integer nanoseconds.

    Args:
        text: Stamp strings (integers, decimals or scientific notation).
        scale_ns: Nanoseconds per unit of the text (1 for ns, 10**9 for seconds).

    Returns:
        ``(t_ns, ok, resolution_ns)``: stamps (0 where unparseable), a mask of
        parseable rows, and the coarsest resolution implied by the digits written.
    """
    s = text.astype(str).str.strip()
    n = len(s)
    t_ns = np.zeros(n, dtype=np.int64)
    ok = np.zeros(n, dtype=bool)
    digits = s.str.fullmatch(r"\d{1,18}").to_numpy(dtype=bool)
    if scale_ns == 1 and digits.any():
        t_ns[digits] = s[digits].astype(np.int64).to_numpy()
        ok[digits] = True
    if scale_ns == 1_000_000_000:
        plain = s.str.fullmatch(r"\d{1,10}(\.\d*)?").to_numpy(dtype=bool) & ~ok
        if plain.any():
            parts = s[plain].str.split(".", n=1, expand=True)
            whole = parts[0].astype(np.int64).to_numpy()
            frac_text = parts[1].fillna("") if parts.shape[1] > 1 else pd.Series("", index=parts.index)
            frac = frac_text.str[:9].str.ljust(9, "0").astype(np.int64).to_numpy()
            carry = (frac_text.str[9:10] >= "5").to_numpy(dtype=bool)
            t_ns[plain] = whole * 1_000_000_000 + frac + carry
            ok[plain] = True
            resolution = 10 ** max(0, 9 - int(frac_text.str.len().min()))
        else:
            resolution = 1
    else:
        resolution = 1
    for i in np.flatnonzero(~ok):
        raw = s.iat[int(i)]
        try:
            d = Decimal(raw)
        except InvalidOperation:
            continue
        if not d.is_finite():
            continue
        exact = d * scale_ns
        value = int(exact.to_integral_value(rounding=ROUND_HALF_EVEN))
        if not (0 <= value < 2**63):
            continue
        exponent = d.as_tuple().exponent
        if isinstance(exponent, int):
            resolution = max(resolution, int(Decimal(10) ** exponent * scale_ns) or 1)
        t_ns[i] = value
        ok[i] = True
    return t_ns, ok, resolution


def _refuse_fractional_ns(stamps: pd.Series, where: str) -> None:
    """Refuse nanosecond stamps written with a fraction (``1700000000.005``): those are seconds.

    Raises:
        DataError: Naming the first such stamp and what it would be in nanoseconds.
    """
    text = stamps.astype(str)
    dotted = text[text.str.contains(".", regex=False).to_numpy(dtype=bool)]  # integer ns: none, cheaply
    if not len(dotted):
        return
    dotted = dotted.str.strip()
    fractional = dotted.str.fullmatch(r"\d+\.\d*[1-9]\d*").to_numpy(dtype=bool)
    if not fractional.any():
        return
    sample = str(dotted.iloc[int(np.argmax(fractional))])
    as_ns = int(Decimal(sample) * 1_000_000_000)
    msg = (
        f"{where}: stamps like {sample!r} have a fraction of a nanosecond, so they are not nanoseconds "
        f"(seconds?); write them as integer nanoseconds, as the format has them ({sample} s is {as_ns})."
    )
    raise DataError(msg)


def _is_number(col: pd.Series) -> tuple[np.ndarray, np.ndarray]:
    text = col.astype(str).str.strip()
    num = pd.to_numeric(text, errors="coerce").to_numpy(dtype=np.float64)
    nonfinite_token = text.str.lower().isin(_NONFINITE).to_numpy(dtype=bool)
    return num, ~np.isnan(num) | nonfinite_token


def numbers_or_error(col: pd.Series, *, where: str, name: str, first_line: int | None) -> np.ndarray:
    """A text or object column as float64, or one error naming the first value that is no number.

    Args:
        col: The column as read (any dtype; ``nan``/``inf`` spellings count as numbers).
        where: The file, for the message.
        name: The column as the file names it.
        first_line: The file line of the column's first value (a CSV with one header line: 2);
            None names the row (0-based) instead, for files without lines.

    Raises:
        DataError: ``FILE: column NAME at line L holds 'VALUE', not a number.``
    """
    values, ok = _is_number(col)
    if not ok.all():
        row = int(np.argmin(ok))
        at = f"row {row}" if first_line is None else f"line {row + first_line}"
        msg = f"{where}: column {name!r} at {at} holds {str(col.iat[row])!r}, not a number."
        raise DataError(msg)
    return values


def _table_width(frame: pd.DataFrame) -> tuple[int, np.ndarray]:
    """The table's column count (the most common row width) and each row's width.

    A row's width is the position of its last non-empty field; blank lines have width 0.
    The most common width of the non-blank rows is the table's, so that one row with a
    field too many (or too few) is the row that does not fit, not every other one.
    """
    filled = (frame != "").to_numpy(dtype=bool)
    if filled.size == 0:
        return 0, np.zeros(len(frame), dtype=np.int64)
    has = filled.any(axis=1)
    width = np.where(has, filled.shape[1] - np.argmax(filled[:, ::-1], axis=1), 0).astype(np.int64)
    if not has.any():
        return 0, width
    return int(np.argmax(np.bincount(width[has]))), width


def _refuse_empty_columns(frame: pd.DataFrame, full: np.ndarray, header: tuple[str, ...], where: str) -> None:
    """A column that is empty in every full-width row would shift the names after it: refused."""
    if not full.any():
        return
    filled = (frame.iloc[full] != "").to_numpy(dtype=bool).any(axis=0)
    if filled.all():
        return
    raise _empty_column(where, int(np.argmin(filled)), header)


def _empty_column(where: str, j: int, header: tuple[str, ...]) -> DataError:
    """The error for column ``j`` (0-based) being empty in every row."""
    name = f" {header[j]!r}" if j < len(header) else ""
    msg = (
        f"{where}: column {j + 1}{name} is empty in every row; fill it, or remove the column "
        "and its name from the header."
    )
    return DataError(msg)


def read_numeric_table(path: Path, *, sep: str, n_min: int, scale_ns: int, where: str) -> NumericTable:
    """Read a numeric table whose first column is a stamp.

    The table has as many columns as most of its rows (:func:`_table_width`); rows of
    another width or that are not all numbers (blank, text, partial) are dropped with one
    :class:`DataWarning` listing their lines.  A column empty in every row, or a CSV
    header naming more columns than the rows hold, is an error (the names after it would
    shift).  A stamp column written with fewer digits than nanoseconds (scientific
    notation) gives a warning with the resolution kept.  Literal ``nan``/``inf`` values
    are kept for validation to reject.

    Args:
        path: File.
        sep: ``","`` or ``"whitespace"``.
        n_min: Columns a data row must have, stamp included.
        scale_ns: Nanoseconds per stamp unit.
        where: Name for messages.

    Returns:
        The table.

    Raises:
        DataError: No data row at all, fewer than ``n_min`` columns, or an empty column.
    """
    try:
        if sep == "whitespace":
            frame = pd.read_csv(
                path,
                sep=r"\s+",
                header=None,
                dtype=str,
                keep_default_na=False,
                skip_blank_lines=False,
                engine="c",
                names=range(64),
            )
        else:
            frame = pd.read_csv(
                path,
                sep=sep,
                header=None,
                dtype=str,
                keep_default_na=False,
                skip_blank_lines=False,
                names=range(64),
                engine="c",
            )
    except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as err:
        msg = f"{where}: cannot parse as a {'CSV' if sep == ',' else 'text'} table: {err}"
        raise DataError(msg) from None
    frame = frame.fillna("")
    header: tuple[str, ...] = ()
    first = frame.iloc[0].astype(str).str.strip() if len(frame) else pd.Series([], dtype=str)
    starts_hash = len(first) > 0 and first.iat[0].startswith("#")
    lines = np.arange(1, len(frame) + 1)
    if starts_hash or (len(first) and not _is_number(first.iloc[:1])[1][0]):
        names = [v for v in first.tolist() if v]
        if names:
            names[0] = names[0].lstrip("#").strip()
        if sep == "whitespace" and starts_hash and names and names[0] == "":
            names = names[1:]
        header = tuple(names)
        frame = frame.iloc[1:]
        lines = lines[1:]
    # further comment lines
    comment = (
        frame.iloc[:, 0].astype(str).str.strip().str.startswith("#").to_numpy(dtype=bool)
        if len(frame)
        else np.zeros(0, bool)
    )
    frame = frame.iloc[~comment]
    lines = lines[~comment]
    ncols, width = _table_width(frame)
    if ncols == 0:
        msg = f"{where}: no data rows (each needs a stamp and {max(n_min, len(header)) - 1} numbers)."
        raise DataError(msg)
    if sep == "," and header and ncols < len(header):  # the rows end before the CSV header does
        raise _empty_column(where, ncols, header)
    if ncols < n_min:
        msg = f"{where}: has {ncols} column(s), expected at least {n_min}; is it the right file?"
        raise DataError(msg)
    frame = frame.iloc[:, :ncols]
    _refuse_empty_columns(frame, width == ncols, header, where)
    t_ns, ok, resolution = parse_stamps(frame.iloc[:, 0], scale_ns)
    values = np.empty((len(frame), ncols - 1), dtype=np.float64)
    present = np.ones((len(frame), ncols - 1), dtype=bool)
    for j in range(1, ncols):
        values[:, j - 1], present[:, j - 1] = _is_number(frame.iloc[:, j])
    good = ok & present.all(axis=1) & (width == ncols)
    if scale_ns == 1:  # among the data rows (a junk row of a lone seconds value is dropped below)
        _refuse_fractional_ns(frame.iloc[:, 0][good], where)
    bad = ~good
    numbers = present.all(axis=1) & (width == ncols)
    if bad.all() and numbers.any():  # the rows are numbers, their stamps are not on the scale
        sample = str(frame.iloc[int(np.flatnonzero(numbers)[0]), 0]).strip()
        unit = {1: "nanoseconds", 1_000_000_000: "seconds"}.get(scale_ns, f"units of {scale_ns} ns")
        too_large = scale_ns > 1 and bool(_is_number(pd.Series([sample]))[1][0])
        hint = " (a stamp in ns or ms is too large)" if too_large else ""
        msg = (
            f"{where}: no stamp in the first column reads as {unit} (e.g. {sample!r}); write the stamps "
            f"in {unit}, as the format has them{hint}."
        )
        raise DataError(msg)
    if bad.all():
        msg = f"{where}: no data rows (each needs a stamp and {ncols - 1} numbers)."
        raise DataError(msg)
    if bad.any():
        warnings.warn(
            f"{where}: dropped {int(bad.sum())} row(s) that are not {ncols} numbers, at lines "
            f"{format_line_numbers(lines[bad])}.",
            DataWarning,
            stacklevel=2,
        )
    if resolution > 1 and scale_ns == 1:
        sample = frame.iloc[np.flatnonzero(good)[0], 0].strip()
        warnings.warn(
            f"{where}: stamps are written with limited digits (e.g. {sample!r}); their "
            f"resolution is {resolution} ns instead of 1 ns.",
            DataWarning,
            stacklevel=2,
        )
    values = values[good]
    return NumericTable(header, t_ns[good], values, lines[good], frame.iloc[good])
