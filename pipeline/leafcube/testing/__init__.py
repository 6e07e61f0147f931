"""Test helpers that ship with leafcube (as ``zarr.testing`` does): a BSP writer, designed maps (with world
faces and lightmaps: ``faces``), the sample map behind ``leafcube sample`` and ``make demo``, designed model
files (MDL headers, ``.vhv`` baked vertex lighting, ``.vtx`` strip groups: ``models``) and a trace encoder.

Nothing in the reader, the sidecar or the verifier imports this package.
"""
