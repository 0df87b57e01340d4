"""Frames to and from Parquet files without a second full copy of the frame in memory.

``DataFrame.to_parquet`` converts the whole frame to an Arrow table before it writes, and
``pd.read_parquet`` decodes every column of a row group at once into Arrow buffers before it
converts them: a long replay's outputs or log would be held twice at the peak.
:func:`write_frame` converts and writes :data:`CHUNK_ROWS` rows at a time (one row group
each, the same schema and pandas metadata, snappy-compressed, no dictionary encoding);
:func:`read_frame` decodes one column at a time and hands the Arrow buffers to pandas
without copying where the types allow.  Both give back what ``pd.read_parquet`` gives for
a file ``DataFrame.to_parquet`` writes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["CHUNK_ROWS", "read_frame", "write_frame"]

CHUNK_ROWS = 65_536
"""Rows converted to Arrow and written at a time (one Parquet row group each)."""


def _chunkable(frame: pd.DataFrame) -> bool:
    """Whether every column and the index have a plain numeric or boolean numpy dtype.

    Only then is each chunk's Arrow schema that of the whole frame (an object column of a
    chunk could hold only None, a RangeIndex is stored as metadata of its own range).
    """
    if isinstance(frame.index, (pd.RangeIndex, pd.MultiIndex)) or isinstance(frame.columns, pd.MultiIndex):
        return False
    if not all(isinstance(c, str) for c in frame.columns):
        return (
            False  # Arrow names a non-string label by its str(), which a later chunk's schema lookup misses
        )
    dtypes = [frame.index.dtype, *frame.dtypes]
    return all(isinstance(d, np.dtype) and d.kind in "biuf" for d in dtypes)


def write_frame(frame: pd.DataFrame, path: Path, chunk_rows: int = CHUNK_ROWS) -> None:
    """Write ``frame`` as ``frame.to_parquet(path)`` would, ``chunk_rows`` rows at a time.

    ``pd.read_parquet(path)`` gives back a frame equal to ``frame`` (index, dtypes and
    column names included).  Frames with a RangeIndex, a MultiIndex or a non-numeric
    column, and frames of at most ``chunk_rows`` rows, are written by ``to_parquet``.

    Args:
        frame: The frame, N rows.
        path: The file to write (replaced).
        chunk_rows: Rows per row group, > 0.
    """
    if len(frame) <= chunk_rows or not _chunkable(frame):
        frame.to_parquet(path)
        return
    import pyarrow as pa
    import pyarrow.parquet as pq

    first = pa.Table.from_pandas(frame.iloc[:chunk_rows], preserve_index=True)
    schema = first.schema
    # no dictionary pages: float columns of states rarely repeat, and a dictionary started
    # afresh in each row group and abandoned makes the file larger than one to_parquet writes
    with pq.ParquetWriter(path, schema, use_dictionary=False) as writer:
        writer.write_table(first)
        del first
        for start in range(chunk_rows, len(frame), chunk_rows):
            rows = frame.iloc[start : start + chunk_rows]
            writer.write_table(pa.Table.from_pandas(rows, schema=schema, preserve_index=True))
    _release_arrow_memory()


def _release_arrow_memory() -> None:
    """Hand the memory Arrow's allocator keeps after a read or write back to the system.

    The allocator holds freed chunk and column buffers for reuse: tens of MB of resident
    memory after a long file, which nothing else in the process can use.
    """
    import pyarrow as pa

    pa.default_memory_pool().release_unused()


def _plain(field_type: object) -> bool:
    """Whether an Arrow type is a fixed-width integer, float or boolean."""
    import pyarrow as pa

    return bool(
        pa.types.is_integer(field_type) or pa.types.is_floating(field_type) or pa.types.is_boolean(field_type)
    )


def _numpy_plain(numpy_type: object) -> bool:
    """Whether pandas metadata's ``numpy_type`` names a plain numpy integer, float or bool
    (not a nullable extension type such as ``Int64``, which ``pd.read_parquet`` restores)."""
    try:
        return isinstance(numpy_type, str) and np.dtype(numpy_type).kind in "biuf"
    except TypeError:
        return False


def _plain_float(field_type: object) -> bool:
    """Whether an Arrow type is a float (nulls in it read back as NaN)."""
    import pyarrow as pa

    return bool(pa.types.is_floating(field_type))


def read_frame(path: Path) -> pd.DataFrame:
    """``pd.read_parquet(path)``, decoding one column at a time into writable numpy arrays.

    Files of integer, float and boolean columns with one index column (what
    :func:`write_frame` and ``to_parquet`` write for a states or log frame) are read column
    by column, each Arrow column freed once copied, so that the decoded file is never held
    twice; any other file is read by ``pd.read_parquet``.

    Args:
        path: A Parquet file.

    Returns:
        The frame, equal to what ``pd.read_parquet`` returns (its columns may lie in
        separate blocks).

    Raises:
        OSError, ValueError: The file cannot be read as Parquet (pyarrow's errors derive
            from these).
    """
    import pyarrow.parquet as pq

    with pq.ParquetFile(path) as pf:
        schema = pf.schema_arrow
        meta = schema.pandas_metadata or {}
        index_columns = meta.get("index_columns", [])
        labels = {c.get("field_name"): c.get("name") for c in meta.get("columns", [])}
        plain = (
            len(index_columns) == 1
            and isinstance(index_columns[0], str)
            and index_columns[0] in schema.names
            and all(_numpy_plain(c.get("numpy_type")) for c in meta.get("columns", []))
            and all(c.get("name") is None for c in meta.get("column_indexes", []))
            and not meta.get("attributes")
            and len(set(schema.names)) == len(schema.names)
            and all(_plain(f.type) for f in schema)
            and all(isinstance(labels.get(n), str) for n in schema.names if n != index_columns[0])
        )
        arrays: dict[str, np.ndarray] = {}
        for name in schema.names if plain else ():
            # one column in the calling thread: decoding threads each keep their own freed buffers
            column = pf.read(columns=[name], use_pandas_metadata=False, use_threads=False).column(0)
            if column.null_count and not _plain_float(column.type):
                plain = False  # pandas turns such a column into float or object: let it
                break
            arrays[name] = np.array(column.to_numpy(zero_copy_only=False))  # a writable copy
            del column
    _release_arrow_memory()
    if not plain:
        frame: pd.DataFrame = pd.read_parquet(path)
        return frame
    index_field = index_columns[0]
    index = pd.Index(arrays.pop(index_field), name=labels.get(index_field, index_field), copy=False)
    return pd.DataFrame({labels[n]: a for n, a in arrays.items()}, index=index, copy=False)
