"""Files on disk: atomic writes and the result directory format."""
