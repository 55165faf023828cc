"""``fesrl export``: runs' episode logs as tidy CSV, Parquet or MATLAB tables with their metadata."""
