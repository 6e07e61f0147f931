"""Test helpers that ship with leafcube (as ``zarr.testing`` does): a BSP writer, designed maps, the
sample map behind ``leafcube sample`` and ``make demo``, and a trace encoder.

Nothing in the reader, the sidecar or the verifier imports this package.
"""
