"""The run folder: the one writer and reader of vahead's run files (docs/development.md).

results.json and estimates.csv (:mod:`.document`, :mod:`.results`, :mod:`.tables`), the truth
file (:mod:`.truth`), the vehicle file (:mod:`.vehicle`), validation.json and confusion.csv
(:mod:`.validation`), sensitivity.json and sensitivity.csv (:mod:`.sensitivity`); every
schema id once in :mod:`.schemas`, the one atomic writer in :mod:`.files`.

This file imports nothing: the simulator reads :mod:`.schemas` without the estimating side.
"""
