"""DJI surveys in: image metadata (``metadata``) and a folder turned into a segfly survey (``ingest``)."""
