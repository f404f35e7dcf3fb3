"""The run folder: the one writer and reader of results.json, estimates.csv and the truth files."""
