"""Writing a :class:`~analysis.data.samples.SampleTable` as CSV, Parquet or netCDF (``analysis export``).

- **CSV** (no extra): comment lines starting with ``#`` first (the run ids, the calibration, each column's unit
  and description), then a header row of the column names and one row per sample. Read it with
  ``pandas.read_csv(path, comment="#")``. Volts are written with 9 significant digits (a float32 exactly),
  everything else with 12.
- **Parquet** (``pip install ".[export]"``: pyarrow): one row group per 1 M rows; each field's metadata holds
  ``units`` and ``description``, the file's metadata ``run_ids``, ``rigs``, ``calibration`` and ``dwells``
  (JSON).
- **netCDF** (``pip install ".[export]"``: xarray and h5netcdf): the :func:`~analysis.data.frames.table_to_xarray`
  Dataset, netCDF-4 (HDF5) format, ``units`` and ``long_name`` on every variable.

A missing optional package raises :class:`~analysis.data.frames.MissingOptionalDependency` naming the extra.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from analysis.data.frames import require, table_to_xarray
from analysis.data.samples import SampleTable
from analysis.inputs.recording import AnalysisInputError

__all__ = ["EXPORT_FORMATS", "export_table", "write_csv", "write_parquet", "write_netcdf"]

EXPORT_FORMATS = ("csv", "parquet", "netcdf")
"""The formats :func:`export_table` writes."""

_CSV_CHUNK_ROWS = 100_000


def _csv_format(name: str, col: np.ndarray) -> str:
    if col.dtype == object:
        return "%s"
    if col.dtype.kind in "iub":
        return "%d"
    return "%.9g" if name.endswith("_v") else "%.12g"


def write_csv(table: SampleTable, out: str | Path) -> Path:
    """Write ``table`` as CSV with ``#`` comment lines of metadata and units (module docstring)."""
    out = Path(out)
    names = list(table.columns)
    for name in names:
        col = table.columns[name]
        if col.dtype == object and any("," in str(x) or "\n" in str(x) for x in set(col.tolist())):
            raise AnalysisInputError(f"{name}: a value holds a comma or a newline, not writable as plain CSV")
    fmt = ",".join(_csv_format(n, table.columns[n]) for n in names)
    with out.open("w", encoding="utf-8", newline="\n") as f:
        f.write("# virtual delta-wing flutter tunnel: every sample of the recording (analysis export)\n")
        f.write(f"# run_ids: {' '.join(table.attrs.get('run_ids', []))}\n")
        f.write(f"# calibration: {table.attrs.get('calibration') or 'none (volts only)'}\n")
        for n in names:
            f.write(f"# column {n}: unit {table.units.get(n) or '-'}; {table.descriptions.get(n, '')}\n")
        f.write(",".join(names) + "\n")
        n_rows = table.n_rows
        for i0 in range(0, n_rows, _CSV_CHUNK_ROWS):
            i1 = min(i0 + _CSV_CHUNK_ROWS, n_rows)
            block = [table.columns[n][i0:i1] for n in names]
            rows = zip(*(b.tolist() for b in block))
            f.write("".join((fmt % tuple(r)) + "\n" for r in rows))
    return out


def write_parquet(table: SampleTable, out: str | Path) -> Path:
    """Write ``table`` as Parquet with units in the field metadata (needs pyarrow: ``.[export]``)."""
    pa = require("pyarrow", "export", "Parquet export")
    pq = require("pyarrow.parquet", "export", "Parquet export")
    fields, arrays = [], []
    for name, col in table.columns.items():
        arr = pa.array(col.tolist(), type=pa.string()) if col.dtype == object else pa.array(col)
        if col.dtype == object:
            arr = arr.dictionary_encode()
        arrays.append(arr)
        fields.append(pa.field(name, arr.type, metadata={"units": table.units.get(name, ""),
                                                         "description": table.descriptions.get(name, "")}))
    meta = {"run_ids": json.dumps(table.attrs.get("run_ids", [])), "rigs": json.dumps(table.attrs.get("rigs", [])),
            "calibration": str(table.attrs.get("calibration") or ""),
            "dwells": json.dumps(table.attrs.get("dwells", {}), allow_nan=False)}
    pt = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
    out = Path(out)
    pq.write_table(pt, out, row_group_size=1_000_000)
    return out


def write_netcdf(table: SampleTable, out: str | Path) -> Path:
    """Write ``table`` as netCDF-4 with units per variable (needs xarray and h5netcdf: ``.[export]``)."""
    require("h5netcdf", "export", "netCDF export")
    ds = table_to_xarray(table)
    # text columns (run id, rig) as small integer codes with CF flag_values / flag_meanings: a per-sample
    # variable-length string would make up most of the file
    for name in list(ds.variables):
        values = ds[name].values
        if values.dtype.kind == "U":
            cats, codes = np.unique(values, return_inverse=True)
            attrs = {**ds[name].attrs, "flag_values": np.arange(cats.size, dtype=np.int16),
                     "flag_meanings": " ".join(str(c) for c in cats)}
            ds = ds.assign_coords({name: ("sample", codes.astype(np.int16), attrs)}) if name in ds.coords else \
                ds.assign({name: ("sample", codes.astype(np.int16), attrs)})
    out = Path(out)
    ds.to_netcdf(out, engine="h5netcdf")
    return out


def export_table(table: SampleTable, fmt: str, out: str | Path) -> Path:
    """Write ``table`` to ``out`` in ``fmt`` (one of :data:`EXPORT_FORMATS`), atomically (a temporary file in
    the same folder, renamed when complete).

    Raises
    ------
    AnalysisInputError
        An unknown format.
    MissingOptionalDependency
        Parquet / netCDF without the ``export`` extra.
    """
    writers = {"csv": write_csv, "parquet": write_parquet, "netcdf": write_netcdf}
    if fmt not in writers:
        raise AnalysisInputError(f"unknown export format {fmt!r}; expected one of {list(EXPORT_FORMATS)}")
    out = Path(out)
    tmp = out.with_name(f".{out.name}.partial")
    try:
        writers[fmt](table, tmp)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out
