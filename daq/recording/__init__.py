"""A recording on disk: the MCAP file and its damage (mcapfile, records, scan, layout), the one CRC-checked
message loop (message_stream), the reader and what it returns (reader, types), a recording's files (segments),
gaps (sequence), what a recording may contain (validation, schema_compat), recover, info, and where recordings
go (home).

Uses only :mod:`daq.wire` below it; never the physics, the analysis, scipy or matplotlib.
"""

__all__: list[str] = []
