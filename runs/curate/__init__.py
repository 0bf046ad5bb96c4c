"""The results archive: recording runs into docs/results, and the report built from those records."""
