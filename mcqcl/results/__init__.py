"""What a run writes: the columns and dtypes of its tables (schema) and the
atomic, checksummed store that --resume reads back."""
