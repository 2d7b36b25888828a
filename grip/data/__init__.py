"""Data: the canonical sequence file (``sequence``), later adapters and shards."""
