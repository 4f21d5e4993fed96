"""radar_ingest."""
