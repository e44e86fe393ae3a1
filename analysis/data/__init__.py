"""A recording for users: open it, its runs and dwells, every sample as a table, pandas, xarray or a file.

=====================  ===================================================================================
module                 concept
=====================  ===================================================================================
opened                 :func:`open_recording` -> :class:`RecordingFile` (runs, channels, dwells, events)
samples                every sample of a run as columns with units (:class:`SampleTable`), pure
frames                 the table as a pandas DataFrame / xarray Dataset (optional imports)
export                 the table as CSV (no extra), Parquet or netCDF (``pip install ".[export]"``)
=====================  ===================================================================================

The names are loaded on first use (PEP 562).
"""

from typing import TYPE_CHECKING as _TYPE_CHECKING

from daq.faces import lazy_face as _lazy_face

if _TYPE_CHECKING:
    from analysis.data.export import EXPORT_FORMATS, export_table
    from analysis.data.frames import MissingOptionalDependency
    from analysis.data.opened import RecordingFile, open_recording
    from analysis.data.samples import SampleTable, sample_table

_MODULE_OF = {
    "open_recording": "opened",
    "RecordingFile": "opened",
    "SampleTable": "samples",
    "sample_table": "samples",
    "MissingOptionalDependency": "frames",
    "export_table": "export",
    "EXPORT_FORMATS": "export",
}

__all__ = [
    "open_recording",
    "RecordingFile",
    "SampleTable",
    "sample_table",
    "MissingOptionalDependency",
    "export_table",
    "EXPORT_FORMATS",
]


__getattr__, __dir__ = _lazy_face(globals(), _MODULE_OF)
