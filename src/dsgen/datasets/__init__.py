"""Tools over whole data set folders, above the render pipeline: augment, verify, stats, merge,
ingest from captures, upgrade from older formats, previews; and the claim every writer makes on
its output folder (jobs)."""
