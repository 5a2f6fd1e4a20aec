"""Rewrites swarmtrace Parquet files with pyarrow, DuckDB and Polars at their default
writer settings (issue 14 item 6), for tests/other_writers.rs to read back.

    other_writers.py OUT_DIR NAME=FILE...

writes OUT_DIR/<writer>-<NAME>.parquet for each writer and input. Only the data and the
metadata swarmtrace needs are carried over: the file key-value metadata (the
`swarmtrace.*` keys) and, for traces, the sensor and effector ranges of the columns' Arrow
field metadata. pyarrow keeps both itself. DuckDB and Polars write no Arrow field
metadata, so they are handed the source's `ARROW:schema` value (pyarrow's serialised
Arrow schema) as a plain key-value entry: DuckDB through `KV_METADATA`, Polars through
`write_parquet(metadata=...)`. Compression, encodings, page and row-group sizes and list
layouts are each writer's own defaults (snappy for pyarrow and DuckDB, zstd for Polars;
list items named `element`, optional for DuckDB and Polars), plus pyarrow with lz4 and
with gzip, the other codecs swarmtrace reads.
"""

import base64
import sys

import duckdb
import polars as pl
import pyarrow.parquet as pq


def kv(path):
    """The file key-value metadata as {str: str}, ARROW:schema included."""
    md = pq.ParquetFile(path).metadata.metadata or {}
    return {k.decode(): v.decode() for k, v in md.items()}


def sql_str(s):
    return "'" + s.replace("'", "''") + "'"


def swarmtrace_kv(src):
    return {k: v for k, v in kv(src).items() if k != "ARROW:schema"}


def with_pyarrow(src, dst, **options):
    # pyarrow keeps the Arrow field metadata; the file's other keys are schema metadata.
    table = pq.read_table(src)
    pq.write_table(table.replace_schema_metadata(swarmtrace_kv(src)), dst, **options)


def with_duckdb(src, dst):
    meta = ", ".join(f"{sql_str(k)}: {sql_str(v)}" for k, v in kv(src).items())
    con = duckdb.connect()
    con.execute(
        f"COPY (SELECT * FROM read_parquet({sql_str(src)})) TO {sql_str(dst)} "
        f"(FORMAT parquet, KV_METADATA {{{meta}}})"
    )
    con.close()


def with_polars(src, dst):
    pl.read_parquet(src).write_parquet(dst, metadata=kv(src))


WRITERS = {
    "pyarrow": with_pyarrow,
    "duckdb": with_duckdb,
    "polars": with_polars,
    # Not defaults: the other two codecs the parquet crate is built with.
    "pyarrow-lz4": lambda src, dst: with_pyarrow(src, dst, compression="lz4"),
    "pyarrow-gzip": lambda src, dst: with_pyarrow(src, dst, compression="gzip"),
}


def main():
    out = sys.argv[1]
    for arg in sys.argv[2:]:
        name, src = arg.split("=", 1)
        for writer, write in WRITERS.items():
            dst = f"{out}/{writer}-{name}.parquet"
            write(src, dst)
            f = pq.ParquetFile(dst)
            codecs = sorted(
                {
                    f.metadata.row_group(g).column(c).compression
                    for g in range(f.metadata.num_row_groups)
                    for c in range(f.metadata.num_columns)
                }
            )
            print(f"{dst}: {f.metadata.created_by}; {', '.join(codecs)}")


if __name__ == "__main__":
    main()
