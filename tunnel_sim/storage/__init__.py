"""Files the physics reads back: the caches' one format (npz_store: checksummed .npz, read as untrusted input,
written atomically) and the cache directory."""

__all__: list[str] = []
