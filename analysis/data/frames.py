"""A :class:`~analysis.data.samples.SampleTable` as a pandas DataFrame or an xarray Dataset (optional imports).

pandas and xarray are not dependencies of the tunnel: ``pip install ".[data]"`` (or ``".[export]"``) brings them.
Without them these functions raise :class:`MissingOptionalDependency` (an :class:`ImportError`) naming the
extra to install.

Units and the run ids travel in the metadata: ``DataFrame.attrs["units"]`` (column -> unit),
``attrs["run_ids"]``, ``attrs["rigs"]``, ``attrs["calibration"]``; in the Dataset every variable's
``attrs["units"]`` and ``attrs["long_name"]``, and the Dataset's ``attrs["run_ids"]`` (a comma-separated string:
netCDF attributes are flat).
"""

from __future__ import annotations

import importlib
from typing import Any

from analysis.data.samples import SampleTable

__all__ = ["MissingOptionalDependency", "require", "table_to_pandas", "table_to_xarray"]


class MissingOptionalDependency(ImportError):
    """An optional package (pandas, xarray, pyarrow, h5netcdf) is not installed; the message says which extra."""


def require(module: str, extra: str, what: str) -> Any:
    """Import ``module`` or raise :class:`MissingOptionalDependency` naming ``pip install ".[extra]"``."""
    try:
        return importlib.import_module(module)
    except ImportError:
        raise MissingOptionalDependency(
            f"{what} needs the optional package {module.split('.')[0]!r}, not installed: pip install \".[{extra}]\" "
            f"(from the clone) or pip install {module.split('.')[0]}") from None


def table_to_pandas(table: SampleTable) -> Any:
    """The table as a ``pandas.DataFrame`` (one row per sample; ``run_id`` and ``rig`` categorical).

    ``attrs``: ``units`` and ``descriptions`` (column -> str), ``run_ids``, ``rigs``, ``sources``,
    ``calibration``, ``dwells``.
    """
    pd = require("pandas", "data", "to_pandas()")
    df = pd.DataFrame({k: (pd.Categorical(v) if v.dtype == object else v) for k, v in table.columns.items()})
    df.attrs.update({"units": dict(table.units), "descriptions": dict(table.descriptions), **table.attrs})
    return df


def table_to_xarray(table: SampleTable) -> Any:
    """The table as an ``xarray.Dataset`` along one dimension ``sample``, ``time_s`` and ``run_id`` coordinates.

    Each variable's ``attrs``: ``units`` (UDUNITS spelling: ``m s-1`` for m/s) and ``long_name``; the
    Dataset's: ``run_ids``, ``rigs``, ``sources`` (comma-separated), ``calibration``.
    """
    xr = require("xarray", "data", "to_xarray()")
    coords = {}
    data_vars = {}
    for k, v in table.columns.items():
        attrs = {"units": _udunits(table.units.get(k, "")), "long_name": table.descriptions.get(k, k)}
        if v.dtype == object:
            v = v.astype(str)
        if v.dtype == bool:
            v = v.astype("int8")
            attrs["flag_values"] = "0 1"
        if k in ("time_s", "run_id"):
            coords[k] = ("sample", v, attrs)
        else:
            data_vars[k] = ("sample", v, attrs)
    ds = xr.Dataset(data_vars, coords=coords)
    ds.attrs.update({
        "run_ids": ",".join(table.attrs.get("run_ids", [])),
        "rigs": ",".join(table.attrs.get("rigs", [])),
        "sources": ",".join(table.attrs.get("sources", [])),
        "calibration": str(table.attrs.get("calibration") or ""),
        "title": "virtual delta-wing flutter tunnel: every sample of the recording",
    })
    return ds


def _udunits(unit: str) -> str:
    return {"m/s": "m s-1", "": "1"}.get(unit, unit)
