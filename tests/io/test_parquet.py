"""Chunked Parquet writing and column-wise reading give back what pandas gives."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest

from estwork.io.parquet import read_frame, write_frame


def _states(n: int) -> pd.DataFrame:
    """A states-like frame: int64 ``t_ns`` index, float64, int64 and bool columns, NaN rows."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=(n, 3))
    x[5] = np.nan
    return pd.DataFrame(
        {
            "px": x[:, 0],
            "py": x[:, 1],
            "var_px": np.abs(x[:, 2]),
            "dim": np.full(n, 6, np.int64),
            "accepted": rng.random(n) < 0.5,
        },
        index=pd.Index(np.arange(n, dtype=np.int64) * 5_000_000 + 17, name="t_ns"),
    )


@pytest.mark.parametrize("n", [0, 1, 9, 10, 11, 95])
def test_chunked_write_reads_back_the_frame(tmp_path: Path, n: int) -> None:
    frame = _states(max(n, 6))[:n]
    path = tmp_path / "s.parquet"
    write_frame(frame, path, chunk_rows=10)
    back = pd.read_parquet(path)
    pd.testing.assert_frame_equal(back, frame, check_exact=True)
    assert list(back.index.to_numpy()) == list(frame.index.to_numpy())  # order kept, stamps exact
    reference = tmp_path / "r.parquet"
    frame.to_parquet(reference)
    written, expected = pq.ParquetFile(path), pq.ParquetFile(reference)
    assert written.schema_arrow.pandas_metadata == expected.schema_arrow.pandas_metadata
    assert written.schema_arrow == expected.schema_arrow


def test_chunked_write_writes_row_groups_of_the_chunk(tmp_path: Path) -> None:
    path = tmp_path / "s.parquet"
    write_frame(_states(95), path, chunk_rows=10)
    meta = pq.ParquetFile(path).metadata
    assert [meta.row_group(i).num_rows for i in range(meta.num_row_groups)] == [10] * 9 + [5]


@pytest.mark.parametrize(
    "frame",
    [
        pd.DataFrame({"a": np.arange(30.0)}),  # RangeIndex: stored as metadata by to_parquet
        pd.DataFrame({"name": [f"s{i}" for i in range(30)]}, index=pd.Index(np.arange(30), name="t_ns")),
    ],
)
def test_frames_to_parquet_keeps_whole_read_back_equal(tmp_path: Path, frame: pd.DataFrame) -> None:
    path = tmp_path / "f.parquet"
    write_frame(frame, path, chunk_rows=10)
    pd.testing.assert_frame_equal(pd.read_parquet(path), frame)
    pd.testing.assert_frame_equal(read_frame(path), pd.read_parquet(path))


def test_read_frame_equals_read_parquet(tmp_path: Path) -> None:
    frame = _states(95)
    path = tmp_path / "s.parquet"
    frame.to_parquet(path)
    got = read_frame(path)
    pd.testing.assert_frame_equal(got, pd.read_parquet(path), check_exact=True)
    pd.testing.assert_frame_equal(got, frame, check_exact=True)


def test_read_frame_of_a_damaged_file_raises_value_or_os_error(tmp_path: Path) -> None:
    path = tmp_path / "bad.parquet"
    path.write_bytes(b"not parquet at all")
    with pytest.raises((ValueError, OSError)):
        read_frame(path)


def test_read_frame_columns_are_writable(tmp_path: Path) -> None:
    path = tmp_path / "s.parquet"
    write_frame(_states(95), path, chunk_rows=10)
    got = read_frame(path)
    got.loc[got.index[:3], "px"] = 0.0
    got.iloc[0:2, 1] = 1.0
    assert got["px"].iloc[:3].tolist() == [0.0, 0.0, 0.0]
    assert got["py"].iloc[:2].tolist() == [1.0, 1.0]


def test_read_frame_of_nulls_and_missing_index_metadata_equals_read_parquet(tmp_path: Path) -> None:
    import pyarrow as pa

    table = pa.table({"t_ns": pa.array([1, 2, 3], pa.int64()), "n": pa.array([1, None, 3], pa.int64())})
    path = tmp_path / "nulls.parquet"
    pq.write_table(table, path)  # no pandas metadata: a RangeIndex, and an int column with a null
    pd.testing.assert_frame_equal(read_frame(path), pd.read_parquet(path))
    frame = pd.DataFrame(
        {"x": [1.0, np.nan, 3.0], "k": pd.array([1, None, 3], "Int64")},
        index=pd.Index(np.arange(3, dtype=np.int64), name="t_ns"),
    )
    frame.to_parquet(path)
    pd.testing.assert_frame_equal(read_frame(path), pd.read_parquet(path))


def test_read_frame_of_files_pandas_restores_otherwise_equals_read_parquet(tmp_path: Path) -> None:
    """Nullable dtypes without nulls, named column axes, attrs, an index column that was dropped."""
    import pyarrow as pa

    path = tmp_path / "f.parquet"
    index = pd.Index(np.arange(4, dtype=np.int64), name="t_ns")
    frames = [
        pd.DataFrame(
            {"k": pd.array([1, 2, 3, 4], "Int64"), "b": pd.array([True] * 4, "boolean")}, index=index
        ),
        pd.DataFrame({"x": np.arange(4.0)}, index=index).rename_axis(columns="state"),
    ]
    with_attrs = pd.DataFrame({"x": np.arange(4.0)}, index=index)
    with_attrs.attrs["source"] = "test"
    for frame in [*frames, with_attrs]:
        frame.to_parquet(path)
        got, want = read_frame(path), pd.read_parquet(path)
        pd.testing.assert_frame_equal(got, want)
        assert got.attrs == want.attrs
    table = pa.Table.from_pandas(
        pd.DataFrame({"x": np.arange(4.0)}, index=pd.Index([0, 1, 4, 9], name="seq"))
    )
    pq.write_table(table.select(["x"]), path)  # pandas metadata names an index column the file lacks
    pd.testing.assert_frame_equal(read_frame(path), pd.read_parquet(path))


def test_chunked_write_of_non_string_labels_reads_back(tmp_path: Path) -> None:
    frame = pd.DataFrame(
        np.arange(60.0).reshape(30, 2), index=pd.Index(np.arange(30, dtype=np.int64), name="t_ns")
    )
    path = tmp_path / "ints.parquet"
    write_frame(frame, path, chunk_rows=10)
    pd.testing.assert_frame_equal(pd.read_parquet(path), frame)
