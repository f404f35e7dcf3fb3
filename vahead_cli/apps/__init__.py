"""Whole jobs on files: analyze, validate, sensitivity, batch and regress."""
