"""Batch post-processing: ``coopland post --batch MANIFEST`` runs many rover/base pairs (here, in
local processes or on a Dask cluster) and ``coopland report --batch DIR`` compares them on one
page. manifest: the job list; job: one job; cli: the command; page: the comparison page."""
