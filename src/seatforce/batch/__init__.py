"""Batches of trials and sensitivity studies on Dask."""
